"""Stable-Baselines3's ``VecEnv`` on top of :class:`~sumo_llm_rl.SumoVectorEnv`.

The crate's vector already resets the way SB3 expects (in the step that ended the episode),
so this is a renaming: ``infos`` is a list of dicts, each the step record, with
``terminal_observation`` (the finished episode's last observation) and
``TimeLimit.truncated`` on the step that ended an episode, and ``dones = terminated or
truncated``::

    from stable_baselines3 import DQN
    from sumo_llm_rl.sb3 import SB3VecEnv
    venv = SB3VecEnv(num_envs=4, net="highway-fast")
    DQN("MlpPolicy", venv).learn(10_000)

Needs ``stable-baselines3`` (``pip install ./python[sb3]``).
"""

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector import SumoVectorEnv


class SB3VecEnv(VecEnv):
    """Takes :class:`~sumo_llm_rl.SumoVectorEnv`'s arguments, or one ready ``vector=``."""

    def __init__(self, num_envs=1, net=None, *, vector=None, seed=None, **kwargs):
        self.vector = vector if vector is not None else SumoVectorEnv(num_envs, net, **kwargs)
        super().__init__(
            self.vector.num_envs,
            self.vector.single_observation_space,
            self.vector.single_action_space,
        )
        self._seed = seed
        self._actions = None

    def reset(self):
        obs, _ = self.vector.reset(seed=self._seed)
        # SB3 seeds once (`seed()` before `reset()`); later resets continue the sequence.
        self._seed = None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.vector.step_native(self._actions)
        obs = np.array(obs, dtype=np.float32)
        for i, info in enumerate(infos):
            final = info.pop("final_observation", None)
            info.pop("reset", None)
            if final is not None:
                info["terminal_observation"] = np.array(final, dtype=np.float32)
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        dones = np.logical_or(terminated, truncated)
        return obs, np.array(rewards, dtype=np.float32), dones, infos

    def close(self):
        self.vector.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.vector, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        raise AttributeError(f"cannot set {attr_name!r}: the environments live in Rust")

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise AttributeError(f"cannot call {method_name!r}: the environments live in Rust")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]
