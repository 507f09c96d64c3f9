//! What an episode produces: why it ended, and one record per policy step.

use serde::{Deserialize, Serialize};

use super::observation::Observation;

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The ego was in a collision SUMO reported.
    Collision,
    /// The episode's time ran out with the ego still driving.
    TimeLimit,
    /// The ego reached the end of its route, or passed the scenario's goal (merge).
    RouteEnd,
    /// Merge: the ego ended on the ramp or the acceleration lane, or stood still there.
    MergeFailed,
    /// SUMO teleported the ego (jam or deadlock).
    Teleported,
    /// The ego disappeared for another reason.
    Removed,
    /// No gap for the ego on the episode's seed nor on any substitute: the episode never
    /// started (recorded, left out of every metric but this count).
    NoStart,
}

impl Termination {
    /// Only these count as success.
    pub fn is_success(self) -> bool {
        matches!(self, Termination::TimeLimit | Termination::RouteEnd)
    }

    pub fn name(self) -> &'static str {
        match self {
            Termination::Collision => "collision",
            Termination::TimeLimit => "time_limit",
            Termination::RouteEnd => "route_end",
            Termination::MergeFailed => "merge_failed",
            Termination::Teleported => "teleported",
            Termination::Removed => "removed",
            Termination::NoStart => "no_start",
        }
    }
}

/// One policy step as the environment saw it; evaluation and the CSV logs are built from these.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Episode number (the evaluation's or training's count) and its seed (`None`: continued).
    pub episode: u64,
    pub seed: Option<u64>,
    pub step: u32,
    pub time: f64,
    pub speed: f64,
    pub lane: i32,
    pub road: String,
    pub x: f64,
    pub y: f64,
    /// The observation after the step, as the agent sees it.
    pub obs_speed: f64,
    pub obs_ttc_left: f64,
    pub obs_ttc_current: f64,
    pub obs_ttc_right: f64,
    /// Exact (continuous) TTCs after the step.
    pub ttc_left: f64,
    pub ttc_current: f64,
    pub ttc_right: f64,
    pub action: u8,
    pub target_speed: f64,
    pub lc_commanded: bool,
    pub lc_executed: bool,
    pub reward: f64,
    pub collision: bool,
    /// SUMO's collision type when the ego collided.
    pub collision_kind: Option<String>,
    /// Other vehicles within the nearby radius (200 m).
    pub nearby: usize,
    pub done: Option<Termination>,
}

impl StepRecord {
    pub fn observation(&self) -> Observation {
        Observation {
            speed: self.obs_speed,
            ttc: [self.obs_ttc_left, self.obs_ttc_current, self.obs_ttc_right],
            lanes: None,
        }
    }
}
