"""The sumo-llm-rl driving environment as Gymnasium environments.

SUMO traffic, the paper's observation ``[speed, TTC left, TTC current, TTC right]`` and its
five meta-actions (0 LANE_LEFT, 1 IDLE, 2 LANE_RIGHT, 3 FASTER, 4 SLOWER). The environment is
the Rust crate's (``sumo_llm_rl._native``); this package only adapts it to Gymnasium.

Registered ids (``gymnasium.make(id, **kwargs)``; ``gymnasium.make_vec`` builds the native
:class:`SumoVectorEnv`):

- ``sumo_llm_rl/Highway-v0``, ``sumo_llm_rl/HighwayFast-v0``, ``sumo_llm_rl/Merge-v0``: the
  shipped scenarios;
- ``sumo_llm_rl/Sumocfg-v0``: any scenario, ``sumocfg="path/to/x.sumocfg"`` (with its
  ``x.ego.toml``); ``sumocfg=`` also overrides the scenario of the other ids.

See :class:`SumoEnv` for the arguments.
"""

import gymnasium

from ._native import PINNED_SUMO
from .env import SumoEnv
from .vector import SumoVectorEnv

__all__ = ["SumoEnv", "SumoVectorEnv", "PINNED_SUMO", "IDS"]

#: Registered id -> the shipped scenario it runs.
IDS = {
    "sumo_llm_rl/Highway-v0": "highway",
    "sumo_llm_rl/HighwayFast-v0": "highway-fast",
    "sumo_llm_rl/Merge-v0": "merge",
    "sumo_llm_rl/Sumocfg-v0": None,
}


def _register():
    for env_id, net in IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="sumo_llm_rl.env:SumoEnv",
            vector_entry_point="sumo_llm_rl.vector:SumoVectorEnv",
            # The time limit is the environment's own (truncated); no TimeLimit wrapper.
            max_episode_steps=None,
            kwargs={} if net is None else {"net": net},
        )


_register()
