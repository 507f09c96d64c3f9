//! The LLM-only agent: the paper's action prompt, answered by an LLM, read as text (the
//! paper's way: one digit or IDLE) or from the log-probabilities of the five answers.

use serde::Serialize;

use super::{AgentError, Policy};
use crate::env::{Action, Observation};
use crate::llm::cached::CachedLlm;
use crate::llm::parse::{parse_action, Parsed};
use crate::llm::prompt::{action_prompt, Template};

/// How an answer is read.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum ReadMode {
    /// Parse the reply; anything but a single digit 0..4 falls back to IDLE (the paper's).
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
}

impl LlmPolicy {
    pub fn new(llm: CachedLlm, template: Template, mode: ReadMode) -> Self {
        LlmPolicy {
            llm,
            template,
            mode,
        }
    }
}

const DIGITS: [&str; 5] = ["0", "1", "2", "3", "4"];

impl Policy for LlmPolicy {
    fn name(&self) -> &str {
        "llm"
    }

    fn act(&mut self, obs: &Observation) -> Result<Action, AgentError> {
        let prompt = action_prompt(&self.template, obs);
        let index = match self.mode {
            ReadMode::Text => {
                let text = self.llm.text(&prompt)?;
                let p = parse_action(&text);
                if let Parsed::Fallback { reason, .. } = &p {
                    tracing::debug!(%reason, "LLM answer fell back to IDLE");
                    self.llm.stats.fallbacks += 1;
                }
                p.value()
            }
            ReadMode::Logprobs => {
                let p = self.llm.distribution(&prompt, &DIGITS)?;
                crate::agent::dqn::argmax(&p.iter().map(|x| *x as f32).collect::<Vec<_>>())
            }
        };
        Ok(Action::from_index(index).unwrap_or(Action::Idle))
    }

    fn stats(&self) -> Option<serde_json::Value> {
        serde_json::to_value(self.llm.stats.report()).ok()
    }
}
