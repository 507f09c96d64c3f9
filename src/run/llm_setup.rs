//! The LLM a run talks to: its client with retries and timeout, its answer cache, and the
//! settings by name that a shaped resume must repeat.

use serde::Serialize;

use super::{Result, RunError, RunSpec};

/// The shaping LLM's settings that a resume must repeat, by name: what scores the
/// transitions (model, URL, reading mode, decoding, constraint). The prompt is compared by
/// its content (`shaping_prompt_sha256` among the training settings), not by its path.
pub(super) fn llm_settings(spec: &RunSpec) -> std::collections::BTreeMap<String, String> {
    let (backend, model, url) = spec.llm.as_ref().map_or_else(
        || (String::new(), String::new(), String::new()),
        |l| (by_name(&l.backend), l.model.clone(), l.url.clone()),
    );
    let d = &spec.llm_decoding;
    let decoding = if d.sampled {
        "sampled".to_owned()
    } else {
        format!(
            "deterministic (temperature {}, seed {})",
            d.temperature, d.seed
        )
    };
    [
        ("backend", backend),
        ("model", model),
        ("url", url),
        ("mode", by_name(&spec.llm_mode)),
        ("constraint", by_name(&d.constraint)),
        (
            "decoding",
            format!("{decoding}, max_tokens {}", d.max_tokens),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect()
}

/// A value's serialised name (`logprobs`, `json_schema`), for settings compared by name.
pub(super) fn by_name<T: Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => String::new(),
    }
}

/// The LLM client with its cache (`--llm-cache`, default `<out>/llm-cache.sqlite`).
pub(super) fn cached_llm(spec: &RunSpec) -> Result<crate::llm::cached::CachedLlm> {
    let path = spec
        .llm_cache
        .clone()
        .unwrap_or_else(|| spec.out.join("llm-cache.sqlite"));
    if spec.llm_cache_only {
        if spec.llm_decoding.sampled {
            return Err(RunError::Usage(
                "--llm-cache-only with --llm-decoding sampled: sampled answers are fresh draws, \
                 never read back from the cache, so there is nothing to replay"
                    .into(),
            ));
        }
        if !path.is_file() {
            return Err(RunError::Usage(format!(
                "--llm-cache-only: no answer cache at {} (pass the cached run's --llm-cache)",
                path.display()
            )));
        }
    }
    let cache =
        crate::llm::cache::AnswerCache::open(&path).map_err(|e| RunError::Usage(e.to_string()))?;
    let llm = crate::llm::cached::CachedLlm::new(llm_client(spec)?, Some(cache));
    Ok(if spec.llm_cache_only {
        llm.cache_only()
    } else {
        llm
    })
}

pub(super) fn llm_client(spec: &RunSpec) -> Result<crate::llm::client::LlmClient> {
    let llm = spec.llm.clone().ok_or_else(|| {
        RunError::Usage(format!(
            "the {} agent needs --llm ollama:MODEL[@URL] or openai:MODEL@URL",
            spec.agent.name()
        ))
    })?;
    let (decoding, timeout) = (
        spec.llm_decoding.clone(),
        std::time::Duration::from_secs_f64(spec.llm_timeout_s),
    );
    // A replay from the cache needs no server: its client never sends.
    let mut c = if spec.llm_cache_only {
        crate::llm::client::LlmClient::offline(llm, decoding, timeout)?
    } else {
        crate::llm::client::LlmClient::connect(llm, decoding, timeout)?
    };
    c.retry.retries = spec.llm_retries;
    Ok(c)
}
