//! Choosing a training's policy among its last snapshots (`dqn.select_candidates`): each
//! candidate drives the same validation episodes on the training net, the best by success
//! rate (then speed score, then the later step) becomes `policy.safetensors`, and
//! `selection.json` says what each candidate did. A DQN's greedy policy swings between
//! snapshots a few thousand steps apart (docs/results.md); the final one is only the last.
//!
//! The validation episodes are seeded from [`VALIDATION_FIRST_SEED`], a range no evaluation
//! (seeds from 0) and no training episode ([`crate::agent::train::training_seed`], from
//! 1,000,000) uses, so the choice never sees an episode the reported results come from.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::training::make_env;
use super::{write, Result, RunError, RunSpec};
use crate::agent::dqn::{Dqn, DqnPolicy};
use crate::agent::train;
use crate::eval::{self, metrics::Metrics};
use crate::provision::SumoInstall;

/// The first validation episode's seed.
pub const VALIDATION_FIRST_SEED: u64 = 500_000;
/// What the choice is written to, in the run directory.
pub const SELECTION_FILE: &str = "selection.json";

/// One candidate's validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub step: u64,
    pub success_rate: f64,
    pub speed_score: f64,
    pub collisions: u32,
    pub mean_return: f64,
}

/// `selection.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    pub net: String,
    pub episodes: u64,
    pub first_seed: u64,
    pub candidates: Vec<Candidate>,
    /// The chosen candidate's step.
    pub chosen: u64,
}

/// The best candidate: the highest success rate, then the highest speed score, then the
/// later step (the final weights win a tie). `None` for no candidates.
pub fn best(candidates: &[Candidate]) -> Option<&Candidate> {
    candidates.iter().max_by(|a, b| {
        let key = |c: &Candidate| (c.success_rate, c.speed_score);
        key(a)
            .partial_cmp(&key(b))
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.step.cmp(&b.step))
    })
}

/// Chooses the policy of the training in `spec.out` when selection is on, writing
/// `policy.safetensors` and `selection.json`; returns the chosen learner (`trained` itself
/// when selection is off).
pub(super) fn select_policy(
    sumo: &SumoInstall,
    root: &Path,
    spec: &RunSpec,
    trained: Dqn,
) -> Result<Dqn> {
    let cfg = &spec.dqn;
    let steps = cfg.candidate_steps(spec.steps);
    let Some(net) = spec.train_net.as_deref().filter(|_| !steps.is_empty()) else {
        return Ok(trained);
    };
    let present: Vec<u64> = steps
        .into_iter()
        .filter(|&s| train::candidate_path(&spec.out, s).is_file())
        .collect();
    let mut env = make_env(sumo, root, net, spec)?;
    let n = cfg.select_episodes;
    let label = format!("select {} candidates", present.len());
    let bar = eval::episode_bar(n * present.len() as u64, &label, spec.quiet);
    let mut candidates = Vec::with_capacity(present.len());
    for &step in &present {
        let path = train::candidate_path(&spec.out, step);
        let mut policy = DqnPolicy::from_dqn(train::load_policy(&path, &spec.env.observation)?);
        let logs =
            eval::run_episodes(&mut env, &mut policy, VALIDATION_FIRST_SEED, n, false, &bar)?;
        let m = eval::metrics::compute_in(&logs, env.scenario().speed_score_range());
        candidates.push(candidate(step, &m));
    }
    bar.finish_and_clear();
    let Some(chosen) = best(&candidates).map(|c| c.step) else {
        return Err(RunError::Usage(format!(
            "no policy to choose: none of the snapshots in {} is there (a resume changed \
             --steps or dqn.select_*?); pass --dqn select_candidates=0 to use the final weights",
            spec.out.join(train::CANDIDATES_DIR).display()
        )));
    };
    let from = train::candidate_path(&spec.out, chosen);
    let bytes = std::fs::read(&from).map_err(|error| RunError::Write { path: from, error })?;
    write(&spec.out.join(train::POLICY_FILE), &bytes)?;
    let selection = Selection {
        net: eval::net_dir_name(net),
        episodes: n,
        first_seed: VALIDATION_FIRST_SEED,
        candidates,
        chosen,
    };
    let json = serde_json::to_string_pretty(&selection)
        .map_err(|e| RunError::Usage(format!("cannot serialise {SELECTION_FILE}: {e}")))?;
    write(&spec.out.join(SELECTION_FILE), json.as_bytes())?;
    tracing::info!("policy: the snapshot at step {chosen} of {}", spec.steps);
    Ok(train::load_policy(
        &spec.out.join(train::POLICY_FILE),
        &spec.env.observation,
    )?)
}

fn candidate(step: u64, m: &Metrics) -> Candidate {
    Candidate {
        step,
        success_rate: m.success_rate,
        speed_score: m.speed_score,
        collisions: {
            let k = &m.collisions_by_kind;
            k.rear_end + k.lane_change + k.other
        },
        mean_return: m.mean_return,
    }
}

/// The choice recorded in the run directory `dir`, if its training made one.
pub fn read_selection(dir: &Path) -> Option<Selection> {
    let bytes = std::fs::read(dir.join(SELECTION_FILE)).ok()?;
    serde_json::from_slice(&bytes).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(step: u64, sr: f64, speed: f64) -> Candidate {
        Candidate {
            step,
            success_rate: sr,
            speed_score: speed,
            collisions: 0,
            mean_return: 0.0,
        }
    }

    #[test]
    fn the_best_is_the_safest_then_the_fastest_then_the_latest() {
        let all = [
            c(1, 0.9, 0.5),
            c(2, 0.95, 0.4),
            c(3, 0.95, 0.45),
            c(4, 0.8, 0.9),
        ];
        assert_eq!(best(&all).map(|c| c.step), Some(3));
        let tie = [c(1, 0.9, 0.5), c(2, 0.9, 0.5)];
        assert_eq!(best(&tie).map(|c| c.step), Some(2));
        assert!(best(&[]).is_none());
    }
}
