"""Speed of the Python package (issue 14 section 4), printed as JSON rows.

  python bench.py [--net highway-fast] [--episodes 5] [--sb3-steps 2000]

Rows:
- ``package env``: ``gymnasium.make`` of the package, random actions, SUMO steps per second of
  the ``step`` calls (resets excluded), against ``native env``: the same seeds and actions
  stepped by the crate's ``Env`` with no Python between the steps (what the binary's ``bench``
  measures as ``env (traci)``);
- ``sb3 dqn``: Stable-Baselines3's DQN ``learn()`` (policy steps per second, everything
  included) on the package against the same loop on ``PlainTraciEnv``, a plain Python TraCI
  environment of the same net (SUMO's own ``traci`` client, one call per value, as Python
  environments usually are).
"""

import argparse
import json
import os
import sys
import time

# This file's directory holds the package's sources without the native module: import the
# installed package instead.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import sumo_llm_rl  # noqa: F401  (registers the ids)


def package_rates(net, episodes):
    """(package, native) SUMO steps per second over the same episodes."""
    env = gym.make("sumo_llm_rl/Sumocfg-v0", sumocfg=net)
    native = env.unwrapped._native
    rng = np.random.default_rng(0)
    py_steps = py_secs = nat_steps = nat_secs = 0.0
    substeps = None
    for seed in range(episodes):
        actions = rng.integers(0, 5, size=env.unwrapped.max_steps).tolist()
        # Native first, then the same episode through Python: the same trajectory twice.
        env.reset(seed=seed)
        steps, sumo, secs = native.time_native_steps(actions)
        nat_steps += sumo
        nat_secs += secs
        substeps = sumo / max(steps, 1)
        env.reset(seed=seed)
        t = time.perf_counter()
        n = 0
        for a in actions:
            _, _, te, tr, _ = env.step(a)
            n += 1
            if te or tr:
                break
        py_secs += time.perf_counter() - t
        assert n == steps, "the replay diverged"
        py_steps += sumo
    env.close()
    return py_steps / py_secs, nat_steps / nat_secs, substeps


class PlainTraciEnv(gym.Env):
    """The driving task on SUMO's Python ``traci`` the usual way: a reload and warm-up per
    reset, one ``simulationStep`` per SUMO step, getters for the observation (speed and the
    time to collision with the leader on the ego's and the neighbouring lanes)."""

    def __init__(self, sumocfg, warmup, duration, step_length, route, lane, pos, speed):
        import traci

        self.traci = traci
        self.cfg, self.warmup, self.duration = sumocfg, warmup, duration
        self.substeps = max(1, round(1.0 / step_length))
        self.route, self.lane, self.pos, self.speed = route, lane, pos, speed
        self.observation_space = spaces.Box(0.0, np.inf, shape=(4,), dtype=np.float32)
        self.action_space = spaces.Discrete(5)
        self.speeds = [20.0, 25.0, 30.0]
        self.started = False

    def _args(self, seed):
        return ["-c", self.cfg, "--seed", str(seed), "--no-step-log", "true",
                "--no-warnings", "true"]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        s = 0 if seed is None else seed
        t = self.traci
        if self.started:
            t.load(self._args(s))
        else:
            t.start(["sumo"] + self._args(s))
            self.started = True
        t.simulationStep(self.warmup)
        t.route.add("ego_route", self.route)
        t.vehicle.add("ego", "ego_route", typeID="ego", depart="now", departLane=str(self.lane),
                      departPos=str(self.pos), departSpeed=str(self.speed))
        while "ego" not in t.simulation.getDepartedIDList():
            t.simulationStep()
        t.vehicle.setSpeedMode("ego", 6)
        t.vehicle.setLaneChangeMode("ego", 0)
        self.target, self.steps = 1, 0
        t.vehicle.setSpeed("ego", self.speeds[self.target])
        return self._obs(), {}

    def _ttc(self, v, leader):
        if not leader:
            return 10.0
        vid, gap = leader
        closing = v - self.traci.vehicle.getSpeed(vid)
        return float(min(10.0, gap / closing)) if closing > 0 else 10.0

    def _obs(self):
        t = self.traci
        v = t.vehicle.getSpeed("ego")
        cur = self._ttc(v, t.vehicle.getLeader("ego", 300.0))
        left = t.vehicle.getNeighbors("ego", 0b010)
        right = t.vehicle.getNeighbors("ego", 0b011)
        lt = self._ttc(v, left[0]) if left else 1.0
        rt = self._ttc(v, right[0]) if right else 1.0
        return np.array([round(v), lt, cur, rt], dtype=np.float32)

    def step(self, action):
        t = self.traci
        lane = t.vehicle.getLaneIndex("ego")
        lanes = t.edge.getLaneNumber(t.vehicle.getRoadID("ego"))
        if action == 0 and lane + 1 < lanes:
            t.vehicle.changeLane("ego", lane + 1, 1.0)
        elif action == 2 and lane > 0:
            t.vehicle.changeLane("ego", lane - 1, 1.0)
        elif action in (3, 4):
            self.target = min(2, max(0, self.target + (1 if action == 3 else -1)))
            t.vehicle.setSpeed("ego", self.speeds[self.target])
        crashed = gone = False
        for _ in range(self.substeps):
            t.simulationStep()
            if "ego" in t.simulation.getCollidingVehiclesIDList():
                crashed = True
                break
            if "ego" not in t.vehicle.getIDList():
                gone = True
                break
        self.steps += 1
        if crashed or gone:
            return np.zeros(4, dtype=np.float32), -1.0 if crashed else 0.0, True, False, {}
        obs = self._obs()
        reward = 0.4 * (obs[0] - 20.0) / 10.0 + 0.1 * (lane == 0)
        return obs, float(reward), False, self.steps >= self.duration, {}

    def close(self):
        if self.started:
            self.traci.close()
            self.started = False


def plain_env(net):
    """`PlainTraciEnv` on one of the shipped nets, read from its files."""
    import tomllib
    import xml.etree.ElementTree as ET

    root = os.path.join(_HERE, "..", "sumo_nets")
    cfg = os.path.join(root, f"{net}.sumocfg")
    with open(os.path.join(root, f"{net}.ego.toml"), "rb") as f:
        ego = tomllib.load(f)
    step = ET.parse(cfg).getroot().find(".//step-length")
    return PlainTraciEnv(cfg, ego["episode"]["warmup_s"], ego["episode"]["duration_s"],
                         1.0 if step is None else float(step.get("value")),
                         ego["ego"]["route"], ego["ego"]["depart_lane"],
                         ego["ego"]["depart_pos"], ego["ego"]["depart_speed"])


def sb3_rate(env, steps):
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", env, seed=0, device="cpu", learning_starts=200)
    t = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--net", default="highway-fast")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--sb3-steps", type=int, default=2000)
    a = p.parse_args()
    home = os.environ.get("SUMO_HOME")
    if home:
        sys.path.append(os.path.join(home, "tools"))
        os.environ["PATH"] = os.path.join(home, "bin") + os.pathsep + os.environ["PATH"]
    pkg, nat, _ = package_rates(a.net, a.episodes)
    rows = [
        {"net": a.net, "measurement": "package env (gymnasium.make), SUMO steps/s", "value": pkg},
        {"net": a.net, "measurement": "native env (crate, same episodes), SUMO steps/s", "value": nat},
        {"net": a.net, "measurement": "package / native", "value": pkg / nat},
    ]
    for r in rows:
        print(json.dumps(r), flush=True)
    if a.sb3_steps > 0:
        plain = plain_env(a.net)
        r_plain = sb3_rate(plain, a.sb3_steps)
        plain.close()
        print(json.dumps({"net": a.net, "value": r_plain,
                          "measurement": "sb3 dqn learn() on plain python traci, policy steps/s"}))
        for resets in ["seeded", "continue"]:
            ours = gym.make("sumo_llm_rl/Sumocfg-v0", sumocfg=a.net, resets=resets)
            r_ours = sb3_rate(ours, a.sb3_steps)
            ours.close()
            for r in [
                {"net": a.net, "measurement": f"sb3 dqn learn() on the package (resets={resets}), policy steps/s", "value": r_ours},
                {"net": a.net, "measurement": f"package (resets={resets}) / plain traci", "value": r_ours / r_plain},
            ]:
                print(json.dumps(r), flush=True)


if __name__ == "__main__":
    main()
