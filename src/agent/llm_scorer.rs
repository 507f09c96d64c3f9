//! The LLM scorer of the hybrid agents: the paper's shaping prompt for a transition, answered
//! with a score 0..10, read as text (the authors' way: the whole answer as one number, or
//! leniently: the first number; clipped, 0 when unreadable) or as the expected score under the
//! token log-probabilities of the answers 0..10.

use super::llm_policy::ReadMode;
use crate::env::{Action, Observation};
use crate::llm::cached::{CachedError, CachedLlm, OnLlmError, Query, Reply, Ticket};
use crate::llm::client::AnswerSet;
use crate::llm::parse::{parse_score, parse_score_paper, Parsed};
use crate::llm::prompt::{shaping_prompt, Template};

pub struct LlmScorer {
    pub llm: CachedLlm,
    template: Template,
    mode: ReadMode,
    on_error: OnLlmError,
}

impl LlmScorer {
    pub fn new(llm: CachedLlm, template: Template, mode: ReadMode, on_error: OnLlmError) -> Self {
        LlmScorer {
            llm,
            template,
            mode,
            on_error,
        }
    }

    /// Starts scoring `action` from `before` to `after`.
    pub fn begin(
        &mut self,
        before: &Observation,
        action: Action,
        after: &Observation,
    ) -> Result<Ticket, CachedError> {
        let prompt = shaping_prompt(&self.template, before, action, after);
        let answers = AnswerSet::SCORE;
        self.llm.begin(match self.mode {
            ReadMode::Text | ReadMode::Paper => Query::Text { prompt, answers },
            ReadMode::Logprobs => Query::Distribution { prompt, answers },
        })
    }

    /// The score of a begun transition, in 0..10.
    pub fn finish(&mut self, ticket: Ticket) -> Result<f64, CachedError> {
        let reply = match self.llm.finish(ticket) {
            Ok(r) => r,
            Err(CachedError::Llm(e)) if self.on_error == OnLlmError::Fallback => {
                tracing::warn!(error = %e, "LLM score failed; using 0");
                self.llm.stats.fallbacks += 1;
                return Ok(0.0);
            }
            Err(e) => return Err(e),
        };
        Ok(match reply {
            Reply::Text(text) => {
                let p = if self.mode == ReadMode::Paper {
                    parse_score_paper(&text)
                } else {
                    parse_score(&text)
                };
                if let Parsed::Fallback { reason, .. } = &p {
                    tracing::debug!(%reason, "LLM score fell back to 0");
                    self.llm.stats.fallbacks += 1;
                }
                p.value()
            }
            // The expectation is smooth in the model's beliefs, which is the point of this
            // mode.
            Reply::Distribution(p) => {
                if let Some(s) = expected_score(&p) {
                    s
                } else {
                    // A server's logprobs can overflow (a logprob of 1000 is e^1000 = inf,
                    // and inf / inf = NaN): such an answer says nothing, like unreadable text.
                    tracing::warn!(?p, "LLM score distribution is not a distribution; using 0");
                    self.llm.stats.fallbacks += 1;
                    0.0
                }
            }
        })
    }

    /// The score of taking `action` from `before` to `after`, in 0..10 (blocking).
    pub fn score(
        &mut self,
        before: &Observation,
        action: Action,
        after: &Observation,
    ) -> Result<f64, CachedError> {
        let t = self.begin(before, action, after)?;
        self.finish(t)
    }
}

/// The expected score under `p` (the probabilities of 0, 1, ...), or None where `p` is not a
/// distribution: an entry negative or not finite, or a total away from 1. Always in
/// 0 ..= the largest score when it is Some.
pub fn expected_score(p: &[f64]) -> Option<f64> {
    let total: f64 = p.iter().sum();
    if p.iter().any(|q| !q.is_finite() || *q < 0.0) || (total - 1.0).abs() > 1e-6 {
        return None;
    }
    let max = p.len().saturating_sub(1) as f64;
    let e: f64 = p.iter().enumerate().map(|(s, q)| s as f64 * q).sum();
    Some(e.clamp(0.0, max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_distribution_gives_its_expectation() {
        let mut p = vec![0.0; 11];
        p[8] = 0.5;
        p[10] = 0.5;
        assert_eq!(expected_score(&p), Some(9.0));
    }

    #[test]
    fn overflowed_or_negative_distributions_give_no_score() {
        // What distribution() makes of a logprob of 1000: exp overflows, inf / inf is NaN.
        let inf = 1000f64.exp();
        let mut p = vec![0.0; 11];
        p[3] = inf / inf;
        assert_eq!(expected_score(&p), None);
        p[3] = f64::INFINITY;
        assert_eq!(expected_score(&p), None);
        let mut q = vec![0.0; 11];
        (q[0], q[10]) = (-1.0, 2.0);
        assert_eq!(expected_score(&q), None);
        assert_eq!(expected_score(&[0.2, 0.2]), None, "does not sum to 1");
    }
}
