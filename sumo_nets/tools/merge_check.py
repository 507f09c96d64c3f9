#!/usr/bin/env python3
"""Check that ramp traffic in merge.sumocfg really merges through the acceleration lane.

Usage:  .venv/bin/python sumo_nets/tools/merge_check.py [--seeds 1,2,3,4,5] [--end 600] [--sumo BIN]

Follows every ramp vehicle (flow f_ramp) each simulation step and reports, per seed and in total:
how many ramp vehicles were inserted / arrived / still running, where along m_acc (lane 0 = the
200 m acceleration lane) they completed the change into m_acc lane 1 (quantiles), how many stood
still (< 1 m/s) on the acceleration lane or reached its last 10 m, the lowest speed seen on the
acceleration lane, the longest queue on the ramp and acceleration lane, plus teleports and
colliding-vehicle steps (run with --collision.action warn).
"""
import argparse
import os
import statistics as st

HERE = os.path.dirname(os.path.abspath(__file__))
CFG = os.path.join(os.path.dirname(HERE), "merge.sumocfg")
if "SUMO_HOME" not in os.environ:
    try:
        import sumo
        os.environ["SUMO_HOME"] = os.path.dirname(sumo.__file__)
    except ImportError:
        pass
import sumolib  # noqa: E402
import traci  # noqa: E402
import traci.constants as tc  # noqa: E402

ACC, ACC_LEN = "m_acc_0", 200.0


def run(sumo, seed, end):
    traci.start([sumo, "-c", CFG, "--seed", str(seed), "--collision.action", "warn"])
    last = {}                      # ramp vehicle -> (lane, pos) in previous step
    merge_pos, stopped, near_end = [], set(), set()
    min_v, max_queue, tele, coll, dep, arr = 1e9, 0, 0, 0, 0, 0
    while traci.simulation.getTime() < end - 1e-6:
        traci.simulationStep()
        for v in traci.simulation.getDepartedIDList():
            if v.startswith("f_ramp"):
                dep += 1
                traci.vehicle.subscribe(v, [tc.VAR_LANE_ID, tc.VAR_LANEPOSITION, tc.VAR_SPEED])
        arr += sum(v.startswith("f_ramp") for v in traci.simulation.getArrivedIDList())
        tele += traci.simulation.getStartingTeleportNumber()
        coll += traci.simulation.getCollidingVehiclesNumber()
        res = traci.vehicle.getAllSubscriptionResults()
        queue = 0
        for v, r in res.items():
            lane, pos, spd = r[tc.VAR_LANE_ID], r[tc.VAR_LANEPOSITION], r[tc.VAR_SPEED]
            if lane == ACC:
                min_v = min(min_v, spd)
                if spd < 1.0:
                    stopped.add(v)
                if pos > ACC_LEN - 10.0:
                    near_end.add(v)
            if lane in ("ramp_0", ACC) and spd < 5.0:
                queue += 1
            prev = last.get(v)
            if prev and prev[0] == ACC and lane == "m_acc_1":
                merge_pos.append(pos)
            last[v] = (lane, pos)
        max_queue = max(max_queue, queue)
        for v in list(last):
            if v not in res:
                del last[v]
    running = sum(1 for v in traci.vehicle.getIDList() if v.startswith("f_ramp"))
    traci.close()
    return dict(seed=seed, departed=dep, arrived=arr, running=running, merges=len(merge_pos),
                merge_pos=merge_pos, stopped_on_acc=len(stopped), reached_last_10m=len(near_end),
                min_speed_acc=min_v, max_slow_queue=max_queue, teleports=tele, colliding_steps=coll)


def q(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p * len(xs)))] if xs else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--end", type=float, default=600.0)
    ap.add_argument("--sumo", default=sumolib.checkBinary("sumo"))
    a = ap.parse_args()
    allpos = []
    for s in [int(x) for x in a.seeds.split(",")]:
        r = run(a.sumo, s, a.end)
        allpos += r["merge_pos"]
        print("seed %d: ramp departed %d arrived %d running %d | lane changes acc->main %d at m_acc pos"
              " median %.0f m (p10 %.0f, p90 %.0f, max %.0f) | stopped on acc lane %d, reached last 10 m %d,"
              " min speed on acc lane %.1f m/s, max slow (<5 m/s) ramp queue %d | teleports %d,"
              " colliding steps %d"
              % (s, r["departed"], r["arrived"], r["running"], r["merges"], q(r["merge_pos"], .5),
                 q(r["merge_pos"], .1), q(r["merge_pos"], .9), max(r["merge_pos"] or [0]),
                 r["stopped_on_acc"], r["reached_last_10m"], r["min_speed_acc"], r["max_slow_queue"],
                 r["teleports"], r["colliding_steps"]))
    print("all seeds: %d merges, m_acc position of completed change: mean %.1f m, p50 %.0f, p90 %.0f, "
          "p99 %.0f, max %.0f (acceleration lane is %.0f m)"
          % (len(allpos), st.mean(allpos), q(allpos, .5), q(allpos, .9), q(allpos, .99), max(allpos),
             ACC_LEN))


if __name__ == "__main__":
    main()
