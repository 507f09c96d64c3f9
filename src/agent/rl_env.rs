//! What the training loop steps: the [`RlEnv`] and [`RlVecEnv`] traits, and their adapters
//! over the driving environment and the vector of them, which decide how each training
//! episode starts (the seeded first reset, then continued or fresh traffic).

use super::dqn::OBS_DIM;
use serde::{Deserialize, Serialize};

use super::error::{Result, TrainError};
use crate::env::vector::{EpisodeStart, VecEnv};
use crate::env::{Action, Env, Termination};

/// How training episodes start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainResets {
    /// Keep the traffic running and re-insert the ego (no warm-up per episode; default).
    #[default]
    Continue,
    /// Fresh warmed-up traffic every episode (like highway-env's random placements; costs
    /// one warm-up per episode), from seeds that evaluation never uses ([`training_seed`]).
    Seeded,
}

/// The traffic seed of training episode `k` (k >= 1) with `--train-resets seeded`: far from
/// the evaluation's seeds (episode i is seed i), so an agent never trains on the traffic it
/// is evaluated on, and distinct for every agent seed below 1000 and episode below 100,000.
pub fn training_seed(seed: u64, k: u64) -> u64 {
    1_000_000 + (seed % 1000) * 100_000 + k % 100_000
}

/// One environment step as the learner sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct RlStep {
    pub obs: [f32; OBS_DIM],
    pub reward: f64,
    /// The episode ended in a way that does not bootstrap (collision, goal, failure).
    pub terminated: bool,
    /// The episode was cut by its time limit (bootstraps, as SB3 handles timeouts).
    pub truncated: bool,
    pub termination: Option<Termination>,
    /// The environment's own reward (differs from `reward` when it is shaped).
    pub env_reward: f64,
    /// Other vehicles near the ego after the step (an episode with none in any step ran on an
    /// empty road: the demand ran out).
    pub nearby: usize,
}

/// What the training loop needs from an environment.
pub trait RlEnv {
    fn reset(&mut self) -> Result<[f32; OBS_DIM]>;
    fn step(&mut self, action: usize) -> Result<RlStep>;
    /// Episodes begun so far, counting those of the run this one resumed (one entry; empty
    /// where the environment does not plan its starts).
    fn episodes_started(&self) -> Vec<u64> {
        Vec::new()
    }
}

/// The driving environment for training: the first reset uses `seed`; later ones follow
/// `resets`.
pub struct EnvAdapter<'a> {
    pub env: &'a mut Env,
    pub seed: u64,
    pub resets: TrainResets,
    /// Episodes begun, earlier processes' included.
    episodes: u64,
    /// Whether this process has reset the environment yet.
    reset_here: bool,
}

impl<'a> EnvAdapter<'a> {
    pub fn new(env: &'a mut Env, seed: u64) -> Self {
        Self::with_resets(env, seed, TrainResets::Continue)
    }

    pub fn with_resets(env: &'a mut Env, seed: u64, resets: TrainResets) -> Self {
        EnvAdapter {
            env,
            seed,
            resets,
            episodes: 0,
            reset_here: false,
        }
    }

    /// This adapter continuing a training that had begun `episodes` episodes (a resume):
    /// the next episode is the `episodes`-th of the seed sequence.
    #[must_use]
    pub fn resumed_after(mut self, episodes: u64) -> Self {
        self.episodes = episodes;
        self
    }
}

impl RlEnv for EnvAdapter<'_> {
    fn reset(&mut self) -> Result<[f32; OBS_DIM]> {
        let k = self.episodes;
        self.episodes += 1;
        let first_here = !std::mem::replace(&mut self.reset_here, true);
        let info = match (k, first_here, self.resets) {
            // Where the run's seed leaves no gap, the substitute seeds evaluation uses.
            (0, _, _) => self.env.reset_with_a_gap(self.seed)?.1,
            // A resumed process has no traffic to continue: fresh traffic from the episode's
            // own training seed, so the sequence goes on instead of starting again.
            (_, true, _) | (_, _, TrainResets::Seeded) => {
                self.env.reset_with_a_gap(training_seed(self.seed, k))?.1
            }
            // Dense traffic can leave no gap for the ego: fresh traffic from the episode's
            // training seed then, as the vector environment does (`EpisodeStart::ContinueOr`).
            (_, false, TrainResets::Continue) => match self.env.reset_continue() {
                Err(crate::env::EnvError::NoGap { .. }) => {
                    tracing::debug!(episode = k, "no gap for the ego; fresh traffic");
                    self.env.reset_with_a_gap(training_seed(self.seed, k))?.1
                }
                other => other?,
            },
        };
        Ok(info.observation.features())
    }

    fn episodes_started(&self) -> Vec<u64> {
        vec![self.episodes]
    }

    fn step(&mut self, action: usize) -> Result<RlStep> {
        let a = Action::from_index(action)
            .ok_or_else(|| TrainError::Other(format!("action {action} is not one of 0..4")))?;
        let out = self.env.step(a)?;
        Ok(RlStep {
            obs: out.observation.features(),
            reward: out.train_reward,
            terminated: out.done.is_some_and(|d| d != Termination::TimeLimit),
            truncated: out.done == Some(Termination::TimeLimit),
            termination: out.done,
            env_reward: out.reward,
            nearby: out.record.nearby,
        })
    }
}

/// One environment's part of a vector step (SB3's `VecEnv`, same-step autoreset).
#[derive(Debug, Clone, PartialEq)]
pub struct RlVecStep {
    /// The step; on an episode's end `step.obs` is its last observation (SB3's
    /// `terminal_observation`), which goes into the replay buffer.
    pub step: RlStep,
    /// The observation to act on next: the next episode's first after an end.
    pub next_obs: [f32; OBS_DIM],
}

/// What vector training needs: `n` environments stepped together, each resetting itself in
/// the step that ends its episode.
pub trait RlVecEnv {
    fn num_envs(&self) -> usize;
    /// The first observation of every environment.
    fn reset(&mut self) -> Result<Vec<[f32; OBS_DIM]>>;
    fn step(&mut self, actions: &[usize]) -> Result<Vec<RlVecStep>>;
    /// Episodes begun in each environment, counting those of the run this one resumed (empty
    /// where the vector does not plan its starts).
    fn episodes_started(&self) -> Vec<u64> {
        Vec::new()
    }
}

/// How environment `i` of `n` begins its `k`-th training episode (both from 0). Environment
/// 0 follows [`EnvAdapter`] (the first episode on `seed`, later ones as `resets` says), so
/// one environment trains as without a vector. The others take their first episode, and with
/// `--train-resets seeded` every episode, from [`training_seed`] at index `k n + i`: never an
/// evaluation seed, and distinct between environments and episodes while `k n + i` < 100,000.
/// The first episode of a resumed process (`first_here`, `k` > 0) has no traffic to continue
/// and takes its training seed too.
pub fn episode_start(
    seed: u64,
    resets: TrainResets,
    (n, i): (usize, usize),
    k: u64,
    first_here: bool,
) -> EpisodeStart {
    let index = k * n as u64 + i as u64;
    match (index, k == 0 || first_here, resets) {
        (0, _, _) => EpisodeStart::Seed(seed),
        (_, true, _) | (_, _, TrainResets::Seeded) => {
            EpisodeStart::Seed(training_seed(seed, index))
        }
        (_, false, TrainResets::Continue) => EpisodeStart::Continue,
    }
}

/// A vector of driving environments for training, started as [`episode_start`] says.
pub struct VecEnvAdapter {
    env: VecEnv,
    actions: Vec<Action>,
    /// Episodes each environment had begun in the runs this one resumed.
    earlier: Vec<u64>,
}

impl VecEnvAdapter {
    pub fn new(env: VecEnv, seed: u64, resets: TrainResets) -> Self {
        Self::resumed_after(env, seed, resets, Vec::new())
    }

    /// [`VecEnvAdapter::new`] continuing a training whose environment `i` had begun
    /// `earlier[i]` episodes (a resume; missing entries: 0).
    pub fn resumed_after(
        env: VecEnv,
        seed: u64,
        resets: TrainResets,
        mut earlier: Vec<u64>,
    ) -> Self {
        let n = env.len();
        earlier.resize(n, 0);
        let from = earlier.clone();
        let plan = Box::new(move |i: usize, k: u64| {
            episode_start(seed, resets, (n, i), from[i] + k, k == 0)
        });
        VecEnvAdapter {
            env: env.with_starts(plan),
            actions: Vec::with_capacity(n),
            earlier,
        }
    }
}

impl RlVecEnv for VecEnvAdapter {
    fn num_envs(&self) -> usize {
        self.env.len()
    }

    fn episodes_started(&self) -> Vec<u64> {
        let begun = self.env.episodes_begun();
        self.earlier.iter().zip(begun).map(|(a, b)| a + b).collect()
    }

    fn reset(&mut self) -> Result<Vec<[f32; OBS_DIM]>> {
        Ok(self
            .env
            .reset()?
            .iter()
            .map(|r| r.observation.features())
            .collect())
    }

    fn step(&mut self, actions: &[usize]) -> Result<Vec<RlVecStep>> {
        self.actions.clear();
        for &a in actions {
            let a = Action::from_index(a)
                .ok_or_else(|| TrainError::Other(format!("action {a} is not one of 0..4")))?;
            self.actions.push(a);
        }
        let out = self.env.step(&self.actions)?;
        let rewards = out.rewards.into_iter().zip(out.train_rewards);
        let steps = out.infos.into_iter().zip(out.observations).zip(rewards);
        Ok(steps
            .map(|((info, next), (env_reward, reward))| {
                let last = info.final_observation.as_ref().unwrap_or(&next);
                RlVecStep {
                    step: RlStep {
                        obs: last.features(),
                        reward,
                        terminated: info
                            .termination
                            .is_some_and(|d| d != Termination::TimeLimit),
                        truncated: info.termination == Some(Termination::TimeLimit),
                        termination: info.termination,
                        env_reward,
                        nearby: info.record.nearby,
                    },
                    next_obs: next.features(),
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resumed_vector_continues_every_environments_seeds() {
        let (seed, n) = (7, 3);
        for resets in [TrainResets::Seeded, TrainResets::Continue] {
            // Environment 1's fourth episode, in a process that began it: fresh traffic only
            // when seeded.
            let later = episode_start(seed, resets, (n, 1), 3, false);
            let expected = match resets {
                TrainResets::Seeded => EpisodeStart::Seed(training_seed(seed, 3 * 3 + 1)),
                TrainResets::Continue => EpisodeStart::Continue,
            };
            assert_eq!(later, expected);
            // The same episode first in a resumed process: its own training seed, never
            // the first episode's.
            let resumed = episode_start(seed, resets, (n, 1), 3, true);
            assert_eq!(resumed, EpisodeStart::Seed(training_seed(seed, 3 * 3 + 1)));
            assert_eq!(
                episode_start(seed, resets, (n, 0), 0, true),
                EpisodeStart::Seed(seed)
            );
        }
    }
}
