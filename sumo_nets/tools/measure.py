#!/usr/bin/env python3
"""Measure the background traffic of a sumo_nets scenario and test ego insertion.

Usage (from anywhere; needs SUMO's python packages `traci` and `sumolib`):

    .venv/bin/python sumo_nets/tools/measure.py highway               # steady state, seeds 1..5, 600 s
    .venv/bin/python sumo_nets/tools/measure.py merge --seeds 1,2 --end 300
    .venv/bin/python sumo_nets/tools/measure.py highway --ego          # ego insertion test
    .venv/bin/python sumo_nets/tools/measure.py highway --sumo /usr/bin/sumo   # another binary

What it does (everything is read from <name>.sumocfg, <name>.net.xml and <name>.ego.toml):

* The main road of every net runs along the x axis (east-bound, y <= 0), so a vehicle's x coordinate
  (front bumper) is its position along the main carriageway. The ego start x0 is the point at
  depart_pos on ego.route[0].
* Region = main carriageway x in [x0 - 400, min(x0 + 30 m/s * duration_s + 400, end of road)],
  i.e. 400 m behind the ego start, everything the ego can reach in the episode and 400 m margin.
  Vehicles on the ramp and on the acceleration lane (merge: lanes ramp_0, :n_merge_2_0, m_acc_0) are
  not counted as main-road vehicles; they are reported separately.
* Steady-state mode (default): runs `--end` seconds with `--collision.action warn`, samples every 1 s
  of simulated time and reports the density (veh/km/lane) and space-mean speed in the region as a
  time series (to choose warmup_s) and averaged over t >= warmup_s, the number of vehicles within
  +-200 m of x0 and within the highway-env equivalent span (highway: [x0, x0+1100], highway-fast:
  [x0, x0+500], merge: +-200 m), the truck share, per-lane densities, slow vehicles, and counts of
  teleports, collisions and emergency braking warnings (parsed from SUMO's log), insertion backlog.
* Ego mode (--ego): after warmup_s adds an `ego` vehicle with traci.route.add/traci.vehicle.add exactly
  as the harness does (departLane, departPos, departSpeed from the toml), records how many steps
  the insertion was delayed, lets SUMO drive it for duration_s (or until it reaches the goal /
  end of route), removes it, waits 10 s and repeats until --end. merge alternates main/ramp starts.
  --clear M first removes the background vehicles on the ego's depart lane within M m of depart_pos.
"""
import argparse
import json
import os
import re
import statistics as st
import sys
import tempfile
import tomllib
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
NETS = os.path.dirname(HERE)
if "SUMO_HOME" not in os.environ:
    try:
        import sumo  # PyPI eclipse-sumo package
        os.environ["SUMO_HOME"] = os.path.dirname(sumo.__file__)
    except ImportError:
        pass
import sumolib  # noqa: E402
import traci  # noqa: E402
import traci.constants as tc  # noqa: E402

SPAN = {"highway": (0.0, 1100.0), "highway-fast": (0.0, 500.0), "merge": (-200.0, 200.0)}
RAMP_LANES = {"ramp_0", ":n_merge_2_0", "m_acc_0"}
V_EGO_MAX = 30.0


def load(name):
    cfg = os.path.join(NETS, name + ".sumocfg")
    root = ET.parse(cfg).getroot()
    netfile = os.path.join(NETS, root.find("input/net-file").get("value"))
    step = float(root.find("time/step-length").get("value"))
    with open(os.path.join(NETS, name + ".ego.toml"), "rb") as f:
        ego = tomllib.load(f)
    net = sumolib.net.readNet(netfile, withInternal=True)
    e = ego["ego"]
    lane = net.getEdge(e["route"][0]).getLane(e["depart_lane"])
    x0, _ = sumolib.geomhelper.positionAtShapeOffset(lane.getShape(), e["depart_pos"])
    main_lanes = len(net.getEdge(e["route"][0]).getLanes())
    xs = [p[0] for ed in net.getEdges() for ln in ed.getLanes() for p in ln.getShape()]
    x_end = max(xs)
    dur = ego["episode"]["duration_s"]
    region = (max(0.0, x0 - 400.0), min(x0 + V_EGO_MAX * dur + 400.0, x_end - 1.0))
    return dict(cfg=cfg, step=step, ego=ego, net=net, x0=x0, main_lanes=main_lanes,
                region=region, x_end=x_end)


def start(sc, sumo, seed, log):
    cmd = [sumo, "-c", sc["cfg"], "--seed", str(seed), "--collision.action", "warn",
           "--no-warnings", "false", "--log", log]
    traci.start(cmd)


def count_log(log):
    txt = open(log, errors="replace").read()
    return {
        "teleport_warnings": len(re.findall(r"[Tt]eleporting vehicle", txt)),
        "collision_warnings": len(re.findall(r"[Cc]ollision", txt)),
        "emergency_braking": len(re.findall(r"emergency braking", txt)),
        "errors": len(re.findall(r"Error", txt)),
    }


def sample(name, sc, res):
    """Statistics of one snapshot of subscription results."""
    lo, hi = sc["region"]
    x0 = sc["x0"]
    s_lo, s_hi = SPAN[name]
    n = 0
    speeds, per_lane, trucks = [], [0] * sc["main_lanes"], 0
    near200 = near400 = span = ramp = acc = slow = 0
    truck_lanes = [0] * sc["main_lanes"]
    for vid, r in res.items():
        if vid.startswith("ego"):
            continue
        x = r[tc.VAR_POSITION][0]
        lane = r[tc.VAR_LANE_ID]
        if lane in RAMP_LANES:
            ramp += 1
            acc += lane == "m_acc_0"
            continue
        if abs(x - x0) <= 200:
            near200 += 1
        if abs(x - x0) <= 400:
            near400 += 1
        if x0 + s_lo <= x <= x0 + s_hi:
            span += 1
        if lo <= x <= hi:
            n += 1
            v = r[tc.VAR_SPEED]
            speeds.append(v)
            slow += v < 10.0
            trucks += r[tc.VAR_TYPE] == "truck"
            idx = int(lane.rsplit("_", 1)[1])
            if lane.startswith("m_acc"):
                idx -= 1  # m_acc lanes 1,2 are the main lanes 0,1
            if 0 <= idx < len(per_lane):
                per_lane[idx] += 1
                if r[tc.VAR_TYPE] == "truck":
                    truck_lanes[idx] += 1
    km = (hi - lo) / 1000.0
    return dict(density=n / km / sc["main_lanes"], n=n, speed=st.mean(speeds) if speeds else 0.0,
                min_speed=min(speeds) if speeds else 0.0, slow=slow, trucks=trucks,
                lane_density=[c / km for c in per_lane], near200=near200, near400=near400, span=span,
                truck_lanes=truck_lanes,
                ramp=ramp, acc_lane=acc)


def run_steady(name, sc, sumo, seed, end):
    log = tempfile.mktemp(suffix=".log")
    start(sc, sumo, seed, log)
    every = int(round(1.0 / sc["step"]))
    vars_ = [tc.VAR_POSITION, tc.VAR_SPEED, tc.VAR_LANE_ID, tc.VAR_TYPE]
    series, teleports, collisions, max_backlog, k = [], 0, 0, 0, 0
    while traci.simulation.getTime() < end - 1e-6:
        traci.simulationStep()
        k += 1
        for vid in traci.simulation.getDepartedIDList():
            traci.vehicle.subscribe(vid, vars_)
        teleports += traci.simulation.getStartingTeleportNumber()
        collisions += traci.simulation.getCollidingVehiclesNumber()
        if k % every == 0:
            max_backlog = max(max_backlog, traci.simulation.getMinExpectedNumber()
                              - traci.vehicle.getIDCount())
            s = sample(name, sc, traci.vehicle.getAllSubscriptionResults())
            s["t"] = traci.simulation.getTime()
            series.append(s)
    traci.close()
    out = dict(seed=seed, series=series, teleports=teleports, colliding_vehicle_steps=collisions,
               max_insertion_backlog=max_backlog, log=count_log(log))
    os.remove(log)
    return out


def summarize(name, sc, runs, warmup):
    keys = ["density", "speed", "min_speed", "slow", "near200", "near400", "span", "n", "trucks", "ramp",
            "acc_lane"]
    post = [s for r in runs for s in r["series"] if s["t"] >= warmup]
    summ = {k: st.mean(s[k] for s in post) for k in keys}
    summ["min_speed"] = min(s["min_speed"] for s in post)
    summ["near200_range"] = (min(s["near200"] for s in post), max(s["near200"] for s in post))
    summ["span_range"] = (min(s["span"] for s in post), max(s["span"] for s in post))
    summ["density_sd"] = st.pstdev(s["density"] for s in post)
    summ["lane_density"] = [st.mean(s["lane_density"][i] for s in post)
                            for i in range(sc["main_lanes"])]
    tl = [sum(s["truck_lanes"][i] for s in post) for i in range(sc["main_lanes"])]
    summ["truck_lane_share"] = [c / max(1, sum(tl)) for c in tl]
    summ["truck_share"] = summ["trucks"] / summ["n"] if summ["n"] else 0.0
    # time series in 10 s bins, averaged over seeds
    bins = {}
    for r in runs:
        for s in r["series"]:
            bins.setdefault(int((s["t"] - 1e-6) // 10) * 10, []).append(s)
    ts = [(b, st.mean(s["density"] for s in v), st.mean(s["speed"] for s in v),
           st.mean(s["near200"] for s in v)) for b, v in sorted(bins.items())]
    return summ, ts


def run_ego(name, sc, sumo, seed, end, clear=0.0):
    log = tempfile.mktemp(suffix=".log")
    start(sc, sumo, seed, log)
    ego, ep = sc["ego"]["ego"], sc["ego"]["episode"]
    starts = [("main", ego)]
    if "ramp" in ego:
        starts.append(("ramp", dict(ego["ramp"], depart_speed=ego["depart_speed"])))
    goal = ep.get("goal")
    t = ep["warmup_s"]
    results, i = [], 0
    while t + ep["duration_s"] < end:
        while traci.simulation.getTime() < t - 1e-6:
            traci.simulationStep()
        kind, e = starts[i % len(starts)]
        vid, rid = "ego%d" % i, "ego_route%d" % i
        removed = 0
        if clear > 0:  # optional: free the insertion spot like highway-env does (see --clear)
            lane_id = "%s_%d" % (e["route"][0], e["depart_lane"])
            for v in traci.lane.getLastStepVehicleIDs(lane_id):
                if abs(traci.vehicle.getLanePosition(v) - e["depart_pos"]) < clear:
                    traci.vehicle.remove(v)
                    removed += 1
        traci.route.add(rid, e["route"])
        traci.vehicle.add(vid, rid, typeID="ego", departLane=str(e["depart_lane"]),
                          departPos=str(e["depart_pos"]), departSpeed=str(e["depart_speed"]))
        t_req, delay_steps = traci.simulation.getTime(), 0
        while vid not in traci.vehicle.getIDList():
            traci.simulationStep()
            delay_steps += 1
            if delay_steps * sc["step"] > 60:
                break
        inserted = vid in traci.vehicle.getIDList()
        t_dep = traci.simulation.getTime()
        reached, coll = False, 0
        while inserted and traci.simulation.getTime() < t_dep + ep["duration_s"] - 1e-6:
            traci.simulationStep()
            coll += vid in traci.simulation.getCollidingVehiclesIDList()
            if vid not in traci.vehicle.getIDList():
                break
            if goal and traci.vehicle.getRoadID(vid) == goal["edge"] and \
                    traci.vehicle.getLanePosition(vid) >= goal["pos"]:
                reached = True
                break
        t_end = traci.simulation.getTime()
        if vid in traci.vehicle.getIDList():
            traci.vehicle.remove(vid)
        elif vid not in traci.simulation.getArrivedIDList() and inserted and not reached:
            pass
        results.append(dict(kind=kind, t_request=t_req, delay_s=round(delay_steps * sc["step"], 2),
                            delay_steps=delay_steps - 1 if delay_steps else 0,
                            inserted=inserted, drove_s=round(t_end - t_dep, 1),
                            reached_goal=reached, ego_collision_steps=coll, removed=removed))
        t = t_end + 10.0
        i += 1
    traci.close()
    out = dict(seed=seed, episodes=results, log=count_log(log))
    os.remove(log)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("name", choices=sorted(SPAN))
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--end", type=float, default=600.0)
    ap.add_argument("--sumo", default=sumolib.checkBinary("sumo"))
    ap.add_argument("--ego", action="store_true", help="ego insertion test instead of steady state")
    ap.add_argument("--clear", type=float, default=0.0,
                    help="ego mode: remove background vehicles on the ego's depart lane within this many"
                         " metres of depart_pos just before vehicle.add (0 = off)")
    ap.add_argument("--json", help="write raw results to this file")
    a = ap.parse_args()
    sc = load(a.name)
    seeds = [int(s) for s in a.seeds.split(",")]
    warmup = sc["ego"]["episode"]["warmup_s"]
    print("%s: sumo=%s x0=%.1f region=[%.0f, %.0f] main lanes=%d warmup=%.0f step=%.1f"
          % (a.name, a.sumo, sc["x0"], *sc["region"], sc["main_lanes"], warmup, sc["step"]))
    if a.ego:
        runs = [run_ego(a.name, sc, a.sumo, s, a.end, a.clear) for s in seeds]
        eps = [e for r in runs for e in r["episodes"]]
        for kind in sorted({e["kind"] for e in eps}):
            ek = [e for e in eps if e["kind"] == kind]
            delayed = [e for e in ek if e["delay_steps"] > 0]
            print("  start=%s episodes=%d inserted=%d delayed=%d (max delay %.1f s, mean over delayed %.2f s)"
                  " reached_goal=%d ego_collisions=%d removed_for_clearing=%d"
                  % (kind, len(ek), sum(e["inserted"] for e in ek), len(delayed),
                     max([e["delay_s"] for e in ek] + [0]),
                     st.mean([e["delay_s"] for e in delayed]) if delayed else 0.0,
                     sum(e["reached_goal"] for e in ek), sum(e["ego_collision_steps"] > 0 for e in ek),
                     sum(e["removed"] for e in ek)))
        print("  log:", [r["log"] for r in runs])
    else:
        runs = [run_steady(a.name, sc, a.sumo, s, a.end) for s in seeds]
        summ, ts = summarize(a.name, sc, runs, warmup)
        print("  time series (10 s bins, mean over seeds): t density[veh/km/lane] speed[m/s] n(+-200m)")
        for b, d, v, n in ts:
            if b % 20 == 0 or b < warmup + 20:
                print("   %4d-%4d  %5.2f  %5.2f  %5.1f" % (b, b + 10, d, v, n))
        print("  after warmup: density %.2f (sd %.2f) veh/km/lane, mean speed %.2f m/s, min speed %.2f,"
              " slow(<10 m/s) %.2f veh, trucks %.1f %%"
              % (summ["density"], summ["density_sd"], summ["speed"], summ["min_speed"],
                 summ["slow"], 100 * summ["truck_share"]))
        print("  per-lane density (lane 0 = right):", ["%.1f" % d for d in summ["lane_density"]])
        print("  truck share per lane (lane 0 = right):", ["%.2f" % d for d in summ["truck_lane_share"]])
        print("  vehicles within +-200 m of x0: mean %.1f range %s; within +-400 m: mean %.1f;"
              " in highway-env span %s: mean %.1f range %s"
              % (summ["near200"], summ["near200_range"], summ["near400"], SPAN[a.name], summ["span"],
                 summ["span_range"]))
        if a.name == "merge":
            print("  ramp+acceleration-lane vehicles: mean %.1f (on acceleration lane %.2f)"
                  % (summ["ramp"], summ["acc_lane"]))
        print("  teleports %s, colliding-vehicle steps %s, max insertion backlog %s, log %s"
              % ([r["teleports"] for r in runs], [r["colliding_vehicle_steps"] for r in runs],
                 [r["max_insertion_backlog"] for r in runs], [r["log"] for r in runs]))
        runs = dict(summary=summ, series=ts, runs=[{k: v for k, v in r.items() if k != "series"}
                                                   for r in runs])
    if a.json:
        with open(a.json, "w") as f:
            json.dump(runs, f, indent=1)


if __name__ == "__main__":
    main()
