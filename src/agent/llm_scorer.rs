//! The LLM scorer of the hybrid agents: the paper's shaping prompt for a transition, answered
//! with a score 0..10, read as text (the paper's: a number, clipped; 0 when unreadable) or as
//! the expected score under the token log-probabilities.

use super::llm_policy::ReadMode;
use crate::env::{Action, Observation};
use crate::llm::cached::{CachedError, CachedLlm};
use crate::llm::parse::{parse_score, Parsed};
use crate::llm::prompt::{shaping_prompt, Template};

const DIGITS: [&str; 10] = ["0", "1", "2", "3", "4", "5", "6", "7", "8", "9"];

pub struct LlmScorer {
    pub llm: CachedLlm,
    template: Template,
    mode: ReadMode,
}

impl LlmScorer {
    pub fn new(llm: CachedLlm, template: Template, mode: ReadMode) -> Self {
        LlmScorer {
            llm,
            template,
            mode,
        }
    }

    /// The score of taking `action` from `before` to `after`, in 0..10.
    pub fn score(
        &mut self,
        before: &Observation,
        action: Action,
        after: &Observation,
    ) -> Result<f64, CachedError> {
        let prompt = shaping_prompt(&self.template, before, action, after);
        match self.mode {
            ReadMode::Text => {
                let text = self.llm.text(&prompt)?;
                let p = parse_score(&text);
                if let Parsed::Fallback { reason, .. } = &p {
                    tracing::debug!(%reason, "LLM score fell back to 0");
                    self.llm.stats.fallbacks += 1;
                }
                Ok(p.value())
            }
            ReadMode::Logprobs => {
                // The expected first digit. "10" is two tokens ("1", "0"); the first-token
                // distribution cannot tell "1" from "10", so a "1" counts as 1. The expectation
                // is smooth in the model's beliefs, which is the point of this mode.
                let p = self.llm.distribution(&prompt, &DIGITS)?;
                Ok(p.iter().enumerate().map(|(d, q)| d as f64 * q).sum())
            }
        }
    }
}
