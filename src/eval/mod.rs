//! Evaluation: running a policy for a number of seeded episodes, the paper's metrics, and the
//! result files (per-step CSV, metrics JSON).

pub mod metrics;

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
}

/// Most evaluation episodes per net a run or a sweep cell may ask for: a thousand times the
/// paper's 100, each a SUMO episode with its own warmed-up state file; beyond it a typo.
pub const MAX_EPISODES: u64 = 100_000;

/// Runs `episodes` episodes, episode `i` seeded with `first_seed + i`.
pub fn run_episodes(
    env: &mut Env,
    policy: &mut dyn Policy,
    first_seed: u64,
    episodes: u64,
    progress: &ProgressBar,
) -> Result<Vec<EpisodeLog>, EvalError> {
    let mut logs = Vec::with_capacity(episodes.min(MAX_EPISODES) as usize);
    let mut successes = 0;
    for i in 0..episodes {
        let seed = first_seed + i;
        let info = env.reset(seed)?;
        policy.begin_episode(seed);
        let mut obs = info.observation;
        let mut steps = Vec::with_capacity(env.max_steps() as usize);
        let termination = loop {
            let out = env.step(policy.act(&obs)?)?;
            obs = out.observation;
            let mut rec = out.record;
            rec.episode = i;
            steps.push(rec);
            if let Some(t) = out.done {
                break t;
            }
        };
        if termination.is_success() {
            successes += 1;
        }
        logs.push(EpisodeLog {
            episode: i,
            seed: Some(seed),
            initial_obs_speed: info.observation.speed,
            initial_speed: info.speed,
            steps,
            termination,
        });
        progress.inc(1);
        let extra = policy
            .progress()
            .map(|p| format!(", {p}"))
            .unwrap_or_default();
        progress.set_message(format!("success {successes}/{}{extra}", i + 1));
    }
    Ok(logs)
}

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

/// Writes one row per step (`episodes.csv`), atomically.
pub fn write_episodes_csv(path: &Path, logs: &[EpisodeLog]) -> std::io::Result<()> {
    crate::fsutil::write_csv(path, logs.iter().flat_map(|e| e.steps.iter()))
}
