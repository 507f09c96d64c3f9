//! The LLM-only agent: the paper's action prompt, answered by an LLM, read as text (the
//! authors' way, or leniently) or from the log-probabilities of the five answers.

use serde::Serialize;

use super::{AgentError, Policy};
use crate::env::{Action, Observation};
use crate::llm::cached::{CachedError, CachedLlm, OnLlmError, Query, Reply};
use crate::llm::client::AnswerSet;
use crate::llm::parse::{parse_action, parse_action_paper, Parsed};
use crate::llm::prompt::{action_prompt, Template};

/// How an answer is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadMode {
    /// The authors' reading: the whole answer, stripped, as one number (Python's `int()` for
    /// actions, `float()` for scores), else IDLE / 0; no token cap.
    Paper,
    /// Lenient: a single digit 0..4 (a trailing period allowed) for actions, the first number
    /// in the text for scores, else IDLE / 0; answers capped at 8 tokens.
    #[default]
    Text,
    /// The most likely of the answers "0".."4" by token log-probability (no parse failures).
    Logprobs,
}

pub use crate::llm::cached::LlmStats;

pub struct LlmPolicy {
    llm: CachedLlm,
    template: Template,
    mode: ReadMode,
    on_error: OnLlmError,
}

impl LlmPolicy {
    pub fn new(llm: CachedLlm, template: Template, mode: ReadMode, on_error: OnLlmError) -> Self {
        LlmPolicy {
            llm,
            template,
            mode,
            on_error,
        }
    }
}

impl Policy for LlmPolicy {
    fn name(&self) -> &'static str {
        "llm"
    }

    fn act(&mut self, obs: &Observation) -> Result<Action, AgentError> {
        let prompt = action_prompt(&self.template, obs);
        let answers = AnswerSet::ACTION;
        let t = self.llm.begin(match self.mode {
            ReadMode::Text | ReadMode::Paper => Query::Text { prompt, answers },
            ReadMode::Logprobs => Query::Distribution { prompt, answers },
        })?;
        let reply = match self.llm.finish(t) {
            Ok(r) => r,
            Err(CachedError::Llm(e)) if self.on_error == OnLlmError::Fallback => {
                tracing::warn!(error = %e, "LLM action failed; using IDLE");
                self.llm.stats.fallbacks += 1;
                return Ok(Action::Idle);
            }
            Err(e) => return Err(e.into()),
        };
        let index = match reply {
            Reply::Text(text) => {
                let p = if self.mode == ReadMode::Paper {
                    parse_action_paper(&text)
                } else {
                    parse_action(&text)
                };
                if let Parsed::Fallback { reason, .. } = &p {
                    tracing::debug!(%reason, "LLM answer fell back to IDLE");
                    self.llm.stats.fallbacks += 1;
                }
                p.value()
            }
            Reply::Distribution(p) => {
                crate::agent::dqn::argmax(&p.iter().map(|x| *x as f32).collect::<Vec<_>>())
            }
        };
        Ok(Action::from_index(index).unwrap_or(Action::Idle))
    }

    fn progress(&self) -> Option<String> {
        Some(self.llm.stats.progress())
    }

    fn stats(&self) -> Option<serde_json::Value> {
        serde_json::to_value(self.llm.stats.report()).ok()
    }

    fn llm_stats(&self) -> Option<&crate::llm::cached::LlmStats> {
        Some(&self.llm.stats)
    }
}
