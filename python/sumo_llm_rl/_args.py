"""The arguments every environment of the package takes, checked and put in the form the
native module expects."""

import json
import os


def native_args(net, sumocfg, obs_mode, backend, config, ego_start, sumo_home, sumo_log):
    """The dict ``_native`` builds an environment from (see ``python/src/spec.rs``)."""
    if sumocfg is not None:
        net = os.fspath(sumocfg)
    if net is None:
        raise ValueError("no scenario: pass sumocfg='path/to/x.sumocfg' (or net='highway')")
    config_json = config_file = None
    if isinstance(config, dict):
        config_json = json.dumps(config, allow_nan=True)
    elif isinstance(config, (str, os.PathLike)):
        config_file = os.fspath(config)
    elif config is not None:
        raise ValueError(
            f"config={config!r}: expected a dict of configs/env.toml's settings or a TOML file's path"
        )
    return {
        "net": str(net),
        "backend": str(backend),
        "config_json": config_json,
        "config_file": config_file,
        "obs_mode": None if obs_mode is None else str(obs_mode),
        "ego_start": str(ego_start),
        "sumo_home": None if sumo_home is None else os.fspath(sumo_home),
        "sumo_log": None if sumo_log is None else os.fspath(sumo_log),
    }
