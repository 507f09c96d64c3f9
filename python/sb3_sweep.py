#!/usr/bin/env python3
"""Stable-Baselines3's DQN on our environment, seed by seed, beside our own DQN and the baselines.

For every seed: train (SB3's DQN through the ``sumo_llm_rl`` Gymnasium package, or our DQN
with ``sumo-llm-rl train``), import the SB3 model with ``sumo-llm-rl import-sb3``, evaluate it
with ``sumo-llm-rl eval`` on the evaluation nets, and collect every net's ``metrics.json`` into
``summary.csv`` (and a mean ± std table on stdout). Resumable: a seed whose step already
finished (``model.zip``, ``model/``, ``eval/<net>/metrics.json``) is not run again; an
unfinished training starts again from scratch. ``--stage train`` only trains (and imports),
``--stage eval`` only evaluates the seeds already trained: two queues, one training at a time.
The pinned SUMO in the checkout's ``.venv`` is used when it is there (``--sumo-home``).

The two settings are the binary's two profiles, with the SB3 learner given exactly what our
``train`` uses in that setting:

- ``--profile paper`` (``--paper``'s): the paper's TTC observation, fresh traffic every training
  episode: episode 0 on traffic seed ``--seed``, episode k on ``training_seed(seed, k) =
  1_000_000 + (seed % 1000) * 100_000 + k`` (``src/agent/rl_env.rs``), never an evaluation seed;
  evaluation with ``--profile paper``.
- ``--profile default`` (what ``cargo run --release -- --net merge.sumocfg`` trains): the
  settings of ``configs/env.toml`` and ``configs/dqn.toml``, fresh traffic every training
  episode as in the paper profile (ours since issue 31; before it, the running traffic
  continued, ``--train-resets continue``, which docs/results.md's SB3 comparison used). Our
  DQN there uses double Q-learning, which SB3's DQN does not have: SB3 refuses it, so compare
  with ``--dqn-config configs/paper/dqn.toml``.

The DQN hyperparameters are read from the profile's ``dqn.toml`` (``configs/paper/dqn.toml``
under ``--profile paper``, ``configs/dqn.toml`` else: the files our ``train`` reads) and given
to SB3 one for one: net_arch = hidden, learning_rate, buffer_size,
learning_starts, batch_size, gamma, train_freq, gradient_steps, target_update_interval,
exploration_*, max_grad_norm, Adam's eps; SB3's loss is the Huber loss with delta 1 and its
target update a hard copy (tau = 1), which the file must agree with.

Examples (from the checkout, with the package installed in the venv that runs this)::

    python python/sb3_sweep.py --net highway-fast --profile paper            # SB3, seeds 42-46, 20k
    python python/sb3_sweep.py --net merge --profile default --learner ours  # our DQN, same cells
    python python/sb3_sweep.py --net merge --profile default --learner idle --seeds 42

Output: ``runs/sb3/<learner>-<profile>-<net>-<steps>/seed-<s>/`` (``--out`` for another root)
with ``model.zip`` (SB3), ``monitor.monitor.csv`` (SB3's training episodes with their
termination), ``train/`` (ours, with ``train.csv``),
``model/`` (the imported checkpoint), ``eval/<net>/{metrics.json,episodes.csv}``,
``timing.json``; ``summary.csv`` in the root.
"""

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
import tomllib
from pathlib import Path

NETS = ("highway", "highway-fast", "merge")
GYM_IDS = {
    "highway": "sumo_llm_rl/Highway-v0",
    "highway-fast": "sumo_llm_rl/HighwayFast-v0",
    "merge": "sumo_llm_rl/Merge-v0",
}
LEARNERS = ("sb3", "ours", "idle", "random")
ROOT = Path(__file__).resolve().parent.parent
# This file sits beside the package's sources (python/sumo_llm_rl, without the built _native):
# import the installed package, not them.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

# DqnConfig keys -> SB3 DQN keyword arguments (same meaning, same unit).
SB3_KEYS = {
    "learning_rate": "learning_rate",
    "buffer_size": "buffer_size",
    "learning_starts": "learning_starts",
    "batch_size": "batch_size",
    "gamma": "gamma",
    "train_freq": "train_freq",
    "gradient_steps": "gradient_steps",
    "target_update_interval": "target_update_interval",
    "exploration_fraction": "exploration_fraction",
    "exploration_initial_eps": "exploration_initial_eps",
    "exploration_final_eps": "exploration_final_eps",
    "max_grad_norm": "max_grad_norm",
    "n_steps": "n_steps",
}
# Our DqnConfig's defaults (src/agent/dqn/config.rs) for keys the file may leave out.
DQN_DEFAULTS = {
    "hidden": [256, 256],
    "learning_rate": 1e-4,
    "buffer_size": 50000,
    "learning_starts": 1000,
    "batch_size": 64,
    "gamma": 0.98,
    "train_freq": 4,
    "gradient_steps": 4,
    "target_update_interval": 1000,
    "exploration_fraction": 0.1,
    "exploration_initial_eps": 1.0,
    "exploration_final_eps": 0.05,
    "max_grad_norm": 10.0,
    "huber_delta": 1.0,
    "adam_eps": 1e-8,
    "overlap": False,
    "double_q": False,
    "n_steps": 1,
}

METRIC_COLUMNS = (
    "success_rate",
    "success_rate_paper",
    "lane_changes_commanded",
    "speed_score",
    "mean_return",
    "mean_length",
    "collisions",
    "merge_failed",
)


def training_seed(seed, k):
    """``src/agent/rl_env.rs``'s ``training_seed``: episode k >= 1 of ``--train-resets seeded``."""
    return 1_000_000 + (seed % 1000) * 100_000 + k % 100_000


def parse_seeds(text):
    seeds = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            raise ValueError(f"--seeds {text!r}: an empty entry")
        lo, sep, hi = part.partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise ValueError(f"--seeds {text!r}: expected e.g. 42-46 or 42,43,44 (non-negative integers)")
        a, b = int(lo), int(hi) if sep else int(lo)
        if b < a:
            raise ValueError(f"--seeds {text!r}: range {part} runs backwards")
        seeds.extend(range(a, b + 1))
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {text!r}: a seed appears twice")
    return seeds


def parse_nets(text):
    nets = [n.strip() for n in text.split(",")]
    for n in nets:
        if n not in NETS:
            raise ValueError(f"--eval-nets {text!r}: {n!r} is not one of {', '.join(NETS)}")
    if len(set(nets)) != len(nets):
        raise ValueError(f"--eval-nets {text!r}: a net appears twice")
    return nets


def find_binary(arg):
    for cand in (arg, os.environ.get("SUMO_LLM_RL_BIN"), ROOT / "target" / "release" / "sumo-llm-rl"):
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return str(cand)
    found = shutil.which(arg or "sumo-llm-rl")
    if found:
        return found
    raise ValueError(
        "no sumo-llm-rl binary: pass --binary PATH, set $SUMO_LLM_RL_BIN, or build "
        "target/release/sumo-llm-rl (cargo build --release)"
    )


def load_dqn(path):
    try:
        table = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"--dqn-config {path}: no such file")
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"--dqn-config {path}: not valid TOML ({e})")
    unknown = set(table) - set(DQN_DEFAULTS) - {"seed"}
    if unknown:
        raise ValueError(f"--dqn-config {path}: unknown keys {sorted(unknown)}")
    cfg = {**DQN_DEFAULTS, **table}
    cfg.pop("seed", None)
    if cfg["huber_delta"] != 1.0:
        raise ValueError(f"--dqn-config {path}: huber_delta = {cfg['huber_delta']}; SB3's loss is Huber with delta 1")
    if cfg["overlap"]:
        raise ValueError(f"--dqn-config {path}: overlap = true is not SB3's order of operations")
    if cfg["double_q"]:
        raise ValueError(
            f"--dqn-config {path}: double_q = true: SB3's DQN has no double Q-learning "
            "(pass --dqn-config configs/paper/dqn.toml)"
        )
    return cfg


def parse_args(argv):
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="See the module docstring (python/sb3_sweep.py) and docs/results.md.",
    )
    p.add_argument("--net", required=True, choices=NETS, help="training net")
    p.add_argument(
        "--profile",
        required=True,
        choices=("paper", "default"),
        help="paper: the paper's settings (configs/paper/); default: ours (configs/)",
    )
    p.add_argument("--learner", default="sb3", choices=LEARNERS, help="sb3 (default), ours, or a baseline (eval only)")
    p.add_argument("--seeds", default="42-46", help="e.g. 42-46 or 42,44 (default 42-46)")
    p.add_argument("--steps", type=int, default=20000, help="training steps (default 20000)")
    p.add_argument("--eval-nets", default=",".join(NETS), help="default highway,highway-fast,merge")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes per net (default 100)")
    p.add_argument("--out", default=None, help="root of the cells (default runs/sb3/<learner>-<profile>-<net>-<steps>)")
    p.add_argument("--dqn-config", default=None, help="default: the profile's dqn.toml")
    p.add_argument("--env-config", default=None, help="default: the profile's env.toml")
    p.add_argument("--obs-mode", default=None, choices=("paper", "geometric", "exact"), help="as the binary's --obs-mode")
    p.add_argument("--ego-start", default="main", choices=("main", "ramp"))
    p.add_argument("--binary", default=None, help="sumo-llm-rl (default: $SUMO_LLM_RL_BIN, target/release, PATH)")
    p.add_argument(
        "--sumo-home",
        default=None,
        help="the SUMO to use (as the binary's --sumo-home); default: the pinned SUMO in the "
        "checkout's .venv when it is there (docs/results.md's SUMO 1.28), else the binary's search",
    )
    p.add_argument(
        "--stage",
        default="all",
        choices=("all", "train", "eval"),
        help="train: train (and import) only; eval: evaluate the seeds already trained, skip the "
        "others; all (default): both",
    )
    p.add_argument("--jobs", type=int, default=1, help="eval --jobs (default 1)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    a = p.parse_args(argv)
    try:
        a.seed_list = parse_seeds(a.seeds)
        a.eval_net_list = parse_nets(a.eval_nets)
        if a.steps <= 0:
            raise ValueError(f"--steps {a.steps}: must be positive")
        if a.episodes <= 0:
            raise ValueError(f"--episodes {a.episodes}: must be positive")
        if a.jobs <= 0 or a.threads <= 0:
            raise ValueError("--jobs and --threads must be positive")
        settings = ROOT / "configs" / ("paper" if a.profile == "paper" else "")
        a.env_config = a.env_config or str(settings / "env.toml")
        a.dqn_config = a.dqn_config or str(settings / "dqn.toml")
        if not Path(a.env_config).is_file():
            raise ValueError(f"--env-config {a.env_config}: no such file")
        if a.ego_start == "ramp" and a.net != "merge":
            raise ValueError("--ego-start ramp: only the merge net has a ramp")
        a.dqn = load_dqn(a.dqn_config)
        a.binary = find_binary(a.binary)
        if a.sumo_home is None:
            pinned = sorted(ROOT.glob(".venv/lib/python*/site-packages/sumo"))
            a.sumo_home = str(pinned[-1]) if pinned and (pinned[-1] / "bin" / "sumo").is_file() else None
        elif not Path(a.sumo_home).is_dir():
            raise ValueError(f"--sumo-home {a.sumo_home}: no such directory")
    except ValueError as e:
        p.error(str(e))
    if a.out is None:
        a.out = str(ROOT / "runs" / "sb3" / f"{a.learner}-{a.profile}-{a.net}-{a.steps}")
    return a


def binary_flags(a):
    """The flags every binary call of this setting takes."""
    flags = ["--profile", a.profile, "--env-config", a.env_config, "--quiet"]
    if a.obs_mode:
        flags += ["--obs-mode", a.obs_mode]
    if a.sumo_home:
        flags += ["--sumo-home", a.sumo_home]
    return flags


def run(cmd, log):
    print("+", " ".join(cmd), flush=True)
    with open(log, "a") as f:
        f.write("+ " + " ".join(cmd) + "\n")
        f.flush()
        r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT)
    if r.returncode != 0:
        raise RuntimeError(f"{cmd[1]} failed with exit status {r.returncode}; see {log}")


def training_resets(env, seed, seeded):
    """``env`` whose training episodes start as our ``train``'s do (``EnvAdapter`` in
    ``src/agent/rl_env.rs``): episode 0 on traffic seed ``seed``, episode k on
    ``training_seed(seed, k)`` (``seeded``) or in the running traffic. The seed SB3 passes to
    its first reset is ignored. ``.fallbacks`` lists the continued episodes that found no safe
    gap for the ego and took fresh traffic from their training seed instead, as the crate's
    vector env does (``EpisodeStart::ContinueOr``); our single-env ``train`` stops there."""
    import gymnasium

    class TrainingResets(gymnasium.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.k = 0
            self.fallbacks = []

        def reset(self, *, seed=None, options=None):
            k, self.k = self.k, self.k + 1
            if k == 0:
                return self.env.reset(seed=first)
            if seeded:
                return self.env.reset(seed=training_seed(first, k))
            try:
                return self.env.reset()  # resets="continue": the traffic goes on
            except (RuntimeError, ValueError) as e:
                if "could not insert the ego" not in str(e):
                    raise
                self.fallbacks.append(k)
                return self.env.reset(seed=training_seed(first, k))

    first = seed
    return TrainingResets(env)


def train_sb3(a, seed, cell):
    os.environ.setdefault("OMP_NUM_THREADS", str(a.threads))
    import gymnasium
    import torch
    import sumo_llm_rl  # noqa: F401  (registers the ids)
    from stable_baselines3 import DQN
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(a.threads)
    seeded = True
    obs_mode = a.obs_mode or ("paper" if a.profile == "paper" else None)
    env = gymnasium.make(
        GYM_IDS[a.net],
        obs_mode=obs_mode,
        config=a.env_config,
        ego_start=a.ego_start,
        resets="seeded" if seeded else "continue",
        sumo_log=str(cell / "sumo.log"),
        sumo_home=a.sumo_home,
    )
    env = resets = training_resets(env, seed, seeded)
    env = Monitor(env, str(cell / "monitor"), info_keywords=("termination",))
    d = a.dqn
    kwargs = {sb3: d[ours] for ours, sb3 in SB3_KEYS.items()}
    model = DQN(
        "MlpPolicy",
        env,
        tau=1.0,
        policy_kwargs={"net_arch": list(d["hidden"]), "optimizer_kwargs": {"eps": d["adam_eps"]}},
        seed=seed,
        device="cpu",
        verbose=0,
        **kwargs,
    )
    model.learn(total_timesteps=a.steps)
    tmp = cell / "model.tmp.zip"
    model.save(tmp)
    env.close()
    os.replace(tmp, cell / "model.zip")
    return resets.fallbacks


def cell_dir(a, seed):
    return Path(a.out) / f"seed-{seed}"


def do_cell(a, seed):
    cell = cell_dir(a, seed)
    if a.stage == "eval" and a.learner in ("sb3", "ours") and not cell.is_dir():
        print(f"seed {seed}: not trained yet, skipped", flush=True)
        return False
    cell.mkdir(parents=True, exist_ok=True)
    log = str(cell / "log.txt")
    timing_path = cell / "timing.json"
    timing = json.loads(timing_path.read_text()) if timing_path.is_file() else {}

    def save_timing():
        timing_path.write_text(json.dumps(timing, indent=1))

    model = None
    train = a.stage in ("all", "train")
    if a.learner == "sb3":
        model = cell / "model"
        if not (cell / "model.zip").is_file():
            if not train:
                print(f"seed {seed}: not trained yet, skipped", flush=True)
                return False
            t = time.time()
            fallbacks = train_sb3(a, seed, cell)
            timing["train_s"] = round(time.time() - t, 1)
            timing["continue_fallbacks"] = fallbacks  # training episodes that got fresh traffic
            save_timing()
        if not (model / "model.safetensors").is_file():
            run([a.binary, "import-sb3", str(cell / "model.zip"), "--out", str(model)], log)
    elif a.learner == "ours":
        model = cell / "train"
        if not (cell / "train.done").is_file():
            if not train:
                print(f"seed {seed}: not trained yet, skipped", flush=True)
                return False
            t = time.time()
            cmd = [a.binary, "train", "--net", a.net, "--seed", str(seed), "--steps", str(a.steps),
                   "--out", str(model), "--ego-start", a.ego_start, "--overwrite"]
            run(cmd + binary_flags(a), log)
            timing["train_s"] = round(time.time() - t, 1)
            save_timing()
            (cell / "train.done").write_text("")
    if a.stage == "train":
        return False
    for net in a.eval_net_list:
        if (cell / "eval" / net / "metrics.json").is_file():
            continue
        t = time.time()
        out = cell / "runs" / net
        cmd = [a.binary, "eval", "--eval-nets", net, "--episodes", str(a.episodes), "--seed", str(seed),
               "--jobs", str(a.jobs), "--ego-start", a.ego_start, "--out", str(out), "--overwrite"]
        cmd += ["--model", str(model)] if model else ["--agent", a.learner]
        run(cmd + binary_flags(a), log)
        found = list(out.rglob("metrics.json"))
        if len(found) != 1:
            raise RuntimeError(f"eval on {net} wrote {len(found)} metrics.json under {out}; see {log}")
        dest = cell / "eval" / net
        dest.mkdir(parents=True, exist_ok=True)
        for name in ("episodes.csv", "metrics.json"):  # metrics.json last: it marks the net done
            src = found[0].parent / name
            if src.is_file():
                shutil.copyfile(src, dest / (name + ".tmp"))
                os.replace(dest / (name + ".tmp"), dest / name)
        timing[f"eval_{net}_s"] = round(time.time() - t, 1)
        save_timing()
    return True


def row(a, seed, net):
    cell = cell_dir(a, seed)
    m = json.loads((cell / "eval" / net / "metrics.json").read_text())
    terms = m.get("terminations", {})
    timing_path = cell / "timing.json"
    timing = json.loads(timing_path.read_text()) if timing_path.is_file() else {}
    r = {
        "learner": a.learner,
        "profile": a.profile,
        "train_net": a.net,
        "steps": a.steps if a.learner in ("sb3", "ours") else "",
        "seed": seed,
        "eval_net": net,
        "episodes": m["episodes"],
    }
    for k in METRIC_COLUMNS:
        if k == "collisions":
            r[k] = terms.get("collision", 0)
        elif k == "merge_failed":
            r[k] = terms.get("merge_failed", 0)
        else:
            r[k] = m[k]
    r["train_s"] = timing.get("train_s", "")
    r["eval_s"] = timing.get(f"eval_{net}_s", "")
    return r


def mean_std(xs):
    if len(xs) == 1:
        return f"{xs[0]:.3f}"
    return f"{statistics.mean(xs):.3f} ± {statistics.stdev(xs):.3f}"


def main(argv=None):
    a = parse_args(sys.argv[1:] if argv is None else argv)
    Path(a.out).mkdir(parents=True, exist_ok=True)
    failed = []
    for seed in a.seed_list:
        print(f"== {a.learner} {a.profile} {a.net} {a.steps} seed {seed} -> {cell_dir(a, seed)}", flush=True)
        try:
            do_cell(a, seed)
        except RuntimeError as e:
            print(f"seed {seed}: {e}", file=sys.stderr, flush=True)
            failed.append(seed)
    # The summary covers every evaluated seed under --out, not only this call's.
    evaluated = sorted(
        int(d.name[5:]) for d in Path(a.out).glob("seed-*")
        if d.name[5:].isdigit() and all((d / "eval" / n / "metrics.json").is_file() for n in a.eval_net_list)
    )
    rows = [row(a, s, n) for s in evaluated for n in a.eval_net_list]
    if rows:
        with open(Path(a.out) / "summary.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"\n{a.learner}, profile {a.profile}, trained on {a.net}, {a.steps} steps, "
              f"seeds {evaluated}: mean ± sample std over seeds")
        print("| eval net | SR | SR no coll. | LC | speed | mean return |")
        print("|---|---|---|---|---|---|")
        for net in a.eval_net_list:
            rs = [r for r in rows if r["eval_net"] == net]
            cols = [mean_std([float(r[k]) for r in rs]) for k in
                    ("success_rate", "success_rate_paper", "lane_changes_commanded", "speed_score", "mean_return")]
            print(f"| {net} | " + " | ".join(cols) + " |")
        print(f"\nsummary: {Path(a.out) / 'summary.csv'}")
    if failed:
        print(f"failed seeds: {failed} (rerun the same command to retry them)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
