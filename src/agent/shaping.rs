//! The authors' three reward-shaping schemes, combining the environment reward `r` in [0, 1]
//! with an LLM score `s` in 0..10. Applied only on non-terminal steps.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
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
            Scheme::Averaged => (r + 0.1 * s) / 2.0,
            Scheme::Centered => (r + 0.5 * (s - 5.0) / 5.0 + 0.5) / 2.0,
        }
    }

    /// The reward the learner sees: shaped on non-terminal steps, the environment's otherwise.
    pub fn reward(self, r: f64, s: f64, terminal: bool) -> f64 {
        if terminal {
            r
        } else {
            self.shape(r, s)
        }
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
    fn terminal_steps_are_not_shaped() {
        for s in [Scheme::Dense, Scheme::Averaged, Scheme::Centered] {
            assert_eq!(s.reward(0.2, 9.0, true), 0.2);
            assert_ne!(s.reward(0.2, 9.0, false), 0.2);
        }
    }
}
