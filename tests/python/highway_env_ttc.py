"""Scripted scenes in highway-env (PyPI), observed as the paper's authors did.

Reads a JSON list of scenes on stdin and writes, per scene, what highway-env makes of it: the
geometry of every vehicle as highway-env placed it (centre, heading, speed, length, lane
index) and the observation from its TimeToCollision grid, decoded the authors' way (the middle
speed bin; per lane the first occupied 1 s bin + 1, else the horizon).

A scene: {"env": "highway" | "merge", "lanes": N (highway only),
          "ego": {"road": [from, to], "lane": i, "s": metres, "speed": v, "speed_index": k},
          "others": [{"road": [from, to], "lane": i, "s": m, "speed": v, "length": l,
                      "heading": radians relative to the lane (optional)}]}
"""

import json
import sys

import gymnasium as gym
import highway_env  # noqa: F401  (registers the environments)
import numpy as np
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.controller import MDPVehicle
from highway_env.vehicle.kinematics import Vehicle

HORIZON = 10
CONFIG = {"observation": {"type": "TimeToCollision", "horizon": HORIZON}}


def decode(grid):
    """The authors' decoding of a (speeds, lanes, bins) grid: middle speed bin, first
    occupied bin + 1 per lane, else the horizon."""
    speeds, lanes, bins = grid.shape
    out = []
    for lane in range(lanes):
        hits = np.where(grid[speeds // 2, lane, :] > 0)[0]
        out.append(float(HORIZON if len(hits) == 0 else (hits[0] + 1) * 1.0))
    return out


def make_env(scene):
    if scene["env"] == "highway":
        env = gym.make("highway-v0", config={**CONFIG, "lanes_count": scene["lanes"]})
    else:
        env = gym.make("merge-v0", config=CONFIG)
    env.reset(seed=0)
    u = env.unwrapped
    if scene["env"] == "highway":
        net = RoadNetwork.straight_road_network(lanes=scene["lanes"], length=10000)
        u.road = Road(network=net, np_random=u.np_random)
    u.road.vehicles = []
    return env, u


def place(road, spec, cls, **kw):
    lane = road.network.get_lane((spec["road"][0], spec["road"][1], spec["lane"]))
    heading = lane.heading_at(spec["s"]) + spec.get("heading", 0.0)
    v = cls(road, lane.position(spec["s"], 0.0), heading=heading, speed=spec["speed"], **kw)
    if "length" in spec:
        # compute_ttc_grid reads other.LENGTH: an instance attribute overrides the class's 5 m.
        v.LENGTH = spec["length"]
    return v, lane


def geometry(v):
    return {
        "x": float(v.position[0]),
        "y": float(v.position[1]),
        "heading": float(v.heading),
        "speed": float(v.speed),
        "length": float(v.LENGTH),
        "road": [v.lane_index[0], v.lane_index[1]],
        "lane": int(v.lane_index[2]),
    }


def observe(scene):
    env, u = make_env(scene)
    road = u.road
    ego, lane = place(road, scene["ego"], MDPVehicle)
    ego.speed_index = scene["ego"]["speed_index"]
    ego.target_speed = ego.index_to_speed(ego.speed_index)
    road.vehicles.append(ego)
    u.controlled_vehicles = [ego]
    others = []
    for spec in scene["others"]:
        v, _ = place(road, spec, Vehicle)
        road.vehicles.append(v)
        others.append(v)
    grid = u.observation_type.observe()
    graph = road.network.graph
    roads = [{"from": a, "to": b, "lanes": len(graph[a][b])} for a in graph for b in graph[a]]
    result = {
        "ego": {
            **geometry(ego),
            "target_speed": float(ego.target_speed),
            "lane_heading": float(lane.heading_at(scene["ego"]["s"])),
        },
        "others": [geometry(v) for v in others],
        "observation": decode(grid),
        "roads": roads,
    }
    env.close()
    return result


def main():
    scenes = json.load(sys.stdin)
    json.dump([observe(s) for s in scenes], sys.stdout)


if __name__ == "__main__":
    main()
