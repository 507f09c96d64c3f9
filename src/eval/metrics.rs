//! The paper's metrics and ours, computed from per-step records.
//!
//! Paper definitions (see `../shared/reference/paper-protocol.md`): SR is the share of episodes
//! without a collision (`success_rate_paper`); ours (`success_rate`) also fails a merge that
//! stops at the end of the acceleration lane; LC is the mean number of commanded lane changes (actions 0
//! and 2) per episode, executed or not; the speed score is clip((v - 20) / 10, 0, 1) with v the
//! mean over all episodes of each episode's mean observed speed, the initial observation
//! included.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::env::{StepRecord, Termination};

/// One finished episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLog {
    pub episode: u64,
    pub seed: Option<u64>,
    /// The observed speed at reset (part of the paper's per-episode mean).
    pub initial_obs_speed: f64,
    pub initial_speed: f64,
    pub steps: Vec<StepRecord>,
    pub termination: Termination,
    /// The vehicles around the ego after every step (`--record neighbours`; else empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub neighbours: Vec<super::NeighbourRow>,
}

impl EpisodeLog {
    pub fn success(&self) -> bool {
        self.termination.is_success()
    }

    /// An episode that found no gap for the ego on any substitute seed.
    pub fn not_started(episode: u64, seed: u64) -> EpisodeLog {
        EpisodeLog {
            episode,
            seed: Some(seed),
            initial_obs_speed: 0.0,
            initial_speed: 0.0,
            steps: Vec::new(),
            termination: Termination::NoStart,
            neighbours: Vec::new(),
        }
    }

    pub fn episode_return(&self) -> f64 {
        self.steps.iter().map(|s| s.reward).sum()
    }

    fn mean_obs_speed(&self) -> f64 {
        let sum: f64 = self.initial_obs_speed + self.steps.iter().map(|s| s.obs_speed).sum::<f64>();
        sum / (1 + self.steps.len()) as f64
    }

    fn mean_speed(&self) -> f64 {
        let sum: f64 = self.initial_speed + self.steps.iter().map(|s| s.speed).sum::<f64>();
        sum / (1 + self.steps.len()) as f64
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CollisionsByKind {
    pub rear_end: u32,
    pub lane_change: u32,
    pub other: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub episodes: usize,
    /// Episodes that ended in time or at the goal (ours: stopping at the end of the
    /// acceleration lane, a teleport or a removal fail too).
    pub success_rate: f64,
    /// Wilson 95 % interval of the success rate.
    pub success_ci95: [f64; 2],
    /// Episodes without a collision: the paper's (highway-env's) success rate.
    pub success_rate_paper: f64,
    pub success_paper_ci95: [f64; 2],
    pub lane_changes_commanded: f64,
    pub lane_changes_executed: f64,
    pub speed_score: f64,
    pub speed_score_success: Option<f64>,
    pub mean_speed: f64,
    pub mean_return: f64,
    pub mean_length: f64,
    pub collisions_by_kind: CollisionsByKind,
    /// 5th percentile over all steps of the exact current-lane TTC, seconds.
    pub min_ttc_p5: Option<f64>,
    pub mean_vehicles_nearby: f64,
    pub terminations: BTreeMap<String, u32>,
}

/// The reference agents every result is shown beside, in the order they are shown: the floor
/// (IDLE, random) and the ceiling (SUMO's own driver).
pub const BASELINE_AGENTS: [&str; 3] = ["idle", "random", "sumo"];

/// How a reference agent is named in tables and sentences.
pub fn baseline_label(agent: &str) -> &str {
    match agent {
        "idle" => "IDLE",
        "sumo" => "SUMO's driver",
        other => other,
    }
}

/// The baseline cache's directory name, inside a run's or a sweep's `--out`.
pub const BASELINE_CACHE_DIR: &str = "baseline-cache";

/// `eval/<net>/baselines.json`: IDLE's, random's and SUMO's driver's metrics on the same episodes as the
/// agent's, and the cache file each came from (the baseline cache).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BaselinesFile {
    pub agents: BTreeMap<String, Metrics>,
    pub kept_in: BTreeMap<String, std::path::PathBuf>,
}

/// One line per net: the agent against IDLE in success rate, with the speed score beside it
/// and random and SUMO's driver as the floor and the ceiling. It rests on SR and speed, the
/// paper's metrics, not on the mean return: on a route that ends, a faster agent reaches the
/// end in fewer steps and collects fewer rewards, so the return ranks slow agents above fast
/// ones at equal safety.
pub fn verdict(net: &str, agent: &str, m: &Metrics, b: &BaselinesFile) -> Option<String> {
    let idle = b.agents.get("idle")?;
    let word = if m.success_rate > idle.success_rate {
        "above"
    } else if m.success_rate < idle.success_rate {
        "below"
    } else {
        "level with"
    };
    let others: Vec<String> = ["random", "sumo"]
        .into_iter()
        .filter_map(|a| {
            let r = b.agents.get(a)?;
            Some(format!(
                "{} {:.2} at {:.2}",
                baseline_label(a),
                r.success_rate,
                r.speed_score
            ))
        })
        .collect();
    Some(format!(
        "{net}: {agent} SR {:.2} at speed {:.2} is {word} IDLE's {:.2} at {:.2}{}",
        m.success_rate,
        m.speed_score,
        idle.success_rate,
        idle.speed_score,
        if others.is_empty() {
            String::new()
        } else {
            format!(" ({})", others.join("; "))
        }
    ))
}

pub use crate::scenario::PAPER_SPEED_RANGE;

/// The paper's speed score of a mean speed.
pub fn speed_score(v: f64) -> f64 {
    speed_score_in(v, PAPER_SPEED_RANGE)
}

/// The speed score over a scenario's own target speeds (`[speeds]` in its ego file).
pub fn speed_score_in(v: f64, [lo, hi]: [f64; 2]) -> f64 {
    ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// Wilson score interval for `k` successes out of `n` at 95 %.
pub fn wilson_ci95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let n_f = n as f64;
    let p = k as f64 / n_f;
    let denom = 1.0 + z * z / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Classifies the ego's collision: SUMO's `collision` is a rear-end unless the ego had just
/// changed lanes; `side` and `swap` are lane-change collisions.
fn collision_kind(ep: &EpisodeLog) -> Option<&'static str> {
    if ep.termination != Termination::Collision {
        return None;
    }
    let last = ep.steps.last()?;
    let kind = last.collision_kind.as_deref().unwrap_or("");
    let changing = last.lc_executed || ep.steps.iter().rev().nth(1).is_some_and(|s| s.lc_executed);
    Some(match kind {
        "side" | "swap" => "lane_change",
        "collision" if changing => "lane_change",
        "collision" => "rear_end",
        _ => "other",
    })
}

fn percentile(mut xs: Vec<f64>, q: f64) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    xs.sort_by(f64::total_cmp);
    let idx = ((xs.len() - 1) as f64 * q).round() as usize;
    Some(xs[idx])
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        0.0
    } else {
        s / n as f64
    }
}

pub fn compute(episodes: &[EpisodeLog]) -> Metrics {
    compute_in(episodes, PAPER_SPEED_RANGE)
}

/// [`compute`] with the speed score over `range` ([`crate::scenario::Scenario::speed_score_range`]).
pub fn compute_in(all: &[EpisodeLog], range: [f64; 2]) -> Metrics {
    // An episode that never started says nothing of the agent: only its count is kept.
    let episodes: Vec<&EpisodeLog> = all
        .iter()
        .filter(|e| e.termination != Termination::NoStart)
        .collect();
    let n = episodes.len();
    let ok: Vec<&EpisodeLog> = episodes.iter().copied().filter(|e| e.success()).collect();
    let no_collision = episodes
        .iter()
        .filter(|e| e.termination != Termination::Collision)
        .count();
    let mut kinds = CollisionsByKind::default();
    let mut terms = BTreeMap::new();
    // `no_start` is counted here too; it is never a collision.
    for e in all {
        *terms.entry(e.termination.name().to_owned()).or_insert(0) += 1;
        match collision_kind(e) {
            Some("rear_end") => kinds.rear_end += 1,
            Some("lane_change") => kinds.lane_change += 1,
            Some(_) => kinds.other += 1,
            None => {}
        }
    }
    let all_steps = || episodes.iter().flat_map(|e| e.steps.iter());
    Metrics {
        episodes: n,
        success_rate: if n == 0 {
            0.0
        } else {
            ok.len() as f64 / n as f64
        },
        success_ci95: wilson_ci95(ok.len(), n),
        success_rate_paper: if n == 0 {
            0.0
        } else {
            no_collision as f64 / n as f64
        },
        success_paper_ci95: wilson_ci95(no_collision, n),
        lane_changes_commanded: mean(
            episodes
                .iter()
                .map(|e| e.steps.iter().filter(|s| s.lc_commanded).count() as f64),
        ),
        lane_changes_executed: mean(
            episodes
                .iter()
                .map(|e| e.steps.iter().filter(|s| s.lc_executed).count() as f64),
        ),
        speed_score: speed_score_in(mean(episodes.iter().map(|e| e.mean_obs_speed())), range),
        speed_score_success: (!ok.is_empty())
            .then(|| speed_score_in(mean(ok.iter().map(|e| e.mean_obs_speed())), range)),
        mean_speed: mean(episodes.iter().map(|e| e.mean_speed())),
        mean_return: mean(episodes.iter().map(|e| e.episode_return())),
        mean_length: mean(episodes.iter().map(|e| e.steps.len() as f64)),
        collisions_by_kind: kinds,
        min_ttc_p5: percentile(all_steps().map(|s| s.ttc_current).collect(), 0.05),
        mean_vehicles_nearby: mean(all_steps().map(|s| s.nearby as f64)),
        terminations: terms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(speed: f64, action: u8, executed: bool, reward: f64, ttc: f64) -> StepRecord {
        StepRecord {
            episode: 0,
            seed: Some(0),
            step: 1,
            time: 0.0,
            speed,
            lane: 0,
            road: "e".into(),
            x: 0.0,
            y: 0.0,
            obs_speed: speed.round(),
            obs_ttc_left: 10.0,
            obs_ttc_current: 10.0,
            obs_ttc_right: 10.0,
            ttc_left: 10.0,
            ttc_current: ttc,
            ttc_right: 10.0,
            action,
            target_speed: 25.0,
            lc_commanded: action == 0 || action == 2,
            lc_executed: executed,
            reward,
            collision: false,
            collision_kind: None,
            nearby: 10,
            done: None,
        }
    }

    fn ep(speeds: &[f64], actions: &[u8], term: Termination) -> EpisodeLog {
        let steps = speeds
            .iter()
            .zip(actions)
            .map(|(&s, &a)| rec(s, a, a == 0, 0.5, 4.0))
            .collect();
        EpisodeLog {
            episode: 0,
            seed: Some(0),
            initial_obs_speed: 25.0,
            initial_speed: 25.0,
            steps,
            termination: term,
            neighbours: Vec::new(),
        }
    }

    #[test]
    fn the_papers_definitions() {
        let a = ep(&[30.0, 30.0, 30.0], &[0, 2, 1], Termination::TimeLimit);
        let mut b = ep(&[20.0], &[3], Termination::Collision);
        b.steps[0].collision = true;
        b.steps[0].collision_kind = Some("collision".into());
        let m = compute(&[a, b]);
        assert_eq!(m.episodes, 2);
        assert_eq!(m.success_rate, 0.5);
        // LC: commanded 0 and 2 count, executed or not: (2 + 0) / 2
        assert_eq!(m.lane_changes_commanded, 1.0);
        assert_eq!(m.lane_changes_executed, 0.5);
        // Per-episode means include the initial observation: (25+90)/4 = 28.75 and (25+20)/2 = 22.5
        let v = f64::midpoint(28.75, 22.5);
        assert!((m.speed_score - (v - 20.0) / 10.0).abs() < 1e-12);
        assert_eq!(m.speed_score_success, Some(0.875));
        assert_eq!(m.collisions_by_kind.rear_end, 1);
        assert_eq!(m.mean_length, 2.0);
        assert!((m.mean_return - 1.0).abs() < 1e-12);
        assert_eq!(m.terminations["collision"], 1);
        assert_eq!(m.terminations["time_limit"], 1);
        assert_eq!(m.min_ttc_p5, Some(4.0));
        assert_eq!(m.mean_vehicles_nearby, 10.0);
    }

    #[test]
    fn a_failed_merge_fails_our_success_not_the_papers() {
        let eps = [
            ep(&[25.0], &[1], Termination::MergeFailed),
            ep(&[25.0], &[1], Termination::RouteEnd),
            ep(&[25.0], &[1], Termination::Collision),
            ep(&[25.0], &[1], Termination::TimeLimit),
        ];
        let m = compute(&eps);
        assert_eq!((m.success_rate, m.success_rate_paper), (0.5, 0.75));
        assert_eq!(m.success_paper_ci95, wilson_ci95(3, 4));
        assert_eq!(m.success_ci95, wilson_ci95(2, 4));
    }

    #[test]
    fn the_authors_20k_model_numbers() {
        // Their 20k model on highway: 28.31 m/s over all episodes -> 0.83.
        assert!((speed_score(28.31) - 0.831).abs() < 1e-9);
        assert_eq!(speed_score(35.0), 1.0);
        assert_eq!(speed_score(15.0), 0.0);
    }

    #[test]
    fn wilson_interval() {
        let [lo, hi] = wilson_ci95(63, 100);
        // p = 0.63, n = 100: centre 0.6252, half-width 0.0930.
        assert!(
            (lo - 0.5322).abs() < 1e-4 && (hi - 0.7182).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert_eq!(wilson_ci95(0, 0), [0.0, 1.0]);
        let [lo, hi] = wilson_ci95(10, 10);
        assert!(hi > 1.0 - 1e-12 && lo > 0.69 && lo < 0.73, "{lo} {hi}");
    }

    #[test]
    fn lane_change_collisions_are_told_apart() {
        let mut e = ep(&[25.0, 25.0], &[1, 0], Termination::Collision);
        e.steps[1].collision_kind = Some("collision".into());
        assert_eq!(compute(&[e.clone()]).collisions_by_kind.lane_change, 1);
        e.steps[1].lc_executed = false;
        e.steps[1].action = 1;
        assert_eq!(compute(&[e.clone()]).collisions_by_kind.rear_end, 1);
        e.steps[1].collision_kind = Some("frontal".into());
        assert_eq!(compute(&[e]).collisions_by_kind.other, 1);
    }
}
