"""One environment: :class:`SumoEnv`, a :class:`gymnasium.Env` over the crate's ``Env``."""

import os

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _native
from ._args import native_args

#: Traffic seeds drawn for an environment never seeded are below this.
_DRAWN_SEEDS = 2**31


class SumoEnv(gymnasium.Env):
    """The driving environment on one SUMO.

    Args:
        net: a shipped scenario (``highway``, ``highway-fast``, ``merge``) or a ``.sumocfg``.
        sumocfg: a ``.sumocfg`` path (wins over ``net``).
        obs_mode: ``paper`` (default), ``geometric`` or ``exact`` (as ``--obs-mode``).
        backend: ``traci`` (SUMO as a child process) or ``libsumo`` (in this process; one
            simulation per process).
        config: the settings of ``configs/env.toml`` as a dict (same keys; missing ones take
            the paper's values; unknown keys are a ValueError) or a TOML file's path; default:
            ``configs/env.toml``, as the binary.
        render_mode: ``"rgb_array"``: :meth:`render` returns an RGB frame (``H x W x 3``
            uint8) of the ego's surroundings, drawn by the crate's own renderer (no display
            needed; ``gymnasium.wrappers.RecordVideo`` makes videos with it); ``"human"``
            runs sumo-gui instead of sumo (needs an X display, ``$DISPLAY``).
        render_size: ``(width, height)`` of an ``rgb_array`` frame in pixels (5 px per metre).
        ego_start: ``main`` or ``ramp`` (merge), as ``--ego-start``.
        sumo_home: the SUMO to use (as ``--sumo-home``); default: the binary's search
            (``$SUMO_HOME``, ``sumo`` on PATH, the checkout's ``.venv``, provisioned if none).
        sumo_log: a file SUMO's output is appended to.
        resets: ``seeded`` (default): every reset restarts SUMO on a traffic seed (below);
            ``continue``: an unseeded reset after a seeded one keeps the traffic running and
            re-inserts the ego (the binary's ``--train-resets continue``, its training default:
            no warm-up, several times faster for training; deterministic given the last seed).

    Observation: ``Box`` of 4 float32 ``[speed m/s, TTC left, TTC current, TTC right]`` with
    the mode's true bounds; action: ``Discrete(5)``. ``terminated`` on a collision, a merge
    failure, the route's end or goal, a teleport or removal; ``truncated`` on the time limit.
    ``info`` is the crate's step record (``episodes.csv``'s columns: exact TTCs
    ``ttc_left/current/right``, ``lc_commanded``, ``lc_executed``, ``collision_kind``, ...) with
    ``termination`` (why the episode ended, or None), less the record's ``episode`` counter
    (``info["episode"]`` is the monitors' key); ``reset``'s info is the crate's reset record
    (seed, where the ego went in).

    Seeds: ``reset(seed=s)`` runs the episode on traffic seed ``s`` (SUMO restarted with
    ``--seed s`` and warmed up), so an episode depends on its seed alone; ``reset()`` then
    runs ``s + 1``, ``s + 2``, ... (``sumo-llm-rl eval``'s episode ``i`` is ``reset(seed=i)``).
    The first ``reset()`` of an environment never seeded draws its traffic seed from
    ``self.np_random`` (OS entropy).
    """

    # One frame per policy step (1 s of traffic): a video plays in real time.
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 1}

    def __init__(
        self,
        net=None,
        *,
        sumocfg=None,
        obs_mode=None,
        backend="traci",
        config=None,
        render_mode=None,
        render_size=(600, 150),
        ego_start="main",
        sumo_home=None,
        sumo_log=None,
        resets="seeded",
    ):
        if resets not in ("seeded", "continue"):
            raise ValueError(f"resets={resets!r}: expected 'seeded' or 'continue'")
        self._resets = resets
        if render_mode not in (None, "human", "rgb_array"):
            raise ValueError(
                f"render_mode={render_mode!r}: expected None, 'rgb_array' (frames from our "
                "renderer) or 'human' (sumo-gui)"
            )
        if render_mode == "human" and not os.environ.get("DISPLAY"):
            raise RuntimeError(
                "render_mode='human' runs sumo-gui, which needs an X display, and $DISPLAY is "
                "not set; on a headless machine use render_mode='rgb_array' (frames for "
                "gymnasium.wrappers.RecordVideo) or run under xvfb-run"
            )
        width, height = (int(v) for v in render_size)
        self._render_size = (width, height)
        self.render_mode = render_mode
        args = native_args(net, sumocfg, obs_mode, backend, config, ego_start, sumo_home, sumo_log)
        self._native = _native.NativeEnv(args, gui=render_mode == "human")
        low, high = self._native.bounds
        self.observation_space = spaces.Box(
            np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32
        )
        self.action_space = spaces.Discrete(5)
        #: The traffic seed of the next unseeded reset.
        self._next_seed = None

    @property
    def max_steps(self):
        """Policy steps (1 s each) until the episode is truncated."""
        return self._native.max_steps

    @property
    def scenario(self):
        return self._native.scenario

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"options={options!r}: this environment takes no reset options")
        if seed is None and self._resets == "continue" and self._next_seed is not None:
            obs, info = self._native.reset_continue()
            return np.array(obs, dtype=np.float32), info
        if seed is not None:
            traffic = int(seed)
        elif self._next_seed is None:
            traffic = int(self.np_random.integers(_DRAWN_SEEDS))
        else:
            traffic = self._next_seed
        obs, info = self._native.reset(traffic)
        self._next_seed = traffic + 1
        return np.array(obs, dtype=np.float32), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self._native.step(int(action))
        return np.array(obs, dtype=np.float32), reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            # sumo-gui (render_mode="human") draws every step itself.
            return None
        width, height = self._render_size
        rgb = self._native.render(width, height)
        return np.frombuffer(rgb, dtype=np.uint8).reshape(height, width, 3)

    def close(self):
        self._native.close()
        super().close()
