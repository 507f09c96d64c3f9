//! The LLM-only agent: the paper's action prompt, answered by an LLM, read as text (the
//! paper's way: one digit or IDLE) or from the log-probabilities of the five answers.

use serde::Serialize;

use super::{AgentError, Policy};
use crate::env::{Action, Observation};
use crate::llm::client::LlmClient;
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

/// Calls, fallbacks and latencies, reported in `metrics.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LlmStats {
    pub calls: u64,
    pub fallbacks: u64,
    pub latency_p50_ms: f64,
    pub latency_p95_ms: f64,
    #[serde(skip)]
    latencies_ms: Vec<f64>,
}

impl LlmStats {
    /// Total time spent waiting for answers, milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.latencies_ms.iter().sum()
    }

    pub fn record(&mut self, ms: f64) {
        self.calls += 1;
        self.latencies_ms.push(ms);
        let mut v = self.latencies_ms.clone();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        self.latency_p50_ms = q(0.5);
        self.latency_p95_ms = q(0.95);
    }
}

pub struct LlmPolicy {
    client: LlmClient,
    template: Template,
    mode: ReadMode,
    pub stats: LlmStats,
}

impl LlmPolicy {
    pub fn new(client: LlmClient, template: Template, mode: ReadMode) -> Self {
        LlmPolicy {
            client,
            template,
            mode,
            stats: LlmStats::default(),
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
                let a = self.client.complete(&prompt)?;
                self.stats.record(a.latency.as_secs_f64() * 1e3);
                let p = parse_action(&a.text);
                if let Parsed::Fallback { reason, .. } = &p {
                    tracing::debug!(%reason, "LLM answer fell back to IDLE");
                    self.stats.fallbacks += 1;
                }
                p.value()
            }
            ReadMode::Logprobs => {
                let (p, latency) = self.client.first_token_distribution(&prompt, &DIGITS)?;
                self.stats.record(latency.as_secs_f64() * 1e3);
                crate::agent::dqn::argmax(&p.iter().map(|x| *x as f32).collect::<Vec<_>>())
            }
        };
        Ok(Action::from_index(index).unwrap_or(Action::Idle))
    }

    fn stats(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.stats).ok()
    }
}
