//! The authors' three reward-shaping schemes, combining the environment reward `r` in [0, 1]
//! with an LLM score `s` in 0..10, applied on every step that does not terminate the episode
//! (the authors' `done` is gymnasium's `terminated`: time-limit steps are shaped); and the
//! shaper that scores transitions with an LLM while the simulation keeps going.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::dqn::OBS_DIM;
use super::error::TrainError;
use super::llm_scorer::LlmScorer;
use super::rl_env::RlStep;
use super::transition::{Shaper, Transition};
use crate::env::{Action, Observation};
use crate::llm::cached::Ticket;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// `r + 0.1 s`
    Dense,
    /// `(r + 0.1 s) / 2`
    Averaged,
    /// `(r + 0.5 (s - 5) / 5 + 0.5) / 2`: centred at 5, k = 0.5, rescaled to [0, 1].
    Centered,
}

impl Scheme {
    pub fn shape(self, r: f64, s: f64) -> f64 {
        match self {
            Scheme::Dense => r + 0.1 * s,
            Scheme::Averaged => f64::midpoint(r, 0.1 * s),
            Scheme::Centered => (r + 0.5 * (s - 5.0) / 5.0 + 0.5) / 2.0,
        }
    }

    /// [`Scheme::shape`] for rewards bound for the replay buffer: a score outside 0..10 is
    /// clamped into it, and a reward or score that is not a finite number is an error, since
    /// one NaN in a minibatch turns every weight into NaN.
    pub fn checked_shape(self, r: f64, s: f64) -> Result<f64, TrainError> {
        if !(r.is_finite() && s.is_finite()) {
            return Err(TrainError::Other(format!(
                "reward shaping: environment reward {r} and LLM score {s} must both be finite"
            )));
        }
        Ok(self.shape(r, s.clamp(0.0, 10.0)))
    }

    /// The reward the learner sees: shaped unless the step terminated the episode (a time
    /// limit does not terminate), the environment's otherwise.
    pub fn reward(self, r: f64, s: f64, terminal: bool) -> f64 {
        if terminal {
            r
        } else {
            self.shape(r, s)
        }
    }
}

fn observation_of(o: &[f32; OBS_DIM]) -> Observation {
    Observation {
        speed: f64::from(o[0]),
        ttc: [f64::from(o[1]), f64::from(o[2]), f64::from(o[3])],
        lanes: None,
    }
}

/// Shapes rewards with an LLM's scores. Each transition's scoring request starts when the
/// transition happens and runs while the simulation goes on; the training loop calls
/// [`Shaper::flush`] at the end of every stretch (before the next gradient step, a checkpoint
/// and the end of training), which waits for every score still out. Between two gradient
/// steps no action depends on a reward, so the replay buffer at every gradient step is the one
/// sequential scoring gives, whatever the latencies and however many requests are in flight.
/// Without workers (`--llm-in-flight 0`) each transition is scored before the next step.
pub struct LlmShaper<'a> {
    pub scorer: &'a mut LlmScorer,
    pub scheme: Scheme,
    pending: VecDeque<(Transition, Option<Ticket>)>,
}

impl<'a> LlmShaper<'a> {
    pub fn new(scorer: &'a mut LlmScorer, scheme: Scheme) -> Self {
        LlmShaper {
            scorer,
            scheme,
            pending: VecDeque::new(),
        }
    }

    fn release_oldest(&mut self, ready: &mut Vec<Transition>) -> Result<(), TrainError> {
        let Some((mut t, ticket)) = self.pending.pop_front() else {
            return Ok(());
        };
        if let Some(ticket) = ticket {
            let score = self
                .scorer
                .finish(ticket)
                .map_err(|e| TrainError::Other(format!("LLM scoring: {e}")))?;
            t.step.reward = self.scheme.checked_shape(t.step.env_reward, score)?;
            // As the shaping read it (checked finite above, clamped into 0..10).
            t.llm_score = Some(score.clamp(0.0, 10.0));
        }
        ready.push(t);
        Ok(())
    }
}

/// Whether a step's reward is shaped: the authors shape `not done` with done = gymnasium's
/// `terminated`, so a time-limit (truncated) step is shaped and a collision or goal is not.
pub fn is_shaped(step: &RlStep) -> bool {
    !step.terminated
}

impl Shaper for LlmShaper<'_> {
    fn push(&mut self, t: Transition, ready: &mut Vec<Transition>) -> Result<(), TrainError> {
        let ticket = match Action::from_index(t.action) {
            Some(a) if is_shaped(&t.step) => Some(
                self.scorer
                    .begin(&observation_of(&t.obs), a, &observation_of(&t.step.obs))
                    .map_err(|e| TrainError::Other(format!("LLM scoring: {e}")))?,
            ),
            _ => None,
        };
        self.pending.push_back((t, ticket));
        if self.scorer.llm.workers() == 0 {
            self.release_oldest(ready)?;
        }
        Ok(())
    }

    fn flush(&mut self, ready: &mut Vec<Transition>) -> Result<(), TrainError> {
        while !self.pending.is_empty() {
            self.release_oldest(ready)?;
        }
        Ok(())
    }

    fn progress(&self) -> String {
        self.scorer.llm.stats.progress()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_authors_formulas() {
        assert!((Scheme::Dense.shape(0.5, 8.0) - 1.3).abs() < 1e-12);
        assert!((Scheme::Averaged.shape(0.5, 8.0) - 0.65).abs() < 1e-12);
        assert!((Scheme::Centered.shape(0.5, 8.0) - (0.5 + 0.3 + 0.5) / 2.0).abs() < 1e-12);
        // Centered maps (r, s) in [0,1] x [0,10] onto [0, 1].
        assert_eq!(Scheme::Centered.shape(0.0, 0.0), 0.0);
        assert_eq!(Scheme::Centered.shape(1.0, 10.0), 1.0);
        assert_eq!(Scheme::Centered.shape(0.5, 5.0), 0.5);
        // Dense and averaged at the extremes.
        assert_eq!(Scheme::Dense.shape(1.0, 10.0), 2.0);
        assert_eq!(Scheme::Averaged.shape(1.0, 10.0), 1.0);
    }

    #[test]
    fn time_limit_steps_are_shaped_terminations_are_not() {
        let step = |terminated, truncated| RlStep {
            obs: [0.0; OBS_DIM],
            reward: 0.5,
            terminated,
            truncated,
            termination: None,
            env_reward: 0.5,
            nearby: 1,
        };
        assert!(is_shaped(&step(false, false)));
        assert!(
            is_shaped(&step(false, true)),
            "a time limit is not `done` for the authors"
        );
        assert!(!is_shaped(&step(true, false)));
    }

    #[test]
    fn non_finite_scores_never_become_rewards() {
        for sc in [Scheme::Dense, Scheme::Averaged, Scheme::Centered] {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let e = sc.checked_shape(0.5, bad).unwrap_err().to_string();
                assert!(e.contains("LLM score"), "{e}");
                assert!(sc.checked_shape(bad, 5.0).is_err());
            }
            // Out of range but finite: clamped to the scale's ends.
            assert_eq!(sc.checked_shape(0.5, 1e300).unwrap(), sc.shape(0.5, 10.0));
            assert_eq!(sc.checked_shape(0.5, -3.0).unwrap(), sc.shape(0.5, 0.0));
        }
    }

    #[test]
    fn terminal_steps_are_not_shaped() {
        for s in [Scheme::Dense, Scheme::Averaged, Scheme::Centered] {
            assert_eq!(s.reward(0.2, 9.0, true), 0.2);
            assert_ne!(s.reward(0.2, 9.0, false), 0.2);
        }
    }
}
