//! What an environment is built from, out of the Python arguments: the scenario, the
//! settings (`configs/env.toml`'s, through the crate's own serde types and checks), the
//! backend and the SUMO installation (the crate's discovery and provisioning).

use std::path::{Path, PathBuf};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use sumo_llm_rl::env::vector::VecEnvSpec;
use sumo_llm_rl::env::{EnvConfig, ObsMode, StartKind};
use sumo_llm_rl::named::Named;
use sumo_llm_rl::provision::{self, Discovery};
use sumo_llm_rl::scenario::Scenario;
use sumo_llm_rl::sim::Backend;

/// The arguments every environment class takes (see `sumo_llm_rl.SumoEnv`).
#[derive(Debug, Clone, FromPyObject)]
#[pyo3(from_item_all)]
pub struct Args {
    /// A shipped net's name (`highway-fast`) or a path to a `.sumocfg`.
    pub net: String,
    pub backend: String,
    /// The settings as JSON text (a Python dict, dumped), or None.
    pub config_json: Option<String>,
    /// A TOML file of settings, or None.
    pub config_file: Option<PathBuf>,
    pub obs_mode: Option<String>,
    pub ego_start: String,
    pub sumo_home: Option<PathBuf>,
    /// Where SUMO's output goes (appended); None keeps it for error messages only.
    pub sumo_log: Option<PathBuf>,
}

/// A value of one of the crate's named enums, by the name the binary's flag takes.
fn choice<T: Named>(what: &str, name: &str) -> PyResult<T> {
    T::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "{what}={name:?}: expected one of {}",
            T::names().join(", ")
        ))
    })
}

/// The settings: a dict (JSON) or a TOML file with `configs/env.toml`'s keys, else the
/// binary's default (`configs/env.toml`, else the paper's values); then `obs_mode`. Unknown
/// keys and out-of-range values are `ValueError`s naming the key.
fn env_config(args: &Args, root: &Path) -> PyResult<EnvConfig> {
    let bad = |e: &dyn std::fmt::Display| PyValueError::new_err(e.to_string());
    let mut cfg = match (&args.config_json, &args.config_file) {
        (Some(json), _) => {
            // Through a `Value`: its errors carry no position in a JSON text the user never saw.
            let v: serde_json::Value = serde_json::from_str(json).map_err(|e| bad(&e))?;
            serde_path_to_error::deserialize::<_, EnvConfig>(v).map_err(|e| {
                PyValueError::new_err(format!("config: `{}`: {}", e.path(), e.inner()))
            })?
        }
        (None, Some(file)) => EnvConfig::load(file).map_err(|e| bad(&e))?,
        (None, None) => {
            let default = root.join("configs").join("env.toml");
            if default.is_file() {
                EnvConfig::load(&default).map_err(|e| bad(&e))?
            } else {
                EnvConfig::default()
            }
        }
    };
    if let Some(m) = &args.obs_mode {
        cfg.observation.mode = choice::<ObsMode>("obs_mode", m)?;
    }
    cfg.validate("config").map_err(|e| bad(&e))?;
    if cfg.observation.kinematics {
        return Err(PyValueError::new_err(
            "config: `[observation] kinematics` is not in the Python package yet: its spaces are \
             the paper's four values",
        ));
    }
    Ok(cfg)
}

/// Everything an environment (or each of a vector's) is made of.
pub fn build(args: &Args) -> PyResult<VecEnvSpec> {
    let root = provision::project_root();
    let backend = choice::<Backend>("backend", &args.backend)?;
    let start = choice::<StartKind>("ego_start", &args.ego_start)?;
    let cfg = env_config(args, &root)?;
    let scenario = Scenario::load(&args.net, &root)
        .and_then(|s| s.with_traffic(&cfg.traffic))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let sumo = Discovery::from_env(args.sumo_home.clone(), true)
        .find()
        .map_err(|e| PyRuntimeError::new_err(format!("finding SUMO: {e}")))?;
    Ok(VecEnvSpec {
        backend,
        sumo,
        scenario,
        cfg,
        start,
        log: args.sumo_log.clone(),
    })
}

/// The true bounds of the observation `[speed, TTC left, TTC current, TTC right]` in the
/// mode of the settings. The speed: the ego is inserted at its start's speed and then only
/// ever driven at a target speed (SUMO's setSpeed, which it reaches within its vType's
/// acceleration limits and never exceeds), so it stays within [0, the largest of those],
/// rounded up for the observation's rounding. A TTC is capped at the horizon, a missing lane
/// reads `missing_lane_ttc`, and the quantised modes (paper, geometric) report at least the
/// first 1 s bin.
pub fn bounds(cfg: &EnvConfig, scenario: &Scenario) -> ([f32; 4], [f32; 4]) {
    let o = &cfg.observation;
    let floor = match o.mode {
        ObsMode::Exact => 0.0,
        ObsMode::Paper | ObsMode::Geometric => o.horizon_s.min(1.0),
    };
    let lo = floor.min(o.missing_lane_ttc) as f32;
    let hi = o.horizon_s.max(o.missing_lane_ttc) as f32;
    let ego = &scenario.ego.ego;
    let starts = std::iter::once(ego.main_start().depart_speed)
        .chain(ego.ramp.iter().map(|r| r.depart_speed));
    let fastest = cfg
        .actions
        .target_speeds
        .iter()
        .copied()
        .chain(starts)
        .fold(0.0, f64::max);
    ([0.0, lo, lo, lo], [fastest.ceil() as f32, hi, hi, hi])
}
