"""Stable-Baselines3's own DQN counters with n_envs environments (DummyVecEnv): per vector
step the step count before it and the exploration rate, at every rollout's start and at the
end the step count, gradient steps and hard target updates, and every finished episode's
step count and length. The environments are tests/sb3.rs's: environment i's k-th episode
lasts length(i, k) steps, every third one cut by its time limit.

argv: a JSON object {"n_envs": [...], "total": T, "dqn": {SB3 DQN keyword arguments}}.
Prints {"<n>": {...}} as JSON."""

import json
import sys

import gymnasium as gym
import numpy as np
import stable_baselines3.dqn.dqn as dqn_module
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv


def length(i, k):
    return 5 + (3 * k + 2 * i) % 7


class Fixed(gym.Env):
    observation_space = gym.spaces.Box(-1e3, 1e3, (4,), np.float32)
    action_space = gym.spaces.Discrete(5)

    def __init__(self, i):
        self.i, self.k, self.t = i, -1, 0

    def obs(self):
        return np.array([self.i, self.k, self.t, 1.0], np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.k += 1
        self.t = 0
        return self.obs(), {}

    def step(self, action):
        self.t += 1
        end = self.t >= length(self.i, self.k)
        cut = end and self.k % 3 == 2
        info = {"ep_len": self.t} if end else {}
        return self.obs(), float(action == 2), end and not cut, cut, info


# Target updates as they happen: DQN's _on_step calls polyak_update on the Q-network's
# parameters (and once more on the batch-norm statistics, none in an MLP).
target_updates = [0]
_polyak = dqn_module.polyak_update


def counting_polyak(params, target_params, tau):
    params = list(params)
    if params:
        target_updates[0] += 1
    _polyak(params, target_params, tau)


dqn_module.polyak_update = counting_polyak


class Record(BaseCallback):
    def __init__(self):
        super().__init__()
        self.steps, self.phases, self.episodes = [], [], []

    def phase(self):
        m = self.model
        self.phases.append([m.num_timesteps, m._n_updates, target_updates[0]])

    def _on_rollout_start(self):
        self.phase()

    def _on_step(self):
        m = self.model
        n = self.training_env.num_envs
        self.steps.append([m.num_timesteps - n, m.exploration_rate])
        for i, done in enumerate(self.locals["dones"]):
            if done:
                self.episodes.append([m.num_timesteps, self.locals["infos"][i]["ep_len"]])
        return True

    def _on_training_end(self):
        self.phase()


def main():
    spec = json.loads(sys.argv[1])
    out = {}
    for n in spec["n_envs"]:
        target_updates[0] = 0
        venv = DummyVecEnv([lambda i=i: Fixed(i) for i in range(n)])
        model = DQN("MlpPolicy", venv, seed=0, device="cpu", **spec["dqn"])
        rec = Record()
        model.learn(total_timesteps=spec["total"], callback=rec)
        out[str(n)] = {
            "steps": rec.steps,
            "phases": rec.phases,
            "episodes": rec.episodes,
            "buffer": int(model.replay_buffer.size() * n),
        }
    print(json.dumps(out))


main()
