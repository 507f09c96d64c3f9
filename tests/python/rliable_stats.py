"""rliable's own numbers for tests/report.rs: the IQM of a score matrix with its stratified
bootstrap 95% interval, and the probability of improvement of x over y with its interval.

stdin: {"x": [[run][task]], "y": [[run][task]], "reps": N}; stdout: one JSON object.
"""

import json
import sys

import numpy as np
from rliable import library as rly
from rliable import metrics


def main():
    d = json.load(sys.stdin)
    x, y = np.array(d["x"], dtype=float), np.array(d["y"], dtype=float)
    reps = int(d["reps"])
    point, ci = rly.get_interval_estimates(
        {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps
    )
    pair_point, pair_ci = rly.get_interval_estimates(
        {"x,y": (x, y)}, metrics.probability_of_improvement, reps=reps
    )
    json.dump(
        {
            "iqm": float(point["x"][0]),
            "iqm_ci": [float(ci["x"][0][0]), float(ci["x"][1][0])],
            "poi": float(np.ravel(pair_point["x,y"])[0]),
            "poi_ci": [float(v) for v in np.ravel(pair_ci["x,y"])],
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main()
