//! `scenario check`: an ego file against its network and the scenario's demand, every problem
//! named by file and field. Errors are what `Scenario::load` refuses or what makes every
//! episode meaningless (a start lane closed to the ego, no traffic at all); warnings are what
//! makes results doubtful (targets above the road's limit, demand that runs out before training
//! would end). Pure but for reading the scenario's files.

use std::fmt;
use std::path::{Path, PathBuf};

use super::demand::Demand;
use super::{route_limit, EgoFile, EgoStart, NetInfo};

/// How bad a finding is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    Error,
    Warning,
}

/// One problem, where it is and what to do.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    pub severity: Severity,
    pub file: PathBuf,
    pub field: String,
    pub message: String,
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(
            f,
            "{kind}: {}: {}: {}",
            self.file.display(),
            self.field,
            self.message
        )
    }
}

/// What the check is told about the runs to come.
#[derive(Debug, Clone, PartialEq)]
pub struct Horizon {
    /// The target speeds the environment settings give (the ego file's `[speeds]` wins).
    pub default_targets: Vec<f64>,
    /// Training steps (one simulated second each) and whether training continues one
    /// simulation (`--train-resets continue`) instead of fresh traffic every episode.
    pub steps: u64,
    pub continued: bool,
}

/// Bins of the demand table, seconds.
pub const DEMAND_BIN_S: f64 = 300.0;

/// Everything `scenario check` finds beyond what loading validates (`validate_ego` runs first
/// and its error is the first finding).
pub fn check(
    ego_path: &Path,
    ego: &EgoFile,
    net: &NetInfo,
    demand: &Demand,
    vclass: &str,
    h: &Horizon,
) -> Vec<Finding> {
    let mut out = Vec::new();
    let mut add = |severity, field: &str, message: String| {
        out.push(Finding {
            severity,
            file: ego_path.to_path_buf(),
            field: field.to_owned(),
            message,
        });
    };
    if let Err(e) = super::validate_ego(ego_path, ego, net) {
        add(Severity::Error, "(load)", e.to_string());
        return out;
    }
    let starts = std::iter::once(("ego", ego.ego.main_start()))
        .chain(ego.ego.ramp.clone().map(|r| ("ego.ramp", r)));
    for (field, s) in starts {
        if let Some(m) = closed_start(net, &s, vclass) {
            add(Severity::Error, &format!("{field}.depart_lane"), m);
        }
    }
    let targets = ego
        .target_speeds(net)
        .unwrap_or_else(|| h.default_targets.clone());
    let limit = route_limit(net, &ego.ego.route);
    let top = targets.last().copied().unwrap_or(0.0);
    if limit > 0.0 && top > limit * 1.1 {
        add(
            Severity::Warning,
            if ego.speeds.is_some() {
                "speeds"
            } else {
                "speeds (unset)"
            },
            format!(
                "the top target speed {top:.1} m/s is above the route's highest limit \
                 {limit:.1} m/s: the ego would drive far faster than the traffic; set \
                 `[speeds] of_limit = [0.667, 0.833, 1.0]`"
            ),
        );
    }
    for (sev, m) in demand_findings(ego, demand, h) {
        add(sev, "(demand)", m);
    }
    if let Some(m) = saturated(ego, demand, net) {
        add(Severity::Warning, "(demand)", m);
    }
    out
}

/// Vehicles per hour and lane a motorway lane carries at most, about (SUMO's Krauss drivers
/// with a 1 s headway reach 1,800-2,200).
pub const LANE_CAPACITY_PER_HOUR: f64 = 1_800.0;

/// The ego's route edge with the most demand per lane in the first hour, where that is above
/// a lane's capacity: the road jams, and the ego finds no gap on many seeds.
fn saturated(ego: &EgoFile, demand: &Demand, net: &NetInfo) -> Option<String> {
    let rates = demand.edge_rates();
    let (edge, per_lane) = ego
        .ego
        .route
        .iter()
        .filter_map(|e| Some((e, rates.get(e)? / f64::from(net.edges.get(e)?.lanes.max(1)))))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    (per_lane > LANE_CAPACITY_PER_HOUR).then(|| {
        format!(
            "{per_lane:.0} vehicles/h per lane drive onto {edge:?} in the first hour, above \
             the about {LANE_CAPACITY_PER_HOUR:.0} a lane carries: the road will jam, and many \
             episodes will find no gap for the ego (recorded as no_start) or start in a queue"
        )
    })
}

/// A start lane the ego's class may not use.
fn closed_start(net: &NetInfo, s: &EgoStart, vclass: &str) -> Option<String> {
    let first = s.route.first()?;
    (!net.usable(first, s.depart_lane as i32, vclass)).then(|| {
        format!(
            "lane {} of {first:?} is closed to the ego's class {vclass:?} (its allow/disallow)",
            s.depart_lane
        )
    })
}

/// The demand onto the ego's route over one episode (warm-up and duration: every training
/// episode with fresh traffic, every evaluation episode) and over a continued training.
fn demand_findings(ego: &EgoFile, demand: &Demand, h: &Horizon) -> Vec<(Severity, String)> {
    let mut out = Vec::new();
    let route = &ego.ego.route;
    let episode = ego.episode.warmup_s + ego.episode.duration_s;
    let bins = demand.per_hour(episode, 60.0_f64.min(episode), route);
    if bins.iter().all(|(_, r)| *r <= 0.0) {
        out.push((
            Severity::Error,
            format!(
                "no vehicle departs onto the ego's route ({}) in the {episode:.0} s of an \
                 episode (warm-up and duration): every episode would be the ego alone",
                route.join(" ")
            ),
        ));
        return out;
    }
    let last = demand.last_departure(route).unwrap_or(0.0);
    if last < ego.episode.warmup_s {
        out.push((
            Severity::Error,
            format!(
                "the last departure onto the ego's route is at {last:.0} s, before the warm-up \
                 ends ({:.0} s): the ego would enter a road the demand has stopped feeding",
                ego.episode.warmup_s
            ),
        ));
    } else if last < episode {
        out.push((
            Severity::Warning,
            format!(
                "the last departure onto the ego's route is at {last:.0} s, before an episode's \
                 {episode:.0} s end: its later part runs on an emptying road"
            ),
        ));
    }
    let training = ego.episode.warmup_s + h.steps as f64;
    if h.continued && last < training {
        out.push((
            Severity::Warning,
            format!(
                "with continued training traffic, {} steps run until about {training:.0} s of \
                 simulated time, but the demand onto the ego's route ends at {last:.0} s: the \
                 rest of training would be the ego alone (fresh traffic every episode, the \
                 default, does not have this problem)",
                h.steps
            ),
        ));
    }
    out
}

/// The demand onto `route` as a table: vehicles per hour per `DEMAND_BIN_S` bin up to
/// `horizon_s` (at most 24 rows, the last one saying when departures end).
pub fn demand_table(demand: &Demand, route: &[String], horizon_s: f64) -> String {
    let bin = DEMAND_BIN_S.max(horizon_s / 24.0);
    let mut out = String::from("| from (s) | vehicles/h onto the ego's route |\n|---:|---:|\n");
    for (t, r) in demand.per_hour(horizon_s, bin, route) {
        out.push_str(&format!("| {t:.0} | {r:.0} |\n"));
    }
    match demand.last_departure(route) {
        Some(t) => out.push_str(&format!("\nlast departure onto the route: {t:.0} s\n")),
        None => out.push_str("\nno departure onto the route\n"),
    }
    out
}
