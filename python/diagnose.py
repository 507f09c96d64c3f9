"""Why an agent collides: a measured diagnosis over the run directories it is given.

    python python/diagnose.py RUN_DIR [RUN_DIR ...] [--net merge] [--out FILE.md]

For every run directory (a `train`+`eval` run or `eval --agent idle|sumo`), reads
`eval/<net>/episodes.csv` and, where the run has a model, `model.safetensors`, and prints
Markdown:

- every collision, classified by who hit whom: the ego into its leader (SUMO's rear-end with
  the ego's own lane closing), a follower into the ego (a rear-end with nothing closing ahead),
  a cut-in by the ego (a side or lane-change collision within two steps of a commanded lane
  change), a cut-in into the ego (the other side or lane-change collisions), and where (the
  edge it happened on);
- what the observation said in the three steps before: whether the current-lane TTC read 3 s
  or less in any of them, in the run's observation (`obs_ttc_current`, the paper's grid in the
  paper mode) and in the geometric one (`ttc_current` quantised as the authors decoded it);
- the meta-actions the agent chose in those steps;
- for a model: its greedy Q-values where the observation's current-lane TTC read 3 s or less,
  the share of such states where Q(SLOWER) > Q(FASTER) and the mean gap (the network is
  evaluated here in plain Python from the checkpoint's weights).

Standard library only, so that it runs with the `python3` every machine has.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import struct
import sys
from collections import Counter
from pathlib import Path

ACTIONS = ["LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER"]
# The merge net's edges by what they are (other nets' edges are named as they are).
MERGE_ROADS = {
    "m_in": "m_in (main road before the merge zone)",
    "m_acc": "m_acc (merge zone, beside the acceleration lane)",
    "m_out": "m_out (after the merge)",
    "ramp": "ramp",
}
DANGER_S = 3.0


def episodes(path: Path) -> dict[int, list[dict]]:
    out: dict[int, list[dict]] = {}
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            out.setdefault(int(row["episode"]), []).append(row)
    return out


def geometric(ttc: float) -> float:
    """The authors' decoding of a TTC: 1 s bins, bin + 1, capped at the 10 s horizon."""
    return 10.0 if ttc >= 10.0 else min(math.floor(ttc) + 1.0, 10.0)


def classify(rows: list[dict]) -> tuple[str, str]:
    """Who hit whom in the episode's last row, and where."""
    last = rows[-1]
    kind = last["collision_kind"]
    before = rows[-3:-1] if len(rows) > 1 else []
    changed = any(r["lc_commanded"] == "true" for r in rows[-2:])
    road = last["road"]
    where = "a junction" if road.startswith(":") else MERGE_ROADS.get(road, road)
    if kind == "collision":
        closing = any(float(r["ttc_current"]) < DANGER_S for r in before + [last])
        if changed:
            who = "cut-in by the ego"
        elif closing:
            who = "ego into its leader"
        else:
            who = "follower into the ego"
    elif changed:
        who = "cut-in by the ego"
    else:
        who = "cut-in into the ego"
    return who, where


def load_mlp(path: Path) -> list[tuple[list[list[float]], list[float]]]:
    """The online network's layers (weight rows, bias) from a safetensors file."""
    data = path.read_bytes()
    n = struct.unpack("<Q", data[:8])[0]
    header = json.loads(data[8 : 8 + n])
    body = data[8 + n :]

    def tensor(name: str) -> list[float]:
        t = header[name]
        a, b = t["data_offsets"]
        return list(struct.unpack(f"<{(b - a) // 4}f", body[a:b]))

    layers = []
    i = 0
    while f"q.{i}.weight" in header:
        out_dim, in_dim = header[f"q.{i}.weight"]["shape"]
        w = tensor(f"q.{i}.weight")
        rows = [w[r * in_dim : (r + 1) * in_dim] for r in range(out_dim)]
        layers.append((rows, tensor(f"q.{i}.bias")))
        i += 1
    return layers


def q_values(layers, x: list[float]) -> list[float]:
    h = x
    for k, (w, b) in enumerate(layers):
        h = [sum(wi * hi for wi, hi in zip(row, h)) + bi for row, bi in zip(w, b)]
        if k < len(layers) - 1:
            h = [max(0.0, v) for v in h]
    return h


def obs_of(row: dict) -> list[float]:
    return [float(row[k]) for k in ("obs_speed", "obs_ttc_left", "obs_ttc_current", "obs_ttc_right")]


def diagnose(run: Path, net: str) -> str:
    eps = episodes(run / "eval" / net / "episodes.csv")
    who_where: Counter = Counter()
    seen_obs = seen_geo = 0
    actions_before: Counter = Counter()
    collisions = 0
    for rows in eps.values():
        if rows[-1]["collision"] != "true":
            continue
        collisions += 1
        who_where[classify(rows)] += 1
        before = rows[-4:-1]
        seen_obs += any(float(r["obs_ttc_current"]) <= DANGER_S for r in before)
        seen_geo += any(geometric(float(r["ttc_current"])) <= DANGER_S for r in before)
        actions_before.update(ACTIONS[int(r["action"])] for r in rows[-3:])
    steps = sum(len(r) for r in eps.values())
    chosen = Counter(ACTIONS[int(r["action"])] for rs in eps.values() for r in rs)
    md = [f"### {run.name} on {net}", ""]
    md.append(
        f"{len(eps)} episodes, {steps} steps, {collisions} collisions; actions: "
        + ", ".join(f"{a} {chosen[a]}" for a in ACTIONS)
        + "."
    )
    md += ["", "| who hit whom | where | collisions |", "|---|---|---:|"]
    for (who, where), n in sorted(who_where.items(), key=lambda kv: -kv[1]):
        md.append(f"| {who} | {where} | {n} |")
    if collisions:
        md.append("")
        md.append(
            f"The current-lane TTC read {DANGER_S:.0f} s or less in the three steps before "
            f"{seen_obs} of {collisions} collisions in the run's observation and {seen_geo} in the "
            f"geometric one. Actions in the last three steps: "
            + ", ".join(f"{a} {actions_before[a]}" for a in ACTIONS if actions_before[a])
            + "."
        )
    model = run / "model.safetensors"
    if model.is_file():
        md.append("")
        md.append(q_summary(load_mlp(model), eps))
    md.append("")
    return "\n".join(md)


def q_summary(layers, eps: dict[int, list[dict]]) -> str:
    """Q(SLOWER) against Q(FASTER) where the observation the agent acted on read danger."""
    n = slower_wins = 0
    gap = 0.0
    greedy: Counter = Counter()
    top = []
    for rows in eps.values():
        # Row k's action was chosen on row k-1's observation (the reset's is not recorded).
        for prev in rows[:-1]:
            x = obs_of(prev)
            q = q_values(layers, x)
            top.append(max(q))
            if x[2] > DANGER_S:
                continue
            n += 1
            slower_wins += q[4] > q[3]
            gap += q[4] - q[3]
            greedy[ACTIONS[max(range(5), key=lambda a: q[a])]] += 1
    scale = f"Mean greedy Q over the states acted on: {sum(top) / max(len(top), 1):.2f}. "
    if n == 0:
        return scale + "No state the agent acted on read a current-lane TTC of 3 s or less."
    return scale + (
        f"Where the current-lane TTC read {DANGER_S:.0f} s or less ({n} states acted on): "
        f"Q(SLOWER) > Q(FASTER) in {slower_wins} ({100 * slower_wins / n:.0f} %), mean "
        f"Q(SLOWER) - Q(FASTER) {gap / n:+.3f}; greedy actions there: "
        + ", ".join(f"{a} {greedy[a]}" for a in ACTIONS if greedy[a])
        + "."
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--net", default="merge")
    p.add_argument("--out", type=Path)
    a = p.parse_args()
    text = "\n".join(diagnose(r, a.net) for r in a.runs)
    if a.out:
        a.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
