//! Agents: anything that maps an observation to one of the five meta-actions. The reference
//! policies live here; the DQN and the LLM policies build on the same trait. Training the DQN
//! is `train` (the loop) with `rl_env`, `rollout`, `transition`, `checkpoint`, `train_log` and
//! `error` beside it, each below the loop.

pub mod checkpoint;
pub mod dqn;
pub mod error;
pub mod llm_policy;
pub mod llm_scorer;
pub mod rl_env;
mod rollout;
pub mod sb3;
pub mod shaping;
pub mod train;
pub mod train_log;
pub mod transition;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{Action, Driver, Observation};

/// Why an agent could not choose an action.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Llm(#[from] crate::llm::client::LlmError),
    #[error(transparent)]
    Cached(#[from] crate::llm::cached::CachedError),
}

pub trait Policy {
    fn name(&self) -> &str;
    /// Called at the start of every episode with its seed.
    fn begin_episode(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &Observation) -> Result<Action, AgentError>;
    /// Who drives the ego while this policy runs: the policy's actions (every agent but
    /// [`SumoDriver`]).
    fn driver(&self) -> Driver {
        Driver::Agent
    }
    /// A short status for the progress bar (LLM calls and cache use).
    fn progress(&self) -> Option<String> {
        None
    }
    /// Agent-specific statistics for `metrics.json` (LLM calls, fallbacks, latency).
    fn stats(&self) -> Option<serde_json::Value> {
        None
    }
    /// The LLM's statistics, for adding up those of several evaluation workers.
    fn llm_stats(&self) -> Option<&crate::llm::cached::LlmStats> {
        None
    }
}

/// Always IDLE: keeps the lane and the initial 25 m/s target.
#[derive(Debug, Default)]
pub struct IdlePolicy;

impl Policy for IdlePolicy {
    fn name(&self) -> &'static str {
        "idle"
    }

    fn act(&mut self, _obs: &Observation) -> Result<Action, AgentError> {
        Ok(Action::Idle)
    }
}

/// SUMO's own driver: the ego's vType models drive it with SUMO's default modes, the
/// reference a learned agent is measured against from above. Its actions are never applied;
/// the records say what SUMO did.
#[derive(Debug, Default)]
pub struct SumoDriver;

impl Policy for SumoDriver {
    fn name(&self) -> &'static str {
        "sumo"
    }

    fn act(&mut self, _obs: &Observation) -> Result<Action, AgentError> {
        Ok(Action::Idle)
    }

    fn driver(&self) -> Driver {
        Driver::Sumo
    }
}

/// Uniformly random actions, reseeded per episode so episode `i` is reproducible.
#[derive(Debug)]
pub struct RandomPolicy {
    base_seed: u64,
    rng: ChaCha8Rng,
}

impl RandomPolicy {
    pub fn new(base_seed: u64) -> Self {
        RandomPolicy {
            base_seed,
            rng: ChaCha8Rng::seed_from_u64(base_seed),
        }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> &'static str {
        "random"
    }

    fn begin_episode(&mut self, seed: u64) {
        self.rng =
            ChaCha8Rng::seed_from_u64(self.base_seed ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    }

    fn act(&mut self, _obs: &Observation) -> Result<Action, AgentError> {
        Ok(Action::ALL[self.rng.random_range(0..Action::ALL.len())])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_policy_is_reproducible_per_episode_and_covers_all_actions() {
        let obs = Observation {
            speed: 25.0,
            ttc: [10.0; 3],
            lanes: None,
        };
        let mut a = RandomPolicy::new(42);
        let mut b = RandomPolicy::new(42);
        a.begin_episode(3);
        b.begin_episode(3);
        let xs: Vec<Action> = (0..200).map(|_| a.act(&obs).unwrap()).collect();
        let ys: Vec<Action> = (0..200).map(|_| b.act(&obs).unwrap()).collect();
        assert_eq!(xs, ys);
        for act in Action::ALL {
            assert!(xs.contains(&act), "{act:?} never drawn");
        }
        b.begin_episode(4);
        let zs: Vec<Action> = (0..200).map(|_| b.act(&obs).unwrap()).collect();
        assert_ne!(xs, zs);
    }
}
