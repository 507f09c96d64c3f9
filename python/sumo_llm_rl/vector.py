"""N environments at once: :class:`SumoVectorEnv`, a :class:`gymnasium.vector.VectorEnv` over the
crate's ``VecEnv`` (each environment its own SUMO and thread, stepped in parallel)."""

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _native
from ._args import native_args

_DRAWN_SEEDS = 2**31


class SumoVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` environments (TraCI: SUMO child processes), with Gymnasium 1.x's
    ``AutoresetMode.SAME_STEP``: the step that ends an episode returns the next episode's first
    observation, the finished episode's last one in ``info["final_obs"]`` and its step info in
    ``info["final_info"]`` (masks ``_final_obs``, ``_final_info``); that environment's other
    info is then ``{"reset": <the reset's info>}``, as is every info of ``reset()`` (nested: a
    reset's keys, ``lane`` say, are not a step record's).

    Seeds: ``reset(seed=s)`` starts environment ``i`` on traffic seed ``s + i``; its ``k``-th
    episode after that runs on ``s + i + k * num_envs`` (no two episodes share a seed), as
    ``reset(seed=s + i + k * num_envs)`` of a :class:`~sumo_llm_rl.SumoEnv` would.
    ``reset()`` continues the sequence; a vector never seeded draws ``s`` from OS entropy.
    Takes :class:`~sumo_llm_rl.SumoEnv`'s keyword arguments (no render_mode).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs=1,
        net=None,
        *,
        sumocfg=None,
        obs_mode=None,
        backend="traci",
        config=None,
        ego_start="main",
        sumo_home=None,
        sumo_log=None,
        render_mode=None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: the vector environment has no GUI")
        args = native_args(net, sumocfg, obs_mode, backend, config, ego_start, sumo_home, sumo_log)
        self._native = _native.NativeVecEnv(args, int(num_envs))
        self.num_envs = int(num_envs)
        low, high = self._native.bounds
        self.single_observation_space = spaces.Box(
            np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32
        )
        self.single_action_space = spaces.Discrete(5)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        if options:
            raise ValueError(f"options={options!r}: this environment takes no reset options")
        if isinstance(seed, (list, tuple)):
            seed = self._first_of(seed)
        if seed is None and not self._seeded:
            seed = int(np.random.default_rng().integers(_DRAWN_SEEDS))
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(int(seed))
        obs, infos = self._native.reset(None if seed is None else int(seed))
        self._seeded = True
        vinfo = {}
        for i, info in enumerate(infos):
            vinfo = self._add_info(vinfo, {"reset": info}, i)
        return np.array(obs, dtype=np.float32), vinfo

    def _first_of(self, seeds):
        """Per-environment seeds are accepted when they are the ones the vector uses anyway."""
        s = seeds[0] if seeds else None
        if s is None or list(seeds) != [s + i for i in range(self.num_envs)]:
            raise ValueError(
                f"seed={seeds!r}: environment i starts on seed + i; pass one int (or "
                f"[s, s + 1, ..., s + {self.num_envs - 1}])"
            )
        return s

    def step_native(self, actions):
        """The crate's step as is: observations, rewards, terminated, truncated and one info
        dict per environment (``final_observation`` and ``reset`` on the step that ended an
        episode). The SB3 adapter uses it."""
        actions = np.asarray(actions).reshape(-1)
        if actions.shape[0] != self.num_envs:
            raise ValueError(f"{actions.shape[0]} actions for {self.num_envs} environments")
        return self._native.step([int(a) for a in actions])

    def step(self, actions):
        obs, rewards, terminated, truncated, infos = self.step_native(actions)
        vinfo = {}
        for i, info in enumerate(infos):
            final = info.pop("final_observation", None)
            reset = info.pop("reset", None)
            if final is not None:
                vinfo = self._add_info(
                    vinfo,
                    {"final_obs": np.array(final, dtype=np.float32), "final_info": info},
                    i,
                )
                info = {"reset": reset}
            vinfo = self._add_info(vinfo, info, i)
        return (
            np.array(obs, dtype=np.float32),
            np.array(rewards, dtype=np.float64),
            np.array(terminated, dtype=np.bool_),
            np.array(truncated, dtype=np.bool_),
            vinfo,
        )

    def close_extras(self, **kwargs):
        self._native.close()
