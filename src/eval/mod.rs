//! Evaluation: running a policy for a number of seeded episodes, the paper's metrics, the
//! result files (per-step CSV, metrics JSON), and the directory name each evaluation net's
//! results go under (`eval/<name>/`), shared by runs, sweeps and the report; `parallel` runs
//! the episodes on several environments at once.

pub mod metrics;
pub mod parallel;

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};

pub use metrics::{EpisodeLog, Metrics};

use crate::agent::{AgentError, Policy};
use crate::env::{Env, EnvError};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error("an evaluation worker panicked")]
    WorkerPanicked,
    #[error("no evaluation worker ran")]
    NoWorker,
}

/// Most evaluation episodes per net a run or a sweep cell may ask for: a thousand times the
/// paper's 100, each a SUMO episode with its own warmed-up state file; beyond it a typo.
pub const MAX_EPISODES: u64 = 100_000;

/// The one directory name of the evaluation net `net` (a `--eval-nets` entry): a shipped net's
/// name as is, with or without `.sumocfg` (`highway`); anything else (a path, a name needing
/// changes to be safe) becomes its file stem made safe plus a hash of the whole entry, so
/// `../x.sumocfg` stays inside the run directory and two `x.sumocfg` in different
/// directories do not share results.
pub fn net_dir_name(net: &str) -> String {
    let file = net.rsplit('/').next().unwrap_or(net);
    let stem = file.strip_suffix(".sumocfg").unwrap_or(file);
    let safe: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if !net.contains('/') && safe == stem && !stem.is_empty() && !stem.starts_with('.') {
        return safe;
    }
    let safe = safe.trim_start_matches('.');
    let safe = if safe.is_empty() { "net" } else { safe };
    format!("{safe}-{:08x}", crc32fast::hash(net.as_bytes()))
}

/// Runs `episodes` episodes, episode `i` seeded with `first_seed + i`.
pub fn run_episodes(
    env: &mut Env,
    policy: &mut dyn Policy,
    first_seed: u64,
    episodes: u64,
    neighbours: bool,
    progress: &ProgressBar,
) -> Result<Vec<EpisodeLog>, EvalError> {
    let mut logs = Vec::with_capacity(episodes.min(MAX_EPISODES) as usize);
    let mut successes = 0;
    for i in 0..episodes {
        let log = run_episode_recorded(env, policy, i, first_seed + i, neighbours)?;
        if log.termination.is_success() {
            successes += 1;
        }
        logs.push(log);
        progress.inc(1);
        let extra = policy
            .progress()
            .map(|p| format!(", {p}"))
            .unwrap_or_default();
        progress.set_message(format!("success {successes}/{}{extra}", i + 1));
    }
    Ok(logs)
}

/// A vehicle near the ego after a step (a row of `neighbours.csv`, `--record neighbours`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NeighbourRow {
    pub episode: u64,
    pub step: u32,
    pub time: f64,
    pub id: String,
    pub road: String,
    pub lane: i32,
    /// Front bumper, network coordinates.
    pub x: f64,
    pub y: f64,
    pub speed: f64,
    pub length: f64,
    /// SUMO's heading in degrees (0 = north, clockwise).
    pub angle: f64,
}

impl NeighbourRow {
    /// The rows of the vehicles `around` the ego after step `rec`.
    pub fn rows(rec: &crate::env::StepRecord, around: &[crate::sim::VehicleState]) -> Vec<Self> {
        around
            .iter()
            .map(|v| NeighbourRow {
                episode: rec.episode,
                step: rec.step,
                time: rec.time,
                id: v.id.clone(),
                road: v.road.clone(),
                lane: v.lane,
                x: v.x,
                y: v.y,
                speed: v.speed,
                length: v.length,
                angle: v.angle,
            })
            .collect()
    }
}

/// Runs evaluation episode number `episode` on the traffic of `seed`.
pub fn run_episode(
    env: &mut Env,
    policy: &mut dyn Policy,
    episode: u64,
    seed: u64,
) -> Result<EpisodeLog, EvalError> {
    run_episode_recorded(env, policy, episode, seed, false)
}

/// [`run_episode`], keeping the vehicles around the ego after every step when `neighbours`.
pub fn run_episode_recorded(
    env: &mut Env,
    policy: &mut dyn Policy,
    episode: u64,
    seed: u64,
    neighbours: bool,
) -> Result<EpisodeLog, EvalError> {
    let mut around = Vec::new();
    env.set_driver(policy.driver());
    let (seed, info) = match env.reset_with_a_gap(seed) {
        Err(e @ EnvError::NoGap { .. }) => {
            tracing::warn!("episode {episode} (seed {seed}) did not start: {e}");
            return Ok(EpisodeLog::not_started(episode, seed));
        }
        other => other?,
    };
    policy.begin_episode(seed);
    let mut obs = info.observation;
    let mut steps = Vec::with_capacity(env.max_steps() as usize);
    let termination = loop {
        let out = env.step(policy.act(&obs)?)?;
        obs = out.observation;
        let mut rec = out.record;
        rec.episode = episode;
        if let (true, Some((_, near))) = (neighbours, env.surroundings()) {
            around.extend(NeighbourRow::rows(&rec, near));
        }
        steps.push(rec);
        if let Some(t) = out.done {
            break t;
        }
    };
    Ok(EpisodeLog {
        episode,
        seed: Some(seed),
        initial_obs_speed: info.observation.speed,
        initial_speed: info.speed,
        steps,
        termination,
        neighbours: around,
    })
}

pub use crate::env::{NO_GAP_STRIDE, NO_GAP_TRIES};

/// A progress bar for `n` episodes (hidden when `quiet`).
pub fn episode_bar(n: u64, label: &str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(n);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} episodes {per_sec} ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_prefix(label.to_owned());
    pb
}

/// Writes the recorded neighbours of every episode (`neighbours.csv`), atomically.
pub fn write_neighbours_csv(path: &Path, logs: &[EpisodeLog]) -> std::io::Result<()> {
    crate::fsutil::write_csv(path, logs.iter().flat_map(|e| e.neighbours.iter()))
}

/// Writes one row per step (`episodes.csv`), atomically.
pub fn write_episodes_csv(path: &Path, logs: &[EpisodeLog]) -> std::io::Result<()> {
    crate::fsutil::write_csv(path, logs.iter().flat_map(|e| e.steps.iter()))
}

#[cfg(test)]
mod tests {
    use super::net_dir_name;

    #[test]
    fn net_directory_names_are_one_safe_component() {
        assert_eq!(net_dir_name("highway"), "highway");
        assert_eq!(net_dir_name("highway.sumocfg"), "highway");
        assert_eq!(net_dir_name("highway-fast"), "highway-fast");
        let up = net_dir_name("../x.sumocfg");
        assert!(up.starts_with("x-") && up.len() == 10, "{up}");
        assert_ne!(net_dir_name("/a/x.sumocfg"), net_dir_name("/b/x.sumocfg"));
        assert_eq!(net_dir_name("/a/x.sumocfg"), net_dir_name("/a/x.sumocfg"));
        for hostile in [
            "..",
            ".",
            "",
            "/",
            "a/..",
            "my net.sumocfg",
            "$(id)",
            ".hidden",
        ] {
            let n = net_dir_name(hostile);
            assert!(
                !n.is_empty()
                    && !n.starts_with('.')
                    && n.chars()
                        .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)),
                "{hostile:?} -> {n:?}"
            );
        }
    }
}
