"""Stable-Baselines3's NStepReplayBuffer on one environment's steps, for tests/sb3.rs.

stdin: JSON {"n": N, "gamma": G, "steps": [{"obs", "action", "reward", "next",
"terminated", "truncated"}, ...]}, the last step ending an episode. Prints, per step index,
what SB3 samples there: {"reward", "discount", "done", "next"}."""

import json
import sys

import gymnasium as gym
import numpy as np
from stable_baselines3.common.buffers import NStepReplayBuffer

spec = json.load(sys.stdin)
steps = spec["steps"]
rb = NStepReplayBuffer(
    len(steps) + 1,
    gym.spaces.Box(-1e6, 1e6, (4,), np.float32),
    gym.spaces.Discrete(5),
    device="cpu",
    n_envs=1,
    handle_timeout_termination=True,
    n_steps=spec["n"],
    gamma=spec["gamma"],
)
for s in steps:
    rb.add(
        np.array([s["obs"]], np.float32),
        np.array([s["next"]], np.float32),
        np.array([s["action"]]),
        np.array([s["reward"]], np.float32),
        np.array([s["terminated"] or s["truncated"]]),
        [{"TimeLimit.truncated": s["truncated"]}],
    )
out = []
for i in range(len(steps)):
    b = rb._get_samples(np.array([i]))
    out.append(
        {
            "reward": float(b.rewards[0, 0]),
            "discount": float(b.discounts[0, 0]),
            "done": bool(b.dones[0, 0] > 0.5),
            "next": [float(x) for x in b.next_observations[0]],
        }
    )
print(json.dumps(out))
