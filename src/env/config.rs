//! Environment settings: observation, actions, reward weights and ego control, read from
//! `configs/env.toml` (every field optional, unknown fields rejected) with the paper's values
//! as defaults.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// How observation values are presented to agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ObsMode {
    /// highway-env's TTC grid as the authors decoded it: the ego's target speed against every
    /// vehicle closing on it (ahead or behind, any lane), three collision points each, TTC =
    /// first occupied 1 s bin + 1; speed rounded (see `env/ttc_grid.rs`).
    Paper,
    /// Our geometric per-lane TTC (gaps bumper to bumper, the ego's actual speed, followers
    /// only on the side lanes), quantised like the authors' decoder; speed rounded.
    Geometric,
    /// The geometric TTC and the speed, continuous.
    Exact,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationConfig {
    pub mode: ObsMode,
    /// TTC cap, seconds (highway-env's horizon).
    pub horizon_s: f64,
    /// TTC reported for a lane that does not exist (the authors: 1 s, "danger").
    pub missing_lane_ttc: f64,
    /// Radius of the context subscription; must cover horizon x closing speed (paper mode:
    /// horizon x the fastest target speed, plus half a truck and a car).
    pub context_range_m: f64,
    /// Radius for the "vehicles nearby" statistic.
    pub nearby_radius_m: f64,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        ObservationConfig {
            mode: ObsMode::Paper,
            horizon_s: 10.0,
            missing_lane_ttc: 1.0,
            context_range_m: 320.0,
            nearby_radius_m: 200.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActionConfig {
    /// FASTER/SLOWER step through these, m/s.
    pub target_speeds: Vec<f64>,
    /// How long a lane-change request is held, seconds.
    pub lane_change_hold_s: f64,
}

impl Default for ActionConfig {
    fn default() -> Self {
        ActionConfig {
            target_speeds: vec![20.0, 25.0, 30.0],
            lane_change_hold_s: 1.0,
        }
    }
}

/// highway-env's highway reward (before normalising to [0, 1]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HighwayReward {
    pub collision: f64,
    pub right_lane: f64,
    pub high_speed: f64,
    pub lane_change: f64,
    pub speed_range: [f64; 2],
    pub normalize: bool,
}

impl Default for HighwayReward {
    fn default() -> Self {
        HighwayReward {
            collision: -1.0,
            right_lane: 0.1,
            high_speed: 0.4,
            lane_change: 0.0,
            speed_range: [20.0, 30.0],
            normalize: true,
        }
    }
}

/// highway-env's merge reward (before normalising to [0, 1]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MergeReward {
    pub collision: f64,
    pub right_lane: f64,
    pub high_speed: f64,
    pub merging_speed: f64,
    pub lane_change: f64,
    pub normalize: bool,
}

impl Default for MergeReward {
    fn default() -> Self {
        MergeReward {
            collision: -1.0,
            right_lane: 0.1,
            high_speed: 0.2,
            merging_speed: -0.5,
            lane_change: -0.05,
            normalize: true,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgoControl {
    /// SUMO speed mode: 6 = respect max acceleration and deceleration, no safe-speed check
    /// (the ego can rear-end, as in highway-env).
    pub speed_mode: i32,
    /// SUMO lane-change mode: 0 = no autonomous changes, our requests executed without
    /// regard to others (the ego can cut in).
    pub lane_change_mode: i32,
    /// How far around the configured position to look for a safe insertion gap, metres.
    pub insert_search_m: f64,
    /// Simulation steps spent looking for a gap (each try or wait costs one) before giving up.
    pub insert_attempts: u32,
    /// A merge ego standing still this long on an acceleration lane has failed.
    pub merge_stuck_s: f64,
}

impl Default for EgoControl {
    fn default() -> Self {
        EgoControl {
            speed_mode: 6,
            lane_change_mode: 0,
            insert_search_m: 300.0,
            insert_attempts: 150,
            merge_stuck_s: 3.0,
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    pub observation: ObservationConfig,
    pub actions: ActionConfig,
    pub reward: HighwayReward,
    pub merge_reward: MergeReward,
    pub ego: EgoControl,
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {error}")]
    Read { path: String, error: std::io::Error },
    #[error("{path}: {error}")]
    Parse {
        path: String,
        error: toml::de::Error,
    },
    #[error("{path}: field `{field}`: {detail}")]
    Invalid {
        path: String,
        field: &'static str,
        detail: String,
    },
}

fn is_positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

impl EnvConfig {
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        let cfg: EnvConfig = toml::from_str(text).map_err(|error| ConfigError::Parse {
            path: path.to_owned(),
            error,
        })?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: p.clone(),
            error,
        })?;
        Self::from_toml(&text, &p)
    }

    pub fn validate(&self, path: &str) -> Result<(), ConfigError> {
        let bad = |field, detail: String| ConfigError::Invalid {
            path: path.to_owned(),
            field,
            detail,
        };
        let s = &self.actions.target_speeds;
        if s.is_empty()
            || s.windows(2).any(|w| w[0] >= w[1])
            || s.iter().any(|v| v.is_nan() || *v < 0.0)
        {
            return Err(bad(
                "actions.target_speeds",
                format!("{s:?}; expected increasing speeds >= 0 m/s"),
            ));
        }
        if !is_positive(self.observation.horizon_s) {
            return Err(bad(
                "observation.horizon_s",
                format!("{}; expected > 0", self.observation.horizon_s),
            ));
        }
        let [lo, hi] = self.reward.speed_range;
        if lo.is_nan() || hi.is_nan() || lo >= hi {
            return Err(bad(
                "reward.speed_range",
                format!("[{lo}, {hi}]; expected low < high"),
            ));
        }
        if !is_positive(self.observation.context_range_m) {
            return Err(bad(
                "observation.context_range_m",
                format!("{}; expected > 0", self.observation.context_range_m),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let c = EnvConfig::default();
        assert_eq!(c.actions.target_speeds, [20.0, 25.0, 30.0]);
        assert_eq!(c.observation.horizon_s, 10.0);
        assert_eq!(c.observation.missing_lane_ttc, 1.0);
        assert_eq!(c.observation.mode, ObsMode::Paper);
        assert_eq!(c.reward.high_speed, 0.4);
        assert_eq!(c.merge_reward.merging_speed, -0.5);
    }

    #[test]
    fn the_shipped_config_is_the_default() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/env.toml");
        assert_eq!(EnvConfig::load(&p).unwrap(), EnvConfig::default());
    }

    #[test]
    fn errors_name_the_field() {
        let e = EnvConfig::from_toml("[reward]\nhigh_sped = 1.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("high_sped"), "{e}");
        let e = EnvConfig::from_toml("[actions]\ntarget_speeds = [30.0, 20.0]\n", "x.toml")
            .unwrap_err();
        assert!(e.to_string().contains("actions.target_speeds"), "{e}");
        let e = EnvConfig::from_toml("[observation]\nmode = \"fuzzy\"\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("fuzzy"), "{e}");
    }
}
