"""Reference trajectory read with SUMO's official Python client (`traci`), for the
cross-check in tests/crosscheck_python.rs. Reads a JSON job on argv[1]:
{"sumo_args": [...], "warmup": s, "route": [...], "lane": i, "pos": m, "speed": v,
 "steps": n, "range": m}
and prints one JSON object per step: time, ego speed/position, and every vehicle of the
ego's context subscription with its speed and position."""
import json
import sys

import traci
import traci.constants as tc

job = json.loads(sys.argv[1])
traci.start(job["sumo_args"])
traci.simulationStep(job["warmup"])
traci.route.add("ego_route", job["route"])
traci.vehicle.add("ego", "ego_route", typeID="ego", depart="now",
                  departLane=str(job["lane"]), departPos=str(job["pos"]),
                  departSpeed=str(job["speed"]))
while True:
    traci.simulationStep()
    if "ego" in traci.simulation.getDepartedIDList():
        break
traci.vehicle.subscribeContext("ego", tc.CMD_GET_VEHICLE_VARIABLE, job["range"],
                               [tc.VAR_SPEED, tc.VAR_POSITION])
for _ in range(job["steps"]):
    traci.simulationStep()
    res = traci.vehicle.getContextSubscriptionResults("ego") or {}
    if "ego" not in traci.vehicle.getIDList():
        break
    out = {
        "time": traci.simulation.getTime(),
        "ego": [traci.vehicle.getSpeed("ego"), *traci.vehicle.getPosition("ego")],
        "others": {vid: [v[tc.VAR_SPEED], *v[tc.VAR_POSITION]]
                   for vid, v in res.items() if vid != "ego"},
    }
    print(json.dumps(out), flush=True)
traci.close()
