//! An LLM client with its answer cache and statistics: calls, cache hits, fallbacks,
//! latencies. Agents ask it for text or for a first-token distribution.

use serde::Serialize;

use super::cache::{self, AnswerCache, CacheError};
use super::client::{LlmClient, LlmError};

#[derive(Debug, thiserror::Error)]
pub enum CachedError {
    #[error(transparent)]
    Llm(#[from] LlmError),
    #[error(transparent)]
    Cache(#[from] CacheError),
}

/// Calls, cache use, fallbacks and latencies, reported in `metrics.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LlmStats {
    /// Requests answered (from the server or the cache).
    pub requests: u64,
    /// Requests that went to the server.
    pub calls: u64,
    pub cache_hits: u64,
    pub cache_hit_rate: f64,
    pub fallbacks: u64,
    pub latency_p50_ms: f64,
    pub latency_p95_ms: f64,
    #[serde(skip)]
    latencies_ms: Vec<f64>,
}

impl LlmStats {
    /// Total time spent waiting for the server, milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.latencies_ms.iter().sum()
    }

    fn record_call(&mut self, ms: f64) {
        self.calls += 1;
        self.latencies_ms.push(ms);
    }

    /// These statistics with the latency percentiles filled in, for reports. Computed here
    /// rather than per call: sorting the whole history on every call grows quadratically over
    /// a training run.
    pub fn report(&self) -> LlmStats {
        let mut out = self.clone();
        let mut v = self.latencies_ms.clone();
        v.sort_by(f64::total_cmp);
        if !v.is_empty() {
            let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
            out.latency_p50_ms = q(0.5);
            out.latency_p95_ms = q(0.95);
        }
        out
    }

    fn record_request(&mut self, hit: bool) {
        self.requests += 1;
        if hit {
            self.cache_hits += 1;
        }
        self.cache_hit_rate = self.cache_hits as f64 / self.requests as f64;
    }
}

pub struct CachedLlm {
    pub client: LlmClient,
    pub cache: Option<AnswerCache>,
    pub stats: LlmStats,
}

impl CachedLlm {
    pub fn new(client: LlmClient, cache: Option<AnswerCache>) -> Self {
        CachedLlm {
            client,
            cache,
            stats: LlmStats::default(),
        }
    }

    fn key(&self, mode: &str, prompt: &str) -> String {
        let s = &self.client.spec;
        let d = serde_json::to_string(&self.client.decoding).unwrap_or_default();
        let backend = format!("{:?}@{}", s.backend, s.url);
        cache::key(&backend, &s.model, &d, mode, prompt)
    }

    fn cached(&mut self, key: &str) -> Result<Option<String>, CachedError> {
        let v = match &mut self.cache {
            Some(c) => c.get(key)?,
            None => None,
        };
        self.stats.record_request(v.is_some());
        Ok(v)
    }

    fn store(&mut self, key: &str, value: &str) -> Result<(), CachedError> {
        if let Some(c) = &mut self.cache {
            c.put(key, value)?;
        }
        Ok(())
    }

    /// The text answer to `prompt`.
    pub fn text(&mut self, prompt: &str) -> Result<String, CachedError> {
        let k = self.key("text", prompt);
        if let Some(v) = self.cached(&k)? {
            return Ok(v);
        }
        let a = self.client.complete(prompt)?;
        self.stats.record_call(a.latency.as_secs_f64() * 1e3);
        self.store(&k, &a.text)?;
        Ok(a.text)
    }

    /// The renormalised first-token probabilities of `choices`.
    pub fn distribution(
        &mut self,
        prompt: &str,
        choices: &[&str],
    ) -> Result<Vec<f64>, CachedError> {
        let k = self.key(&format!("logprobs:{}", choices.join(",")), prompt);
        if let Some(v) = self.cached(&k)? {
            if let Ok(p) = serde_json::from_str::<Vec<f64>>(&v) {
                if p.len() == choices.len() {
                    return Ok(p);
                }
            }
        }
        let (p, latency) = self.client.first_token_distribution(prompt, choices)?;
        self.stats.record_call(latency.as_secs_f64() * 1e3);
        self.store(&k, &serde_json::to_string(&p).unwrap_or_default())?;
        Ok(p)
    }
}
