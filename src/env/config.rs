//! Environment settings: observation, actions, reward weights and ego control, read from
//! `configs/env.toml` (every field optional, unknown fields rejected) with the paper's values
//! as defaults.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// How observation values are presented to agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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

impl crate::named::Named for ObsMode {
    const ALL: &'static [Self] = &[ObsMode::Paper, ObsMode::Geometric, ObsMode::Exact];

    fn name(self) -> &'static str {
        match self {
            ObsMode::Paper => "paper",
            ObsMode::Geometric => "geometric",
            ObsMode::Exact => "exact",
        }
    }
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
    /// Ours: the current-lane reading is at most this many times the time headway to the
    /// leader (bumper gap over the ego's speed), quantised like the TTC. A TTC alone reads
    /// "clear" behind a leader at the ego's own speed however close it is; unset: the TTC
    /// alone (the paper).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub headway_factor: Option<f64>,
    /// Ours: each side lane's reading is at most this many times the time gap to the nearer of
    /// that lane's leader and follower (bumper gaps over the ego's speed; 0 for a car
    /// alongside). The paper's grid reads a car alongside at the ego's speed as "clear";
    /// unset: the TTC alone (the paper).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side_headway_factor: Option<f64>,
    /// Ours: the observation also carries each lane's gaps and closing speeds ahead and
    /// behind (`observation::LaneKinematics`, 12 values after the paper's 4), which tell a
    /// close car at the ego's speed from an empty lane; false: the paper's four values.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub kinematics: bool,
}

impl From<ObsMode> for ObservationConfig {
    /// The paper's observation in `mode`.
    fn from(mode: ObsMode) -> Self {
        ObservationConfig {
            mode,
            ..ObservationConfig::default()
        }
    }
}

impl ObservationConfig {
    /// How many values an agent observes.
    pub fn width(&self) -> usize {
        if self.kinematics {
            super::observation::MAX_FEATURES
        } else {
            super::observation::PAPER_FEATURES
        }
    }
}

impl Default for ObservationConfig {
    fn default() -> Self {
        ObservationConfig {
            mode: ObsMode::Paper,
            horizon_s: 10.0,
            missing_lane_ttc: 1.0,
            context_range_m: 320.0,
            nearby_radius_m: 200.0,
            headway_factor: None,
            side_headway_factor: None,
            kinematics: false,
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

/// The reward training optimises, where it differs from the reward evaluation reports
/// (`[reward]` / `[merge_reward]`, whose returns every agent and baseline is measured in).
/// Unset fields take the evaluation reward's own: the paper trains on what it reports.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingReward {
    /// A collision's weight in the training reward as this many steps of the best reward
    /// (`high_speed + right_lane`: 0.5 on the highways, 0.3 on merge), negated; unset: the
    /// reward's own `collision` (-1). Relative, so that one value prices a collision against
    /// speed alike on every net.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision_steps: Option<f64>,
    /// The same for the merge reward (`[merge_reward]`) alone; unset: `collision_steps`. The
    /// two rewards pay speed differently (0.4 against 0.2 at the top target), so one price of
    /// a collision in steps does not buy the same safety on both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub merge_collision_steps: Option<f64>,
    /// The merge reward's `high_speed` weight in training; unset: `[merge_reward]`'s (0.2,
    /// highway-env's). The merge reward pays half the highway's for speed over a route that
    /// ends, so re-accelerating after a merge is worth a few tenths of a point in all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub merge_high_speed: Option<f64>,
    /// The highway reward's `speed_range` in training: the speeds over which `high_speed` is
    /// paid, in full from the top one on; unset: `[reward]`'s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_range: Option<[f64; 2]>,
    /// Whether the training reward is normalised to [0, 1] (the reward's own `normalize`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub normalize: Option<bool>,
    /// Where an episode ends at a goal (merge), weight each step's training reward but a
    /// collision's by the metres the ego covers in it over [`PER_METRE_REFERENCE_M`]: a
    /// return per metre, which no longer pays for time spent on the way to the goal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub per_metre: Option<bool>,
}

/// The metres of one policy step that weigh 1 under `per_metre`: a second at 25 m/s, the
/// middle target speed (IDLE's).
pub const PER_METRE_REFERENCE_M: f64 = 25.0;

impl TrainingReward {
    /// Trains on the evaluation reward itself (the paper).
    pub fn is_paper(&self) -> bool {
        self.collision_steps.is_none()
            && self.merge_collision_steps.is_none()
            && self.merge_high_speed.is_none()
            && self.speed_range.is_none()
            && self.normalize.is_none()
            && self.per_metre.is_none()
    }

    /// The highway reward's weights as training uses them.
    pub fn highway(&self, w: &HighwayReward) -> HighwayReward {
        HighwayReward {
            collision: self
                .collision_steps
                .map_or(w.collision, |n| -n * (w.high_speed + w.right_lane)),
            speed_range: self.speed_range.unwrap_or(w.speed_range),
            normalize: self.normalize.unwrap_or(w.normalize),
            ..w.clone()
        }
    }

    /// The merge reward's weights as training uses them.
    pub fn merge(&self, w: &MergeReward) -> MergeReward {
        let high_speed = self.merge_high_speed.unwrap_or(w.high_speed);
        MergeReward {
            collision: self
                .merge_collision_steps
                .or(self.collision_steps)
                .map_or(w.collision, |n| -n * (high_speed + w.right_lane)),
            high_speed,
            normalize: self.normalize.unwrap_or(w.normalize),
            ..w.clone()
        }
    }

    fn validate(&self, reward: &HighwayReward, merge: &MergeReward) -> Result<(), Invalid> {
        if let Some(n) = self.collision_steps {
            finite_from("training.collision_steps", n, 0.0, true)?;
        }
        if let Some(n) = self.merge_collision_steps {
            finite_from("training.merge_collision_steps", n, 0.0, true)?;
        }
        if let Some(w) = self.merge_high_speed {
            finite_from("training.merge_high_speed", w, 0.0, false)?;
        }
        self.highway(reward)
            .validate()
            .map_err(|(_, d)| ("training", format!("with [reward]: {d}")))?;
        self.merge(merge)
            .validate()
            .map_err(|(_, d)| ("training", format!("with [merge_reward]: {d}")))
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
    /// The background traffic (`[traffic]`; the net's own by default).
    pub traffic: crate::traffic::Traffic,
    /// What training optimises where it is not the evaluation reward (`[training]`).
    #[serde(skip_serializing_if = "TrainingReward::is_paper")]
    pub training: TrainingReward,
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

impl EnvConfig {
    /// These settings with a scenario's own target speeds: FASTER and SLOWER step through
    /// them, and the reward's speed range spans them.
    pub fn with_target_speeds(mut self, speeds: Vec<f64>) -> EnvConfig {
        if let (Some(lo), Some(hi)) = (speeds.first(), speeds.last()) {
            self.reward.speed_range = [*lo, *hi];
        }
        self.actions.target_speeds = speeds;
        self
    }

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

    /// Checks every field (the limits are on the structs above); the error names the file,
    /// the field, its value and what is accepted.
    pub fn validate(&self, path: &str) -> Result<(), ConfigError> {
        let bad = |field, detail: String| ConfigError::Invalid {
            path: path.to_owned(),
            field,
            detail,
        };
        self.observation.validate().map_err(|(f, d)| bad(f, d))?;
        self.actions.validate().map_err(|(f, d)| bad(f, d))?;
        self.reward.validate().map_err(|(f, d)| bad(f, d))?;
        self.merge_reward.validate().map_err(|(f, d)| bad(f, d))?;
        self.ego.validate().map_err(|(f, d)| bad(f, d))?;
        self.training
            .validate(&self.reward, &self.merge_reward)
            .map_err(|(f, d)| bad(f, d))?;
        self.traffic.validate().map_err(|(f, d)| bad(f, d))
    }
}

/// A field that failed its check: its name and what is wrong.
type Invalid = (&'static str, String);

/// `x` (named `field`) must be finite and at least `min` (above `min` with `strict`).
fn finite_from(field: &'static str, x: f64, min: f64, strict: bool) -> Result<(), Invalid> {
    let ok = x.is_finite() && if strict { x > min } else { x >= min };
    if ok {
        return Ok(());
    }
    let op = if strict { ">" } else { ">=" };
    Err((field, format!("{x}; expected a finite number {op} {min}")))
}

/// The longest duration a setting may give, in seconds. SUMO keeps time as 64-bit
/// milliseconds and refuses a duration past its range ("Duration parameter exceeds the time
/// value range") mid-run; a bound well inside it (about 31 years) is checked up front.
pub const MAX_DURATION_S: f64 = 1e9;

/// A duration (named `field`): finite, at least `min` (above with `strict`), at most
/// [`MAX_DURATION_S`].
fn duration(field: &'static str, x: f64, min: f64, strict: bool) -> Result<(), Invalid> {
    finite_from(field, x, min, strict)?;
    if x <= MAX_DURATION_S {
        return Ok(());
    }
    Err((
        field,
        format!("{x} s; expected at most {MAX_DURATION_S} s (SUMO's time range)"),
    ))
}

fn finite(field: &'static str, x: f64) -> Result<(), Invalid> {
    finite_from(field, x, f64::NEG_INFINITY, false)
}

/// Normalising maps [worst, best] onto [0, 1]; an empty or reversed span would divide by
/// zero or flip the reward, so it is refused.
fn normal_span(field: &'static str, normalize: bool, worst: f64, best: f64) -> Result<(), Invalid> {
    if !normalize || worst < best {
        return Ok(());
    }
    Err((
        field,
        format!(
            "with normalize = true the worst reward ({worst}) must be below the best ({best}), \
             or normalising divides by zero"
        ),
    ))
}

impl ObservationConfig {
    /// horizon_s, context_range_m: finite > 0; missing_lane_ttc, nearby_radius_m: finite >= 0.
    fn validate(&self) -> Result<(), Invalid> {
        duration("observation.horizon_s", self.horizon_s, 0.0, true)?;
        finite_from(
            "observation.missing_lane_ttc",
            self.missing_lane_ttc,
            0.0,
            false,
        )?;
        finite_from(
            "observation.context_range_m",
            self.context_range_m,
            0.0,
            true,
        )?;
        if let Some(k) = self.headway_factor {
            finite_from("observation.headway_factor", k, 0.0, true)?;
        }
        if let Some(k) = self.side_headway_factor {
            finite_from("observation.side_headway_factor", k, 0.0, true)?;
        }
        finite_from(
            "observation.nearby_radius_m",
            self.nearby_radius_m,
            0.0,
            false,
        )
    }
}

impl ActionConfig {
    /// target_speeds: at least one, increasing, finite, >= 0; lane_change_hold_s: finite >= 0.
    fn validate(&self) -> Result<(), Invalid> {
        let s = &self.target_speeds;
        if s.is_empty()
            || s.windows(2).any(|w| w[0] >= w[1])
            || s.iter().any(|v| !v.is_finite() || *v < 0.0)
        {
            return Err((
                "actions.target_speeds",
                format!("{s:?}; expected increasing finite speeds >= 0 m/s"),
            ));
        }
        duration(
            "actions.lane_change_hold_s",
            self.lane_change_hold_s,
            0.0,
            false,
        )
    }
}

impl HighwayReward {
    /// Every weight finite; speed_range finite and increasing; with `normalize`, collision
    /// below high_speed + right_lane.
    fn validate(&self) -> Result<(), Invalid> {
        finite("reward.collision", self.collision)?;
        finite("reward.right_lane", self.right_lane)?;
        finite("reward.high_speed", self.high_speed)?;
        finite("reward.lane_change", self.lane_change)?;
        let [lo, hi] = self.speed_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err((
                "reward.speed_range",
                format!("[{lo}, {hi}]; expected finite low < high"),
            ));
        }
        let best = self.high_speed + self.right_lane;
        normal_span("reward.collision", self.normalize, self.collision, best)
    }
}

impl MergeReward {
    /// Every weight finite; with `normalize`, collision + merging_speed below
    /// high_speed + right_lane.
    fn validate(&self) -> Result<(), Invalid> {
        finite("merge_reward.collision", self.collision)?;
        finite("merge_reward.right_lane", self.right_lane)?;
        finite("merge_reward.high_speed", self.high_speed)?;
        finite("merge_reward.merging_speed", self.merging_speed)?;
        finite("merge_reward.lane_change", self.lane_change)?;
        let (worst, best) = (
            self.collision + self.merging_speed,
            self.high_speed + self.right_lane,
        );
        normal_span("merge_reward.collision", self.normalize, worst, best)
    }
}

/// SUMO's speed mode has 7 bits and its lane-change mode 12; other values are not modes.
const SPEED_MODE_MAX: i32 = (1 << 7) - 1;
const LANE_CHANGE_MODE_MAX: i32 = (1 << 12) - 1;

impl EgoControl {
    /// speed_mode in 0..=127, lane_change_mode in 0..=4095 (SUMO's bit sets);
    /// insert_search_m finite >= 0; insert_attempts >= 1; merge_stuck_s finite > 0.
    fn validate(&self) -> Result<(), Invalid> {
        for (field, v, max) in [
            ("ego.speed_mode", self.speed_mode, SPEED_MODE_MAX),
            (
                "ego.lane_change_mode",
                self.lane_change_mode,
                LANE_CHANGE_MODE_MAX,
            ),
        ] {
            if !(0..=max).contains(&v) {
                return Err((
                    field,
                    format!("{v}; expected a SUMO bit set in 0 ..= {max}"),
                ));
            }
        }
        finite_from("ego.insert_search_m", self.insert_search_m, 0.0, false)?;
        if self.insert_attempts == 0 {
            return Err(("ego.insert_attempts", "0; expected an integer >= 1".into()));
        }
        duration("ego.merge_stuck_s", self.merge_stuck_s, 0.0, true)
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
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper/env.toml");
        assert_eq!(EnvConfig::load(&p).unwrap(), EnvConfig::default());
    }

    #[test]
    fn the_training_reward_prices_a_collision_in_steps_of_the_best_reward() {
        let c = EnvConfig::default();
        assert!(c.training.is_paper());
        assert_eq!(c.training.highway(&c.reward), c.reward);
        assert_eq!(c.training.merge(&c.merge_reward), c.merge_reward);
        let mut t = TrainingReward {
            collision_steps: Some(10.0),
            merge_collision_steps: None,
            merge_high_speed: None,
            speed_range: None,
            normalize: Some(false),
            per_metre: None,
        };
        let (h, m) = (t.highway(&c.reward), t.merge(&c.merge_reward));
        assert!((h.collision + 5.0).abs() < 1e-12 && !h.normalize, "{h:?}");
        assert!((m.collision + 3.0).abs() < 1e-12 && !m.normalize, "{m:?}");
        // The merge reward's own price, where set, leaves the highway reward's alone.
        t.merge_collision_steps = Some(5.0);
        assert!((t.merge(&c.merge_reward).collision + 1.5).abs() < 1e-12);
        assert!((t.highway(&c.reward).collision + 5.0).abs() < 1e-12);
        // The merge reward's speed weight in training, the collision priced from it.
        t.merge_high_speed = Some(0.4);
        let m = t.merge(&c.merge_reward);
        assert!((m.high_speed - 0.4).abs() < 1e-12 && (m.collision + 2.5).abs() < 1e-12);
        assert_eq!(
            t.highway(&c.reward).high_speed,
            0.4,
            "the highway's own weight"
        );
        assert!(!t.is_paper());
        let e =
            EnvConfig::from_toml("[training]\nmerge_high_speed = -0.1\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("training.merge_high_speed"), "{e}");
        let e = EnvConfig::from_toml(
            "[training]
merge_collision_steps = nan
",
            "x.toml",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("training.merge_collision_steps"),
            "{e}"
        );
        assert_eq!((h.high_speed, m.merging_speed), (0.4, -0.5));
        let c = EnvConfig::from_toml("[training]\nper_metre = true\n", "x.toml").unwrap();
        assert!(!c.training.is_paper());
        let e = EnvConfig::from_toml("[training]\ncollision_steps = -1.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("training.collision_steps"), "{e}");
        let e = EnvConfig::from_toml("[training]\ncolision = 1.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("colision"), "{e}");
        // Normalising needs a span: a collision worth nothing leaves none.
        let e = EnvConfig::from_toml("[reward]\nhigh_speed = 0.0\nright_lane = 0.0\n[training]\ncollision_steps = 1.0\nnormalize = true\n", "x.toml")
            .unwrap_err();
        assert!(e.to_string().contains("training"), "{e}");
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

    #[test]
    fn every_field_is_bounded() {
        for (toml, field) in [
            ("[observation]\nhorizon_s = inf\n", "observation.horizon_s"),
            (
                "[observation]\nmissing_lane_ttc = nan\n",
                "observation.missing_lane_ttc",
            ),
            (
                "[observation]\nnearby_radius_m = -1.0\n",
                "observation.nearby_radius_m",
            ),
            (
                "[actions]\ntarget_speeds = [20.0, nan]\n",
                "actions.target_speeds",
            ),
            (
                "[actions]\nlane_change_hold_s = inf\n",
                "actions.lane_change_hold_s",
            ),
            ("[reward]\nhigh_speed = inf\n", "reward.high_speed"),
            (
                "[reward]\nspeed_range = [20.0, inf]\n",
                "reward.speed_range",
            ),
            ("[reward]\ncollision = 0.5\n", "reward.collision"),
            (
                "[merge_reward]\ncollision = 0.5\nmerging_speed = 0.0\n",
                "merge_reward.collision",
            ),
            ("[ego]\nlane_change_mode = -1\n", "ego.lane_change_mode"),
            ("[ego]\ninsert_search_m = nan\n", "ego.insert_search_m"),
            ("[ego]\nmerge_stuck_s = 0.0\n", "ego.merge_stuck_s"),
            (
                "[actions]\nlane_change_hold_s = 1e308\n",
                "actions.lane_change_hold_s",
            ),
            ("[observation]\nhorizon_s = 1e12\n", "observation.horizon_s"),
            ("[ego]\nmerge_stuck_s = 2e9\n", "ego.merge_stuck_s"),
        ] {
            let e = EnvConfig::from_toml(toml, "x.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(field) && e.contains("x.toml"), "{toml}: {e}");
        }
        // Without normalising, any finite weights are fine.
        EnvConfig::from_toml("[reward]\ncollision = 0.5\nnormalize = false\n", "x.toml").unwrap();
    }
}
