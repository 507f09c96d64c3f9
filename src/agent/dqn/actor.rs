//! Acting: SB3's epsilon-greedy choice of actions, for one environment or a vector of them,
//! and the environment step count that drives the schedule.

use candle_core::Device;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::network::QNetwork;
use super::{epsilon, DqnConfig, Result, N_ACTIONS, OBS_DIM};

/// What acting reads and writes: the acting network, the exploration stream, the step count
/// (and, when tracing, the exploration rate of every vector step). Lent by
/// [`super::Dqn::act_while_learning`] for one stretch of environment steps.
pub struct Actor<'a> {
    pub(super) q: &'a QNetwork,
    pub(super) rng: &'a mut ChaCha8Rng,
    pub(super) cfg: &'a DqnConfig,
    pub(super) device: &'a Device,
    pub(super) steps: &'a mut u64,
    pub(super) trace: Option<&'a mut Vec<(u64, f64)>>,
}

impl Actor<'_> {
    /// Environment steps (transitions) taken so far.
    pub fn steps(&self) -> u64 {
        *self.steps
    }

    /// Counts `n` environment steps as taken, once they have been stepped; the schedule and
    /// the due training phases follow this count.
    pub fn count_steps(&mut self, n: u64) {
        *self.steps += n;
    }

    /// SB3's `_sample_action`: uniformly random actions while fewer than `learning_starts`
    /// steps were taken (the network is not asked), then epsilon-greedy at the current step
    /// of `total`.
    pub fn act(&mut self, obs: &[f32; OBS_DIM], total: u64) -> Result<usize> {
        if *self.steps < self.cfg.learning_starts {
            return Ok(self.rng.random_range(0..N_ACTIONS));
        }
        let eps = epsilon(self.cfg, *self.steps, total);
        if self.rng.random::<f64>() < eps {
            Ok(self.rng.random_range(0..N_ACTIONS))
        } else {
            self.q.greedy(obs, self.device)
        }
    }

    /// [`Actor::act`] for one step of a vector of environments, SB3's way (`_sample_action`
    /// and DQN's `predict`): uniform actions while fewer than `learning_starts` transitions
    /// were taken, then one draw against epsilon for the whole step, which explores in every
    /// environment or in none. Greedy actions are taken one observation at a time, so an
    /// environment's action does not depend on how many others there are. With one
    /// environment this is [`Actor::act`], draw for draw. A trace records the step count and
    /// the exploration rate of the step (SB3's `exploration_rate`, also during the warm-up,
    /// where it is not used).
    pub fn act_vec(
        &mut self,
        obs: &[[f32; OBS_DIM]],
        total: u64,
        out: &mut Vec<usize>,
    ) -> Result<()> {
        out.clear();
        let eps = epsilon(self.cfg, *self.steps, total);
        let uniform = *self.steps < self.cfg.learning_starts || self.rng.random::<f64>() < eps;
        for o in obs {
            out.push(if uniform {
                self.rng.random_range(0..N_ACTIONS)
            } else {
                self.q.greedy(o, self.device)?
            });
        }
        if let Some(t) = self.trace.as_deref_mut() {
            t.push((*self.steps, eps));
        }
        Ok(())
    }
}
