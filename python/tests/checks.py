"""Checks of the installed `sumo_llm_rl` package against real SUMO, Gymnasium and
Stable-Baselines3, run by tests/python_pkg.rs. Usage: checks.py COMMAND [ARGS]; each command
prints one JSON object on success and raises (non-zero exit) on a failure.

  api                 check_env on the three scenarios, spaces, errors, GIL release
  replay RUN_DIR      episodes.csv of `eval --agent random` (3 nets x 3 episodes) replayed
  vector              the vector env against single environments with the same seeds
  sb3 OUT_DIR         SB3 DQN 3000 steps through the package and through the vector adapter
  libsumo             the libsumo backend gives the traci backend's first episode
  render OUT_DIR      rgb_array frames, a RecordVideo of an episode, the same records unrendered
  human               check_env with its render check (sumo-gui: needs $DISPLAY, e.g. Xvfb)
  readme FILE         the package README's Python example, run as written
"""

import csv
import json
import os
import sys
import re
import threading
import warnings
from collections import defaultdict

import gymnasium as gym
import numpy as np

import sumo_llm_rl  # noqa: F401  (registers the ids)

IDS = ["sumo_llm_rl/Highway-v0", "sumo_llm_rl/HighwayFast-v0", "sumo_llm_rl/Merge-v0"]
NETS = {"highway": IDS[0], "highway-fast": IDS[1], "merge": IDS[2]}


def expect_error(kind, needle, fn):
    try:
        fn()
    except kind as e:
        assert needle in str(e), f"{kind.__name__} without {needle!r}: {e}"
        return str(e)
    raise AssertionError(f"no {kind.__name__} ({needle!r})")


def gil_released(env):
    """A Python thread keeps counting while reset (SUMO restart and warm-up) runs in Rust."""
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        before = count[0]
        env.reset(seed=1)
        during = count[0] - before
    finally:
        stop.set()
        t.join()
    return during


def continued_resets():
    """resets="continue": an unseeded reset keeps the traffic, deterministically."""
    env = gym.make(IDS[1], resets="continue")
    runs = []
    for _ in range(2):
        env.reset(seed=3)
        for _ in range(5):
            env.step(1)
        obs, info = env.reset()
        assert info["seed"] is None and info["time"] > 125.0, info
        runs.append([obs.tolist()] + [env.step(3)[0].tolist() for _ in range(3)])
    env.close()
    assert runs[0] == runs[1], runs
    return len(runs[0])


def api():
    from gymnasium.utils.env_checker import check_env

    out = {}
    for env_id in IDS:
        env = gym.make(env_id)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped, skip_render_check=True)
        # No warning: in particular every bound is finite (the speed's from the target speeds).
        assert not caught, [str(w.message) for w in caught]
        assert np.isfinite(env.observation_space.high).all(), env.observation_space
        assert env.observation_space.dtype == np.float32 and env.observation_space.shape == (4,)
        assert env.action_space == gym.spaces.Discrete(5)
        out[env_id] = env.unwrapped.max_steps
        env.close()
    # Bounds per observation mode.
    env = gym.make(IDS[1], obs_mode="exact", config={"observation": {"horizon_s": 8.0}})
    space = env.observation_space
    assert space.low.tolist() == [0, 0, 0, 0] and space.high[1:].tolist() == [8, 8, 8], space
    obs, info = env.reset(seed=3)
    assert space.contains(obs) and info["seed"] == 3, (obs, info)
    # Gymnasium's seeding: seed=None after a seed goes on with the next traffic seed.
    assert env.reset()[1]["seed"] == 4 and env.reset()[1]["seed"] == 5
    out["continued"] = continued_resets()
    out["steps_within_bounds"] = within_bounds()
    out["gil_counts_during_reset"] = gil_released(env.unwrapped)
    assert out["gil_counts_during_reset"] > 1000, out
    expect_error(ValueError, "action 7", lambda: env.step(7))
    env.close()
    expect_error(RuntimeError, "closed", lambda: env.unwrapped.step(1))
    # Errors name what is wrong, with the crate's messages.
    expect_error(ValueError, "high_sped", lambda: gym.make(IDS[1], config={"reward": {"high_sped": 1.0}}))
    expect_error(
        ValueError, "actions.target_speeds",
        lambda: gym.make(IDS[1], config={"actions": {"target_speeds": [30.0, 20.0]}}),
    )
    expect_error(ValueError, "obs_mode=\"fuzzy\"", lambda: gym.make(IDS[1], obs_mode="fuzzy"))
    expect_error(ValueError, "backend=\"tcp\"", lambda: gym.make(IDS[1], backend="tcp"))
    expect_error(RuntimeError, "/no/such/sumo", lambda: gym.make(IDS[1], sumo_home="/no/such/sumo"))
    out["unknown_net"] = expect_error(
        ValueError, "no-such-net", lambda: gym.make("sumo_llm_rl/Sumocfg-v0", sumocfg="no-such-net")
    )
    return out


def within_bounds():
    """Every observation of random episodes on each net lies in the observation space."""
    rng = np.random.default_rng(0)
    steps = 0
    for env_id in IDS:
        env = gym.make(env_id)
        space = env.observation_space
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                assert space.contains(obs), (env_id, seed, obs, space)
                obs, _, te, tr, _ = env.step(int(rng.integers(5)))
                steps += 1
                done = te or tr
        env.close()
    return steps


def render(out_dir):
    from gymnasium.utils.passive_env_checker import env_render_passive_checker
    from gymnasium.wrappers import RecordVideo
    import imageio_ffmpeg

    saved = os.environ.pop("DISPLAY", None)
    try:
        no_display = expect_error(RuntimeError, "DISPLAY", lambda: gym.make(IDS[2], render_mode="human"))
    finally:
        if saved is not None:
            os.environ["DISPLAY"] = saved
    assert "rgb_array" in no_display, no_display
    env = gym.make(IDS[2], render_mode="rgb_array", render_size=(320, 120))
    env.reset(seed=1)
    env_render_passive_checker(env.unwrapped)
    frame = env.render()
    assert frame.shape == (120, 320, 3) and frame.dtype == np.uint8, (frame.shape, frame.dtype)
    ego = np.all(frame == [220, 40, 40], axis=-1).sum()
    assert ego > 20, f"{ego} pixels of the ego's red"
    env.close()

    actions = [3, 3, 0, 1, 1, 2, 4, 1, 3, 1] * 5

    def episode(video):
        env = gym.make(IDS[2], render_mode="rgb_array" if video else None)
        if video:
            env = RecordVideo(env, video_folder=out_dir, episode_trigger=lambda e: True, disable_logger=True)
        obs, _ = env.reset(seed=5)
        records = [obs.tolist()]
        for a in actions:
            obs, r, te, tr, info = env.step(a)
            records.append(repr((obs.tolist(), r, te, tr, sorted(info.items()))))
            if te or tr:
                break
        env.close()
        return records

    plain, filmed = episode(False), episode(True)
    assert plain == filmed, "rendering changed the episode"
    videos = [f for f in os.listdir(out_dir) if f.endswith(".mp4")]
    assert len(videos) == 1, videos
    frames, _ = imageio_ffmpeg.count_frames_and_secs(os.path.join(out_dir, videos[0]))
    # The reset's frame, then one per policy step.
    assert frames == len(filmed), (frames, len(filmed))
    return {"frames": frames, "steps": len(filmed) - 1, "ego_pixels": int(ego)}


def human():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(IDS[1])
    check_env(env.unwrapped)
    env.close()
    return {"display": os.environ.get("DISPLAY")}


def readme(path):
    """Runs the first ```python block of the package's README as written."""
    text = open(path, encoding="utf-8").read()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, f"no python example in {path}"
    scope = {}
    exec(compile(blocks[0], path, "exec"), scope)
    return {"lines": blocks[0].count("\n")}


def read_episodes(path):
    episodes = defaultdict(list)
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            episodes[int(row["episode"])].append(row)
    return episodes


def replay(run_dir):
    """Every step of `eval`'s episodes (episode i on seed i) again through the package."""
    compared = {}
    for net, env_id in NETS.items():
        episodes = read_episodes(os.path.join(run_dir, "eval", net, "episodes.csv"))
        assert sorted(episodes) == [0, 1, 2], (net, sorted(episodes))
        env = gym.make(env_id)
        steps = 0
        for ep, rows in sorted(episodes.items()):
            env.reset(seed=ep)
            for k, row in enumerate(rows):
                obs, reward, terminated, truncated, info = env.step(int(row["action"]))
                want = np.array(
                    [float(row[c]) for c in ("obs_speed", "obs_ttc_left", "obs_ttc_current", "obs_ttc_right")],
                    dtype=np.float32,
                )
                where = f"{net} episode {ep} step {k + 1}"
                assert np.array_equal(obs, want), (where, obs, want)
                assert reward == float(row["reward"]), (where, reward, row["reward"])
                done = row["done"] or None
                assert info["done"] == done, (where, info["done"], done)
                assert truncated == (done == "time_limit"), where
                assert terminated == (done is not None and done != "time_limit"), where
                for c in ("ttc_left", "ttc_current", "ttc_right", "speed", "x", "y"):
                    assert info[c] == float(row[c]), (where, c, info[c], row[c])
                for c in ("lc_commanded", "lc_executed", "collision"):
                    assert str(info[c]).lower() == row[c], (where, c)
                assert (k + 1 == len(rows)) == (terminated or truncated), where
                steps += 1
        env.close()
        compared[net] = steps
    return compared


def vector():
    """Environment i of a vector seeded s runs episode k on seed s + i + k * n, exactly as a
    single environment reset with that seed."""
    n, seed, vsteps = 2, 11, 70
    rng = np.random.default_rng(5)
    actions = rng.integers(0, 5, size=(vsteps, n))
    venv = gym.make_vec(IDS[1], num_envs=n)
    assert isinstance(venv, sumo_llm_rl.SumoVectorEnv), type(venv)
    obs, info = venv.reset(seed=seed)
    assert info["reset"]["seed"].tolist() == [seed + i for i in range(n)], info
    got = [[(obs[i].copy(), None, None, None)] for i in range(n)]
    finals = [[] for _ in range(n)]
    begun = [1] * n
    for t in range(vsteps):
        obs, rew, term, trunc, info = venv.step(actions[t])
        for i in range(n):
            got[i].append((obs[i].copy(), rew[i], term[i], trunc[i]))
            if term[i] or trunc[i]:
                assert info["_final_obs"][i], info
                finals[i].append(info["final_obs"][i])
                assert info["final_info"]["done"][i] is not None
                assert info["reset"]["seed"][i] == seed + i + begun[i] * n, info
                begun[i] += 1
    venv.close()
    episodes = 0
    for i in range(n):
        env = gym.make(IDS[1])
        k = 0
        o, _ = env.reset(seed=seed + i)
        want = [(o, None, None, None)]
        f = []
        for t in range(vsteps):
            o, r, te, tr, _ = env.step(int(actions[t][i]))
            if te or tr:
                f.append(o)
                k += 1
                o, _ = env.reset(seed=seed + i + k * n)
            want.append((o, r, te, tr))
        env.close()
        assert k >= 2, f"environment {i} finished only {k} episodes"
        episodes += k
        for t, (a, b) in enumerate(zip(got[i], want)):
            assert np.array_equal(a[0], b[0]) and a[1:] == b[1:], (i, t, a, b)
        assert all(np.array_equal(a, b) for a, b in zip(finals[i], f)) and len(finals[i]) == len(f)
    return {"episodes": episodes, "vector_steps": vsteps}


def sb3(out_dir):
    from stable_baselines3 import DQN
    from stable_baselines3.common.vec_env import VecMonitor

    from sumo_llm_rl.sb3 import SB3VecEnv

    os.makedirs(out_dir, exist_ok=True)
    result = {}
    env = gym.make(IDS[1])
    model = DQN("MlpPolicy", env, seed=0, device="cpu", learning_starts=200)
    model.learn(3000)
    model.save(os.path.join(out_dir, "single.zip"))
    result["single"] = int(model.num_timesteps)
    env.close()
    venv = VecMonitor(SB3VecEnv(num_envs=2, net="highway-fast"))
    model = DQN("MlpPolicy", venv, seed=0, device="cpu", learning_starts=200)
    model.learn(3000)
    model.save(os.path.join(out_dir, "vector.zip"))
    result["vector"] = int(model.num_timesteps)
    result["vector_episodes"] = len(model.ep_info_buffer)
    assert result["vector_episodes"] > 0, "VecMonitor saw no episode end"
    venv.close()
    return result


def libsumo():
    def episode(backend):
        env = gym.make(IDS[1], backend=backend)
        obs, _ = env.reset(seed=2)
        rows = [obs.tolist()]
        for a in [3, 0, 1, 2, 4, 1, 3, 3, 1, 1]:
            obs, r, te, tr, _ = env.step(a)
            rows.append(obs.tolist() + [r, te, tr])
            if te or tr:
                break
        env.close()
        return rows

    lib, tra = episode("libsumo"), episode("traci")
    assert lib == tra, (lib, tra)

    def vector_run(backend):
        v = gym.make_vec(IDS[1], num_envs=3, backend=backend)
        obs, _ = v.reset(seed=7)
        rows = [obs.tolist()]
        for t in range(70):
            obs, r, te, tr, _ = v.step(np.array([(3 * t + i) % 5 for i in range(3)]))
            rows.append([obs.tolist(), r.tolist(), te.tolist(), tr.tolist()])
        v.close()
        return rows

    # A libsumo vector: one worker process (this interpreter) per environment.
    vlib, vtra = vector_run("libsumo"), vector_run("traci")
    assert vlib == vtra, "the libsumo vector drove other episodes than the traci vector"
    ended = sum(sum(row[2]) + sum(row[3]) for row in vlib[1:])
    assert ended >= 3, ended
    return {"steps": len(lib) - 1, "vector_steps": len(vlib) - 1, "vector_episodes_ended": ended}


def main():
    cmd, args = sys.argv[1], sys.argv[2:]
    commands = {
        "api": api, "replay": replay, "vector": vector, "sb3": sb3, "libsumo": libsumo,
        "render": render, "human": human, "readme": readme,
    }
    result = commands[cmd](*args)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
