//! HTTP clients for LLM servers (reqwest, blocking): Ollama's `/api/generate` and
//! OpenAI-compatible `/v1/chat/completions` (llama.cpp server, vLLM, LM Studio, hosted APIs).
//! Everything a server sends is untrusted: malformed JSON, missing fields and huge bodies are
//! errors, never panics.

use std::str::FromStr;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

/// The environment variable holding the API key for `openai:` backends (never a flag, so it
/// stays out of shell history and result files).
pub const API_KEY_ENV: &str = "SUMO_LLM_RL_API_KEY";
/// Responses larger than this are refused.
const MAX_BODY_BYTES: usize = 4 << 20;

#[derive(Debug, thiserror::Error)]
pub enum LlmError {
    #[error("--llm {spec:?}: {detail}")]
    Spec { spec: String, detail: String },
    #[error("cannot reach the LLM server at {url}: {detail}")]
    Unreachable { url: String, detail: String },
    #[error("model {model:?} is not served at {url}; it has: {available}")]
    MissingModel {
        model: String,
        url: String,
        available: String,
    },
    #[error("LLM server {url} answered HTTP {status}: {body}")]
    Status {
        url: String,
        status: u16,
        body: String,
    },
    #[error("LLM server {url} timed out after {after:?}")]
    Timeout { url: String, after: Duration },
    #[error("unexpected answer from {url}: {detail}")]
    Malformed { url: String, detail: String },
}

pub type Result<T> = std::result::Result<T, LlmError>;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    Ollama,
    OpenAi,
}

/// `ollama:MODEL[@URL]` or `openai:MODEL@URL`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LlmSpec {
    pub backend: Backend,
    pub model: String,
    pub url: String,
}

impl FromStr for LlmSpec {
    type Err = LlmError;

    fn from_str(s: &str) -> Result<Self> {
        let bad = |detail: &str| LlmError::Spec {
            spec: s.to_owned(),
            detail: detail.to_owned(),
        };
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| bad("expected ollama:MODEL[@URL] or openai:MODEL@URL"))?;
        // Model names may contain ':' (qwen3:14b); the URL follows the last '@'.
        let (model, url) = match rest.rsplit_once('@') {
            Some((m, u)) => (m, Some(u)),
            None => (rest, None),
        };
        if model.is_empty() {
            return Err(bad("the model name is empty"));
        }
        let backend = match kind {
            "ollama" => Backend::Ollama,
            "openai" => Backend::OpenAi,
            other => {
                return Err(bad(&format!(
                    "unknown backend {other:?} (ollama or openai)"
                )))
            }
        };
        let url = match (backend, url) {
            (_, Some(u)) if u.starts_with("http://") || u.starts_with("https://") => {
                u.trim_end_matches('/').to_owned()
            }
            (_, Some(u)) => {
                return Err(bad(&format!(
                    "URL {u:?} must start with http:// or https://"
                )))
            }
            (Backend::Ollama, None) => "http://127.0.0.1:11434".to_owned(),
            (Backend::OpenAi, None) => return Err(bad("openai needs a URL: openai:MODEL@URL")),
        };
        Ok(LlmSpec {
            backend,
            model: model.to_owned(),
            url,
        })
    }
}

/// Decoding settings: deterministic by default.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Decoding {
    pub temperature: f64,
    pub seed: u64,
    pub max_tokens: u32,
}

impl Default for Decoding {
    fn default() -> Self {
        Decoding {
            temperature: 0.0,
            seed: 42,
            max_tokens: 8,
        }
    }
}

/// One answer with its latency.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub text: String,
    pub latency: Duration,
}

pub struct LlmClient {
    pub spec: LlmSpec,
    pub decoding: Decoding,
    http: reqwest::blocking::Client,
    timeout: Duration,
    api_key: Option<String>,
}

fn truncate(s: &str) -> String {
    let t: String = s.chars().take(300).collect();
    if s.chars().count() > 300 {
        format!("{t}...")
    } else {
        t
    }
}

impl LlmClient {
    /// Connects and checks the model is there (Ollama `/api/tags`, OpenAI `/v1/models`).
    pub fn connect(spec: LlmSpec, decoding: Decoding, timeout: Duration) -> Result<Self> {
        let http = reqwest::blocking::Client::builder()
            .timeout(timeout)
            .connect_timeout(timeout.min(Duration::from_secs(10)))
            .build()
            .map_err(|e| LlmError::Unreachable {
                url: spec.url.clone(),
                detail: e.to_string(),
            })?;
        let c = LlmClient {
            api_key: std::env::var(API_KEY_ENV).ok().filter(|k| !k.is_empty()),
            spec,
            decoding,
            http,
            timeout,
        };
        let available = c.models()?;
        if !available
            .iter()
            .any(|m| *m == c.spec.model || m.starts_with(&format!("{}:", c.spec.model)))
        {
            return Err(LlmError::MissingModel {
                model: c.spec.model.clone(),
                url: c.spec.url.clone(),
                available: if available.is_empty() {
                    "no models".into()
                } else {
                    available.join(", ")
                },
            });
        }
        Ok(c)
    }

    fn send(&self, req: reqwest::blocking::RequestBuilder) -> Result<Value> {
        let req = match &self.api_key {
            Some(k) => req.bearer_auth(k),
            None => req,
        };
        let resp = req.send().map_err(|e| {
            if e.is_timeout() {
                LlmError::Timeout {
                    url: self.spec.url.clone(),
                    after: self.timeout,
                }
            } else {
                LlmError::Unreachable {
                    url: self.spec.url.clone(),
                    detail: e.to_string(),
                }
            }
        })?;
        let status = resp.status();
        let bytes = resp.bytes().map_err(|e| LlmError::Malformed {
            url: self.spec.url.clone(),
            detail: format!("reading the body: {e}"),
        })?;
        if bytes.len() > MAX_BODY_BYTES {
            return Err(LlmError::Malformed {
                url: self.spec.url.clone(),
                detail: format!("a {}-byte body", bytes.len()),
            });
        }
        let text = String::from_utf8_lossy(&bytes);
        if !status.is_success() {
            return Err(LlmError::Status {
                url: self.spec.url.clone(),
                status: status.as_u16(),
                body: truncate(&text),
            });
        }
        serde_json::from_str(&text).map_err(|e| LlmError::Malformed {
            url: self.spec.url.clone(),
            detail: format!("not JSON ({e}): {}", truncate(&text)),
        })
    }

    fn malformed(&self, detail: impl Into<String>) -> LlmError {
        LlmError::Malformed {
            url: self.spec.url.clone(),
            detail: detail.into(),
        }
    }

    /// The models the server offers.
    pub fn models(&self) -> Result<Vec<String>> {
        let (path, list_key, name_key) = match self.spec.backend {
            Backend::Ollama => ("/api/tags", "models", "name"),
            Backend::OpenAi => ("/v1/models", "data", "id"),
        };
        let v = self.send(self.http.get(format!("{}{path}", self.spec.url)))?;
        let list = v
            .get(list_key)
            .and_then(Value::as_array)
            .ok_or_else(|| self.malformed(format!("{path} has no {list_key:?} list")))?;
        Ok(list
            .iter()
            .filter_map(|m| m.get(name_key).and_then(Value::as_str).map(str::to_owned))
            .collect())
    }

    /// The model's text answer to `prompt`; qwen3-style thinking is switched off.
    pub fn complete(&self, prompt: &str) -> Result<Answer> {
        let d = &self.decoding;
        let t = Instant::now();
        let text = match self.spec.backend {
            Backend::Ollama => {
                let body = json!({
                    "model": self.spec.model,
                    "prompt": prompt,
                    "stream": false,
                    "think": false,
                    "options": {
                        "temperature": d.temperature,
                        "seed": d.seed,
                        "num_predict": d.max_tokens,
                    },
                });
                let v = self.send(
                    self.http
                        .post(format!("{}/api/generate", self.spec.url))
                        .json(&body),
                )?;
                v.get("response")
                    .and_then(Value::as_str)
                    .ok_or_else(|| self.malformed("/api/generate has no \"response\" text"))?
                    .to_owned()
            }
            Backend::OpenAi => {
                let v = self.chat(prompt, d.max_tokens, None)?;
                v.pointer("/choices/0/message/content")
                    .and_then(Value::as_str)
                    .ok_or_else(|| self.malformed("no choices[0].message.content"))?
                    .to_owned()
            }
        };
        Ok(Answer {
            text,
            latency: t.elapsed(),
        })
    }

    fn chat(&self, prompt: &str, max_tokens: u32, top_logprobs: Option<u32>) -> Result<Value> {
        let d = &self.decoding;
        let mut body = json!({
            "model": self.spec.model,
            "messages": [{"role": "user", "content": prompt}],
            "temperature": d.temperature,
            "seed": d.seed,
            "max_tokens": max_tokens,
            "stream": false,
        });
        if let Some(n) = top_logprobs {
            body["logprobs"] = json!(true);
            body["top_logprobs"] = json!(n);
        }
        self.send(
            self.http
                .post(format!("{}/v1/chat/completions", self.spec.url))
                .json(&body),
        )
    }

    /// Probabilities of the single-token answers `choices` ("0".."4") for the first generated
    /// token, renormalised over them (OpenAI-compatible servers with logprobs).
    pub fn first_token_distribution(
        &self,
        prompt: &str,
        choices: &[&str],
    ) -> Result<(Vec<f64>, Duration)> {
        if self.spec.backend != Backend::OpenAi {
            return Err(self.malformed("logprobs mode needs an openai: backend"));
        }
        let t = Instant::now();
        // Small models put many other tokens first; ask for enough alternatives.
        let v = self.chat(prompt, 1, Some(100))?;
        let top = v
            .pointer("/choices/0/logprobs/content/0/top_logprobs")
            .and_then(Value::as_array)
            .ok_or_else(|| self.malformed("no choices[0].logprobs.content[0].top_logprobs"))?;
        let mut p = vec![0.0; choices.len()];
        for entry in top {
            let (Some(tok), Some(lp)) = (
                entry.get("token").and_then(Value::as_str),
                entry.get("logprob").and_then(Value::as_f64),
            ) else {
                continue;
            };
            if let Some(k) = choices.iter().position(|c| *c == tok.trim()) {
                if lp.is_finite() {
                    p[k] += lp.exp();
                }
            }
        }
        let sum: f64 = p.iter().sum();
        if sum <= 0.0 {
            return Err(self.malformed(format!(
                "none of {choices:?} among the top {} first tokens",
                top.len()
            )));
        }
        Ok((p.into_iter().map(|x| x / sum).collect(), t.elapsed()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs() {
        let s: LlmSpec = "ollama:qwen3:14b".parse().unwrap();
        assert_eq!(s.backend, Backend::Ollama);
        assert_eq!(s.model, "qwen3:14b");
        assert_eq!(s.url, "http://127.0.0.1:11434");
        let s: LlmSpec = "ollama:gemma3:12b@http://10.0.0.5:11434/".parse().unwrap();
        assert_eq!(
            (s.model.as_str(), s.url.as_str()),
            ("gemma3:12b", "http://10.0.0.5:11434")
        );
        let s: LlmSpec = "openai:smol@http://127.0.0.1:8080".parse().unwrap();
        assert_eq!(s.backend, Backend::OpenAi);
        for bad in [
            "qwen3",
            "openai:smol",
            "claude:x@http://a",
            "ollama:@http://a",
            "openai:m@ftp://x",
        ] {
            let e = bad.parse::<LlmSpec>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
