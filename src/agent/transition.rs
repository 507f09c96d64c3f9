//! What passes from acting to the replay buffer: a [`Transition`], and the [`Shaper`] that may
//! rewrite its reward on the way (the hybrid agents' LLM scores).

use super::dqn::OBS_DIM;
use super::error::Result;
use super::rl_env::RlStep;

/// One transition on its way to the replay buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub obs: [f32; OBS_DIM],
    pub action: usize,
    /// The step's outcome; a shaper rewrites `step.reward`.
    pub step: RlStep,
    /// The learner's step count after this transition (for the episode log).
    pub end_step: u64,
    /// The environment of the vector it happened in (0 without a vector).
    pub env: usize,
    /// The LLM's score of it (0..10), once a shaper has scored it.
    pub llm_score: Option<f64>,
}

/// Rewrites rewards before transitions enter the replay buffer. It may hold transitions back
/// while their scores are on their way, but the training loop calls [`Shaper::flush`] at the
/// end of every stretch (before a gradient step, a checkpoint or the end), and it hands
/// transitions back in the order it got them, so the replay buffer at every gradient step does
/// not depend on the latencies.
pub trait Shaper {
    /// Takes the next transition; appends to `ready` those whose reward is final.
    fn push(&mut self, t: Transition, ready: &mut Vec<Transition>) -> Result<()>;
    /// Waits for everything still pending and appends it to `ready`, in order; on an error,
    /// what was final before the failing transition is in `ready`.
    fn flush(&mut self, ready: &mut Vec<Transition>) -> Result<()>;
    /// A short status for the progress bar.
    fn progress(&self) -> String {
        String::new()
    }
}
