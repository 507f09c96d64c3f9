"""Stable-Baselines3 DQN models for the import test, made by real SB3 (PyPI).

Usage: sb3_models.py OUT_DIR. Writes, into OUT_DIR:
- paper.zip: MlpPolicy 256-256 on the authors' observation space (Box of shape (4, 1)),
  trained a few hundred steps so the online and target networks differ from their init;
- small.zip: MlpPolicy 64-32 on a flat Box(4,);
- wrong_obs.zip (7 inputs), wrong_actions.zip (3 actions), tanh.zip (Tanh activations);
and prints JSON: 100 observations and, per valid model, SB3's Q-values (q_net) and greedy
actions (predict, deterministic) for them.
"""

import json
import os
import sys

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN


class Scene(gym.Env):
    """A stand-in environment with the given spaces: SB3 needs one to build and save."""

    def __init__(self, shape, actions):
        self.observation_space = gym.spaces.Box(low=0.0, high=np.inf, shape=shape, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(actions)
        self.rng = np.random.default_rng(0)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def _obs(self):
        return self.rng.uniform(1.0, 30.0, self.observation_space.shape).astype(np.float32)

    def step(self, action):
        return self._obs(), float(action == 3), False, self.rng.random() < 0.05, {}


def model(shape, actions, net_arch, steps, **kw):
    m = DQN(
        "MlpPolicy",
        Scene(shape, actions),
        policy_kwargs=dict(net_arch=net_arch, **kw),
        learning_starts=50,
        target_update_interval=100,
        seed=3,
        device="cpu",
    )
    m.learn(steps)
    return m


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(7)
    obs = np.stack(
        [rng.uniform(15, 35, 100).round(), *(rng.integers(1, 11, (3, 100)).astype(float))],
        axis=1,
    ).astype(np.float32)
    result = {"observations": obs.tolist(), "models": {}}
    for name, shape, arch in [("paper", (4, 1), [256, 256]), ("small", (4,), [64, 32])]:
        m = model(shape, 5, arch, 400)
        m.save(os.path.join(out, f"{name}.zip"))
        x = torch.as_tensor(obs.reshape((100,) + shape))
        with torch.no_grad():
            q = m.q_net(x).numpy()
        actions, _ = m.predict(obs.reshape((100,) + shape), deterministic=True)
        result["models"][name] = {"q": q.tolist(), "actions": [int(a) for a in actions]}
    model((7,), 5, [16], 60).save(os.path.join(out, "wrong_obs.zip"))
    model((4, 1), 3, [16], 60).save(os.path.join(out, "wrong_actions.zip"))
    model((4, 1), 5, [16], 60, activation_fn=torch.nn.Tanh).save(os.path.join(out, "tanh.zip"))
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
