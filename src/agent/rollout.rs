//! The acting side of the training loop: one stretch of environment steps at a time, acting
//! through the DQN's [`Actor`], with the transitions staged for the replay buffer (through the
//! reward shaper, when there is one).

use indicatif::ProgressBar;

use super::dqn::{Actor, OBS_DIM};
use super::error::TrainError;
use super::rl_env::{RlEnv, RlVecEnv};
use super::transition::{Shaper, Transition};

/// The environments a run steps: one (acting on each observation as it comes), or a vector.
pub(super) enum Envs<'e> {
    One(&'e mut dyn RlEnv),
    Many(&'e mut dyn RlVecEnv),
}

impl Envs<'_> {
    /// Environments stepped at once.
    pub(super) fn n(&self) -> u64 {
        match self {
            Envs::One(_) => 1,
            Envs::Many(v) => v.num_envs().max(1) as u64,
        }
    }

    /// Episodes begun in each environment (this process's and the ones it resumed after),
    /// for the checkpoint a resume continues the training seeds from.
    pub(super) fn episodes_started(&self) -> Vec<u64> {
        match self {
            Envs::One(e) => e.episodes_started(),
            Envs::Many(v) => v.episodes_started(),
        }
    }
}

/// Why a stretch stopped early.
pub(super) enum StepFailure {
    /// The shaper (its LLM) gave up: checkpoint and stop.
    Shaper(TrainError),
    Other(TrainError),
}

/// What acting carries from one stretch to the next.
pub(super) struct Rollout {
    /// What the single environment acts on next (`None`: it resets first).
    obs: Option<[f32; OBS_DIM]>,
    /// Episodes the environments ended (counted as they end, before a shaper releases them).
    pub(super) episodes_ended: u64,
    /// Transitions whose rewards are final, for the replay buffer at the end of the stretch.
    pub(super) staged: Vec<Transition>,
    /// What each environment of a vector acts on next (empty before the first reset).
    vec_obs: Vec<[f32; OBS_DIM]>,
}

impl Rollout {
    /// A rollout that starts with a reset, after `episodes_ended` episodes of earlier runs.
    pub(super) fn new(episodes_ended: u64) -> Self {
        Rollout {
            obs: None,
            episodes_ended,
            staged: Vec::with_capacity(16),
            vec_obs: Vec::new(),
        }
    }

    /// Acts, steps and stages in `envs` until the actor's step count reaches `end` (of
    /// `total`, for the exploration schedule).
    pub(super) fn run<'s>(
        &mut self,
        actor: &mut Actor<'_>,
        envs: &mut Envs<'_>,
        shaper: Option<&mut (dyn Shaper + 's)>,
        (end, total): (u64, u64),
        progress: &ProgressBar,
    ) -> Result<(), StepFailure> {
        match envs {
            Envs::One(env) => self.run_single(actor, &mut **env, shaper, (end, total), progress),
            Envs::Many(env) => self.run_vector(actor, &mut **env, shaper, (end, total), progress),
        }
    }

    /// Stages `t` for the replay buffer, through the shaper if there is one.
    fn stage<'s>(
        &mut self,
        shaper: Option<&mut (dyn Shaper + 's)>,
        t: Transition,
    ) -> Result<(), StepFailure> {
        if let Some(sh) = shaper {
            return sh.push(t, &mut self.staged).map_err(StepFailure::Shaper);
        }
        self.staged.push(t);
        Ok(())
    }

    /// [`Rollout::run`] on one environment, each transition through the shaper if any.
    fn run_single<'s>(
        &mut self,
        actor: &mut Actor<'_>,
        env: &mut dyn RlEnv,
        mut shaper: Option<&mut (dyn Shaper + 's)>,
        (end, total): (u64, u64),
        progress: &ProgressBar,
    ) -> Result<(), StepFailure> {
        let other = StepFailure::Other;
        while actor.steps() < end {
            let o = match self.obs {
                Some(o) => o,
                None => env.reset().map_err(other)?,
            };
            let a = actor.act(&o, total).map_err(|e| other(e.into()))?;
            let s = env.step(a).map_err(other)?;
            let done = s.terminated || s.truncated;
            self.obs = (!done).then_some(s.obs);
            let t = Transition {
                obs: o,
                action: a,
                step: s,
                end_step: actor.steps() + 1,
                env: 0,
                llm_score: None,
            };
            self.stage(shaper.as_deref_mut(), t)?;
            actor.count_steps(1);
            progress.inc(1);
            if done {
                self.episodes_ended += 1;
            }
        }
        Ok(())
    }

    /// [`Rollout::run`] on a vector: acts in every environment at once until the step count
    /// reaches `end` (or passes it, when `end` is not a multiple of their number), each
    /// transition through the shaper if any, in environment order.
    fn run_vector<'s>(
        &mut self,
        actor: &mut Actor<'_>,
        env: &mut dyn RlVecEnv,
        mut shaper: Option<&mut (dyn Shaper + 's)>,
        (end, total): (u64, u64),
        progress: &ProgressBar,
    ) -> Result<(), StepFailure> {
        let other = StepFailure::Other;
        let n = env.num_envs() as u64;
        if self.vec_obs.is_empty() {
            self.vec_obs = env.reset().map_err(other)?;
        }
        let mut actions = Vec::with_capacity(self.vec_obs.len());
        while actor.steps() < end {
            let acted = actor.act_vec(&self.vec_obs, total, &mut actions);
            acted.map_err(|e| other(e.into()))?;
            let out = env.step(&actions).map_err(other)?;
            if out.len() != self.vec_obs.len() {
                let detail = format!("{} results for {} environments", out.len(), n);
                return Err(other(TrainError::Other(detail)));
            }
            actor.count_steps(n);
            // Every environment's step happened: each is counted (episodes, observations)
            // even after the shaper failed on an earlier one, so the counts a checkpoint
            // takes from here agree with the steps counted above.
            let mut failed = None;
            for (i, (s, &a)) in out.into_iter().zip(&actions).enumerate() {
                if s.step.terminated || s.step.truncated {
                    self.episodes_ended += 1;
                }
                let o = std::mem::replace(&mut self.vec_obs[i], s.next_obs);
                let t = Transition {
                    obs: o,
                    action: a,
                    step: s.step,
                    end_step: actor.steps(),
                    env: i,
                    llm_score: None,
                };
                if failed.is_none() {
                    failed = self.stage(shaper.as_deref_mut(), t).err();
                }
            }
            progress.inc(n);
            if let Some(e) = failed {
                return Err(e);
            }
        }
        Ok(())
    }
}
