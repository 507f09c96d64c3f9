//! HTTP clients for LLM servers (reqwest, blocking): Ollama's `/api/generate` and
//! OpenAI-compatible `/v1/chat/completions` (llama.cpp server, vLLM, LM Studio, hosted APIs).
//! Everything a server sends is untrusted: malformed JSON, missing fields and huge bodies are
//! errors, never panics, and a body is refused as soon as it is known to be too large. The API
//! key goes only where it cannot be read on the way: https, or this machine.

use std::io::Read;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

/// The environment variable holding the API key for `openai:` backends (never a flag, so it
/// stays out of shell history and result files).
pub const API_KEY_ENV: &str = "SUMO_LLM_RL_API_KEY";
/// Where set, the host the API key is for: it goes to no other (a sweep over several hosts
/// sends a hosted API's key to that API only).
pub const API_KEY_HOST_ENV: &str = "SUMO_LLM_RL_API_KEY_HOST";
/// Responses larger than this are refused.
pub const MAX_BODY_BYTES: u64 = 4 << 20;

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
    #[error(
        "refusing to send the API key (${env}) to {url}: it is neither https nor a loopback \
         host, so the key would cross the network readable; use an https URL, unset ${env}, \
         or pass --llm-allow-insecure-key",
        env = API_KEY_ENV
    )]
    InsecureKey { url: String },
    #[error(
        "refusing to send the API key (${env}) through the proxy {proxy} to {url}: the proxy is \
         neither https nor on this machine and the URL is plain http, so the proxy would read the \
         key; use an https URL, a loopback proxy, or pass --llm-allow-insecure-key",
        env = API_KEY_ENV
    )]
    InsecureProxy { url: String, proxy: String },
    #[error(
        "LLM server {url} redirected (HTTP {status}) to {location}; with the API key set no \
         redirect is followed, so the key goes nowhere the URL did not name: give that URL to --llm"
    )]
    Redirected {
        url: String,
        status: u16,
        location: String,
    },
    #[error("--llm-proxy {proxy:?}: {detail}")]
    Proxy { proxy: String, detail: String },
    #[error("the request to {url} was cancelled: the run is stopping")]
    Cancelled { url: String },
    #[error("${env}: {detail}", env = API_KEY_ENV)]
    BadKey { detail: String },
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
    /// Send the API key over plain http to a host that is not this machine
    /// (`--llm-allow-insecure-key`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub allow_insecure_key: bool,
    /// The one proxy requests go through (`--llm-proxy`). Without it, a request that carries
    /// the API key goes through no proxy: `HTTP_PROXY` and `ALL_PROXY` are the environment's,
    /// not the user's choice for this run. Not written to results (it may hold credentials, and
    /// does not change an answer).
    #[serde(skip)]
    pub proxy: Option<String>,
}

impl LlmSpec {
    /// Whether the API key may go to this spec's URL: https, a loopback host, or the user
    /// said so.
    pub fn key_allowed(&self) -> bool {
        self.allow_insecure_key || url_keeps_secrets(&self.url)
    }

    /// Whether the key may go through this spec's proxy: an https target is tunnelled through
    /// it (the proxy sees only ciphertext); a plain http one is read by the proxy, so the proxy
    /// must be https or this machine.
    pub fn proxy_allowed(&self, proxy: &str) -> bool {
        self.allow_insecure_key || self.url.starts_with("https://") || url_keeps_secrets(proxy)
    }
}

/// https, or a host that is this machine (`localhost`, 127.0.0.0/8, `::1`).
pub fn url_keeps_secrets(url: &str) -> bool {
    let Ok(u) = reqwest::Url::parse(url) else {
        return false;
    };
    if u.scheme() == "https" {
        return true;
    }
    match u.host_str() {
        Some(h) if h.eq_ignore_ascii_case("localhost") => true,
        Some(h) => h
            .trim_start_matches('[')
            .trim_end_matches(']')
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback()),
        None => false,
    }
}

impl FromStr for LlmSpec {
    type Err = LlmError;

    fn from_str(s: &str) -> Result<Self> {
        let bad = |detail: &str| LlmError::Spec {
            spec: redact_userinfo(s),
            detail: detail.to_owned(),
        };
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| bad("expected ollama:MODEL[@URL] or openai:MODEL@URL"))?;
        let (model, url) = split_model_url(rest);
        if url.is_some_and(url_has_userinfo) {
            return Err(LlmError::Spec {
                spec: redact_userinfo(s),
                detail: format!(
                    "credentials in the URL are not sent (they would be written to results and \
                     logs); give the key in ${API_KEY_ENV}"
                ),
            });
        }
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
            allow_insecure_key: false,
            proxy: None,
        })
    }
}

/// `MODEL@URL` split: model names may contain ':' (qwen3:14b) and '@', so the URL starts at
/// the first '@' followed by a scheme, else at the last '@'.
fn split_model_url(rest: &str) -> (&str, Option<&str>) {
    let at_scheme = ["@http://", "@https://"]
        .iter()
        .filter_map(|p| rest.find(p))
        .min();
    match at_scheme
        .map(|i| (&rest[..i], &rest[i + 1..]))
        .or_else(|| rest.rsplit_once('@'))
    {
        Some((m, u)) => (m, Some(u)),
        None => (rest, None),
    }
}

/// Whether `url` carries `user[:password]@` before its host.
fn url_has_userinfo(url: &str) -> bool {
    let after = url.split_once("://").map_or(url, |(_, a)| a);
    let authority = after.split(['/', '?', '#']).next().unwrap_or("");
    authority.contains('@')
}

/// `text` with every URL's `user:password@` replaced by `***@`, for errors and logs.
pub fn redact_userinfo(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find("://") {
        let (head, tail) = rest.split_at(i + 3);
        out.push_str(head);
        let end = tail.find(['/', '?', '#', ' ']).unwrap_or(tail.len());
        match tail[..end].rfind('@') {
            Some(at) => {
                out.push_str("***");
                out.push_str(&tail[at..end]);
            }
            None => out.push_str(&tail[..end]),
        }
        rest = &tail[end..];
    }
    out.push_str(rest);
    out
}

/// The API key as given, without the whitespace around it (a key file's trailing newline);
/// a key with whitespace or control characters inside is refused without being echoed.
pub fn clean_key(raw: &str) -> Result<Option<String>> {
    let key = raw.trim();
    if key.is_empty() {
        return Ok(None);
    }
    if key.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(LlmError::BadKey {
            detail: format!(
                "the key ({} characters) has whitespace or control characters inside; an HTTP \
                 header cannot carry them",
                key.chars().count()
            ),
        });
    }
    Ok(Some(key.to_owned()))
}

/// Whether the API key is for this spec: an `openai:` backend (Ollama takes no key), on the
/// host `scope` names where one does.
pub fn key_is_for(spec: &LlmSpec, scope: Option<&str>) -> bool {
    let host = reqwest::Url::parse(&spec.url)
        .ok()
        .and_then(|u| u.host_str().map(str::to_owned));
    spec.backend == Backend::OpenAi
        && scope.is_none_or(|h| host.is_some_and(|x| x.eq_ignore_ascii_case(h.trim())))
}

/// How the server is made to produce a valid answer, where it can.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Constraint {
    /// Free text, parsed afterwards (the paper's).
    #[default]
    None,
    /// A JSON schema for an integer in the answer's range: `response_format` on
    /// OpenAI-compatible servers, `format` on Ollama.
    JsonSchema,
    /// A GBNF grammar (llama.cpp's server only, `openai:` backend).
    Grammar,
}

/// The answers a prompt allows: the integers `0..=max` (4 for actions, 10 for scores).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AnswerSet {
    pub max: u32,
}

impl AnswerSet {
    pub const ACTION: AnswerSet = AnswerSet { max: 4 };
    pub const SCORE: AnswerSet = AnswerSet { max: 10 };

    /// GBNF for one of the answers ("10" is the only two-digit one we need).
    pub fn grammar(self) -> String {
        if self.max <= 9 {
            format!("root ::= [0-{}]", self.max)
        } else {
            let tens: Vec<String> = (10..=self.max).map(|n| format!("\"{n}\"")).collect();
            format!("root ::= [0-9] | {}", tens.join(" | "))
        }
    }

    pub fn json_schema(self) -> Value {
        json!({"type": "integer", "minimum": 0, "maximum": self.max})
    }
}

/// Decoding settings: deterministic by default.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Decoding {
    pub temperature: f64,
    pub seed: u64,
    /// The authors' decoding (`--llm-decoding sampled`): no temperature and no seed sent, so
    /// the model's own sampling defaults draw a fresh answer per call, and the cache is not
    /// read. Left out of the serialised form when false, so deterministic cache keys stay.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sampled: bool,
    /// Tokens an answer may have; 0 for no cap (the paper's, `--llm-mode paper`).
    pub max_tokens: u32,
    pub constraint: Constraint,
}

impl Decoding {
    /// The sampling fields of a request: temperature and seed, or none at all (sampled).
    fn sampling_options(&self) -> Value {
        if self.sampled {
            json!({})
        } else {
            json!({"temperature": self.temperature, "seed": self.seed})
        }
    }
}

impl Default for Decoding {
    fn default() -> Self {
        Decoding {
            temperature: 0.0,
            seed: 42,
            sampled: false,
            max_tokens: 8,
            constraint: Constraint::None,
        }
    }
}

/// Retries of one request after a connection error, a timeout, HTTP 429 or 5xx, with
/// exponential backoff (`backoff`, doubling, at most 30 s between tries).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Retry {
    pub retries: u32,
    pub backoff: Duration,
}

impl Default for Retry {
    fn default() -> Self {
        Retry {
            retries: 3,
            backoff: Duration::from_millis(500),
        }
    }
}

impl LlmError {
    /// Whether trying again may help (the server was down, slow or overloaded), as opposed to
    /// an answer that will not change (a 4xx, a malformed body).
    pub fn is_transient(&self) -> bool {
        match self {
            LlmError::Unreachable { .. } | LlmError::Timeout { .. } => true,
            LlmError::Status { status, .. } => *status == 429 || *status >= 500,
            LlmError::Spec { .. }
            | LlmError::InsecureProxy { .. }
            | LlmError::Redirected { .. }
            | LlmError::Proxy { .. }
            | LlmError::MissingModel { .. }
            | LlmError::Malformed { .. }
            | LlmError::InsecureKey { .. }
            | LlmError::BadKey { .. }
            | LlmError::Cancelled { .. } => false,
        }
    }
}

/// One answer with its latency (all attempts included) and the number of retries it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer<T = String> {
    pub value: T,
    pub latency: Duration,
    pub retries: u32,
}

/// The HTTP client: the proxy the user named, or none at all when the key is sent; with the
/// key, no redirect is followed (reqwest's default keeps `Authorization` on an https -> http
/// redirect to the same host), and a 3xx becomes [`LlmError::Redirected`].
fn http_client(
    spec: &LlmSpec,
    timeout: Duration,
    with_key: bool,
) -> Result<reqwest::blocking::Client> {
    use reqwest::redirect::Policy;
    let mut b = reqwest::blocking::Client::builder()
        .timeout(timeout)
        .connect_timeout(timeout.min(Duration::from_secs(10)))
        .redirect(if with_key {
            Policy::none()
        } else {
            Policy::limited(5)
        });
    match (&spec.proxy, with_key) {
        (Some(p), _) => {
            if with_key && !spec.proxy_allowed(p) {
                return Err(LlmError::InsecureProxy {
                    url: spec.url.clone(),
                    proxy: p.clone(),
                });
            }
            // An explicit proxy replaces the environment's (reqwest's documented behaviour).
            let proxy = reqwest::Proxy::all(p).map_err(|e| LlmError::Proxy {
                proxy: p.clone(),
                detail: format!("{e}; expected http://HOST:PORT or https://HOST:PORT"),
            })?;
            b = b.proxy(proxy);
        }
        (None, true) => b = b.no_proxy(),
        (None, false) => {}
    }
    b.build().map_err(|e| LlmError::Unreachable {
        url: spec.url.clone(),
        detail: e.to_string(),
    })
}

/// A client for one model on one server. Cheap to clone: clones share the connection pool,
/// so concurrent scorers each hold one.
#[derive(Clone)]
pub struct LlmClient {
    pub spec: LlmSpec,
    pub decoding: Decoding,
    pub retry: Retry,
    http: reqwest::blocking::Client,
    timeout: Duration,
    api_key: Option<String>,
    /// Set when the run stops: no retry starts and backoff waits end early.
    cancel: Option<Arc<AtomicBool>>,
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
    /// Connects and checks the model is there (Ollama `/api/tags`, OpenAI `/v1/models`), with
    /// the API key of `$SUMO_LLM_RL_API_KEY` if it is set.
    /// The key goes only where [`key_is_for`] says, `$SUMO_LLM_RL_API_KEY_HOST` scoping it.
    pub fn connect(spec: LlmSpec, decoding: Decoding, timeout: Duration) -> Result<Self> {
        let key = match std::env::var(API_KEY_ENV) {
            Ok(k) => clean_key(&k)?,
            Err(_) => None,
        };
        let scope = std::env::var(API_KEY_HOST_ENV)
            .ok()
            .filter(|h| !h.trim().is_empty());
        let key = key.filter(|_| key_is_for(&spec, scope.as_deref()));
        Self::connect_with_key(spec, decoding, timeout, key)
    }

    /// [`LlmClient::connect`] with this API key. A key for a URL that would carry it in clear
    /// over the network is refused before anything is sent, unless the spec allows it.
    pub fn connect_with_key(
        spec: LlmSpec,
        decoding: Decoding,
        timeout: Duration,
        api_key: Option<String>,
    ) -> Result<Self> {
        // Ollama's API takes no key: one set for a hosted API must not reach an Ollama host.
        let api_key = api_key.filter(|_| key_is_for(&spec, None));
        if api_key.is_some() && !spec.key_allowed() {
            return Err(LlmError::InsecureKey { url: spec.url });
        }
        if spec.backend == Backend::Ollama && decoding.constraint == Constraint::Grammar {
            return Err(LlmError::Spec {
                spec: format!("ollama:{}@{}", spec.model, spec.url),
                detail: "Ollama takes no GBNF grammar; use --llm-constraint json-schema".into(),
            });
        }
        let c = Self::build(spec, decoding, timeout, api_key)?;
        c.check_model()?;
        Ok(c)
    }

    /// A client that never contacts its server (`--llm-cache-only`: every answer comes from
    /// the cache, whose keys name this spec and decoding); nothing is sent, so no key is held.
    pub fn offline(spec: LlmSpec, decoding: Decoding, timeout: Duration) -> Result<Self> {
        Self::build(spec, decoding, timeout, None)
    }

    fn build(
        spec: LlmSpec,
        decoding: Decoding,
        timeout: Duration,
        api_key: Option<String>,
    ) -> Result<Self> {
        let http = http_client(&spec, timeout, api_key.is_some())?;
        Ok(LlmClient {
            api_key,
            cancel: None,
            spec,
            decoding,
            retry: Retry::default(),
            http,
            timeout,
        })
    }

    /// Checks the model is among those the server serves.
    fn check_model(&self) -> Result<()> {
        let c = self;
        let available = c.models()?;
        // Ollama tags ("qwen3" serves "qwen3:latest"); llama.cpp names models by file path.
        let served = |m: &String| {
            *m == c.spec.model
                || m.starts_with(&format!("{}:", c.spec.model))
                || std::path::Path::new(m)
                    .file_name()
                    .is_some_and(|f| f.to_string_lossy() == c.spec.model)
        };
        if !available.iter().any(served) {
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
        Ok(())
    }

    /// This client, giving up between tries once `flag` is set.
    pub fn with_cancel(mut self, flag: Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
    }

    /// Sleeps `d`, or less if the client is cancelled meanwhile.
    fn backoff(&self, d: Duration) {
        let end = Instant::now() + d;
        while !self.cancelled() {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return;
            }
            std::thread::sleep(left.min(Duration::from_millis(50)));
        }
    }

    /// The body, refused on a Content-Length over the cap and cut off once more than the
    /// cap has arrived: a server that streams forever costs one cap of memory, not all of it.
    fn body(&self, resp: reqwest::blocking::Response, started: Instant) -> Result<Vec<u8>> {
        let too_big = |what: String| LlmError::Malformed {
            url: self.spec.url.clone(),
            detail: format!("{what}; answers over {MAX_BODY_BYTES} bytes are refused"),
        };
        if let Some(n) = resp.content_length().filter(|&n| n > MAX_BODY_BYTES) {
            return Err(too_big(format!("the server announces a {n}-byte body")));
        }
        let mut bytes = Vec::new();
        let mut body = resp.take(MAX_BODY_BYTES + 1);
        let mut chunk = [0u8; 16 << 10];
        loop {
            // A body that trickles in forever on an open socket would pass every per-read
            // timeout; the whole request gets `timeout`.
            if started.elapsed() > self.timeout {
                return Err(LlmError::Timeout {
                    url: self.spec.url.clone(),
                    after: self.timeout,
                });
            }
            match body.read(&mut chunk) {
                Ok(0) => break,
                Ok(n) => bytes.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                // A body cut short is a connection problem (worth a retry), not a bad answer.
                Err(e) => {
                    return Err(LlmError::Unreachable {
                        url: self.spec.url.clone(),
                        detail: format!("the connection broke while reading the answer: {e}"),
                    })
                }
            }
        }
        if bytes.len() as u64 > MAX_BODY_BYTES {
            return Err(too_big(format!(
                "the body goes on past {MAX_BODY_BYTES} bytes (reading stopped there)"
            )));
        }
        Ok(bytes)
    }

    fn send(&self, req: reqwest::blocking::RequestBuilder) -> Result<Value> {
        let req = match &self.api_key {
            Some(k) => req.bearer_auth(k),
            None => req,
        };
        let started = Instant::now();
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
        if status.is_redirection() {
            let location = resp
                .headers()
                .get(reqwest::header::LOCATION)
                .map_or("no Location header".into(), |l| {
                    self.redact(&String::from_utf8_lossy(l.as_bytes()))
                });
            return Err(LlmError::Redirected {
                url: self.spec.url.clone(),
                status: status.as_u16(),
                location: truncate(&location),
            });
        }
        let bytes = self.body(resp, started)?;
        // Servers echo a rejected key back ("invalid key sk-..."); it must not reach an error,
        // a log or a file.
        let text = self.redact(&String::from_utf8_lossy(&bytes));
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

    /// `s` with the API key replaced by its name.
    fn redact(&self, s: &str) -> String {
        match &self.api_key {
            Some(k) if s.contains(k.as_str()) => s.replace(k.as_str(), &format!("${API_KEY_ENV}")),
            _ => s.to_owned(),
        }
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

    /// Runs `f` until it succeeds, fails for good, or the retries are spent.
    fn retrying<T>(&self, mut f: impl FnMut() -> Result<T>) -> Result<Answer<T>> {
        let t = Instant::now();
        let mut retries = 0;
        loop {
            match f() {
                Ok(value) => {
                    return Ok(Answer {
                        value,
                        latency: t.elapsed(),
                        retries,
                    })
                }
                Err(e) if e.is_transient() && retries < self.retry.retries => {
                    let wait = self
                        .retry
                        .backoff
                        .saturating_mul(1 << retries.min(16))
                        .min(Duration::from_secs(30));
                    tracing::warn!(error = %e, retry = retries + 1, ?wait, "LLM request failed; retrying");
                    self.backoff(wait);
                    if self.cancelled() {
                        return Err(LlmError::Cancelled {
                            url: self.spec.url.clone(),
                        });
                    }
                    retries += 1;
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// The model's text answer to `prompt`, constrained to `answers` if the decoding says so;
    /// qwen3-style thinking is switched off.
    pub fn complete(&self, prompt: &str, answers: AnswerSet) -> Result<Answer> {
        self.retrying(|| self.complete_once(prompt, answers))
    }

    fn complete_once(&self, prompt: &str, answers: AnswerSet) -> Result<String> {
        let d = &self.decoding;
        Ok(match self.spec.backend {
            Backend::Ollama => {
                let mut body = json!({
                    "model": self.spec.model,
                    "prompt": prompt,
                    "stream": false,
                    "think": false,
                    "options": d.sampling_options(),
                });
                // 0: no cap, as the authors called Ollama.
                if d.max_tokens > 0 {
                    body["options"]["num_predict"] = json!(d.max_tokens);
                }
                if d.constraint == Constraint::JsonSchema {
                    body["format"] = answers.json_schema();
                }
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
                let v = self.chat(prompt, None, d.max_tokens, None, answers)?;
                v.pointer("/choices/0/message/content")
                    .and_then(Value::as_str)
                    .ok_or_else(|| self.malformed("no choices[0].message.content"))?
                    .to_owned()
            }
        })
    }

    fn chat(
        &self,
        prompt: &str,
        prefill: Option<&str>,
        max_tokens: u32,
        top_logprobs: Option<u32>,
        answers: AnswerSet,
    ) -> Result<Value> {
        let d = &self.decoding;
        let mut messages = vec![json!({"role": "user", "content": prompt})];
        if let Some(p) = prefill {
            // llama.cpp and vLLM continue a final assistant message instead of answering anew.
            messages.push(json!({"role": "assistant", "content": p}));
        }
        let mut body = json!({
            "model": self.spec.model,
            "messages": messages,
            "stream": false,
        });
        if let (Value::Object(b), Value::Object(o)) = (&mut body, d.sampling_options()) {
            b.extend(o);
        }
        if max_tokens > 0 {
            body["max_tokens"] = json!(max_tokens);
        }
        if let Some(n) = top_logprobs {
            body["logprobs"] = json!(true);
            body["top_logprobs"] = json!(n);
        }
        // A constraint would forbid the continuation a prefill asks about; logprobs are the
        // raw distribution either way.
        if prefill.is_none() {
            match d.constraint {
                Constraint::None => {}
                Constraint::Grammar => body["grammar"] = json!(answers.grammar()),
                Constraint::JsonSchema => {
                    body["response_format"] = json!({
                        "type": "json_schema",
                        "json_schema": {"name": "answer", "schema": answers.json_schema()},
                    });
                }
            }
        }
        self.send(
            self.http
                .post(format!("{}/v1/chat/completions", self.spec.url))
                .json(&body),
        )
    }

    /// The first generated token's alternatives, `(token, logprob)`, most likely first.
    fn first_tokens(
        &self,
        prompt: &str,
        prefill: Option<&str>,
        answers: AnswerSet,
    ) -> Result<Vec<(String, f64)>> {
        if self.spec.backend != Backend::OpenAi {
            return Err(self.malformed("logprobs mode needs an openai: backend"));
        }
        // Small models put many other tokens first; ask for enough alternatives.
        let v = self.chat(prompt, prefill, 1, Some(100), answers)?;
        let top = v
            .pointer("/choices/0/logprobs/content/0/top_logprobs")
            .and_then(Value::as_array)
            .ok_or_else(|| self.malformed("no choices[0].logprobs.content[0].top_logprobs"))?;
        Ok(top
            .iter()
            .filter_map(|e| {
                let tok = e.get("token").and_then(Value::as_str)?;
                let lp = e.get("logprob").and_then(Value::as_f64)?;
                lp.is_finite().then(|| (tok.to_owned(), lp))
            })
            .collect())
    }

    /// The probability of each answer `0..=answers.max`, renormalised over the answers.
    ///
    /// Digits are single tokens, so one request gives every one-digit answer. A "1" may be
    /// the start of "10": a second request continues an assistant message "1" and splits the
    /// "1" mass by the odds of "0" against anything that ends the number (other digits would
    /// make 11..19, which are not answers, and are left out).
    pub fn distribution(&self, prompt: &str, answers: AnswerSet) -> Result<Answer<Vec<f64>>> {
        self.retrying(|| self.distribution_once(prompt, answers))
    }

    fn distribution_once(&self, prompt: &str, answers: AnswerSet) -> Result<Vec<f64>> {
        let digits = answers.max.min(9) as usize;
        let top = self.first_tokens(prompt, None, answers)?;
        let mut p = vec![0.0; answers.max as usize + 1];
        for (tok, lp) in &top {
            if let [d @ b'0'..=b'9'] = tok.trim().as_bytes() {
                let d = usize::from(d - b'0');
                if d <= digits {
                    p[d] += lp.exp();
                }
            }
        }
        let sum: f64 = p.iter().sum();
        if sum <= 0.0 {
            return Err(self.malformed(format!(
                "none of the answers 0..{} among the top {} first tokens",
                answers.max,
                top.len()
            )));
        }
        for x in &mut p {
            *x /= sum;
        }
        // Only 10 is a two-digit answer we use; it is worth a request only when "1" matters.
        if answers.max >= 10 && p[1] > 1e-4 {
            let next = self.first_tokens(prompt, Some("1"), answers)?;
            let (mut zero, mut end) = (0.0, 0.0);
            for (tok, lp) in &next {
                match tok.as_str() {
                    "0" => zero += lp.exp(),
                    t if t.starts_with(|c: char| c.is_ascii_digit()) => {}
                    _ => end += lp.exp(),
                }
            }
            if zero + end > 0.0 {
                let q = zero / (zero + end);
                p[10] = p[1] * q;
                p[1] *= 1.0 - q;
            }
        }
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_goes_to_the_backend_and_host_it_is_for_and_is_trimmed_not_echoed() {
        let spec = |s: &str| s.parse::<LlmSpec>().unwrap();
        assert!(!key_is_for(&spec("ollama:m@https://api.example.com"), None));
        assert!(key_is_for(&spec("openai:m@https://api.example.com"), None));
        let scoped = Some("api.example.com");
        assert!(key_is_for(
            &spec("openai:m@https://API.example.com/v1"),
            scoped
        ));
        assert!(!key_is_for(&spec("openai:m@http://10.0.0.7:8080"), scoped));
        assert_eq!(clean_key("sekrit\n").unwrap().as_deref(), Some("sekrit"));
        assert_eq!(clean_key(" \n").unwrap(), None);
        let e = clean_key("sek rit").unwrap_err().to_string();
        assert!(e.contains("whitespace") && !e.contains("sek"), "{e}");
    }

    #[test]
    fn credentials_in_the_url_are_refused_without_echoing_them() {
        let e = "openai:m@https://user:s3cr3t@host.example"
            .parse::<LlmSpec>()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("credentials") && e.contains("***@host.example"),
            "{e}"
        );
        assert!(!e.contains("s3cr3t") && !e.contains("user"), "{e}");
        // A model name with '@' still finds the URL at its scheme.
        let s: LlmSpec = "openai:org@model:7b@http://127.0.0.1:8080".parse().unwrap();
        assert_eq!(
            (s.model.as_str(), s.url.as_str()),
            ("org@model:7b", "http://127.0.0.1:8080")
        );
        assert_eq!(
            redact_userinfo("see http://a:b@h/x and https://h2"),
            "see http://***@h/x and https://h2"
        );
    }

    #[test]
    fn answer_constraints() {
        assert_eq!(AnswerSet::ACTION.grammar(), "root ::= [0-4]");
        assert_eq!(AnswerSet::SCORE.grammar(), r#"root ::= [0-9] | "10""#);
        let j = AnswerSet::SCORE.json_schema();
        assert_eq!(
            (j["minimum"].as_u64(), j["maximum"].as_u64()),
            (Some(0), Some(10))
        );
        // The constraint is part of the decoding, hence of every cache key.
        let d = Decoding {
            constraint: Constraint::Grammar,
            ..Default::default()
        };
        assert!(serde_json::to_string(&d).unwrap().contains("grammar"));
    }

    #[test]
    fn which_errors_are_retried() {
        let url = String::from("http://x");
        let status = |status| LlmError::Status {
            url: url.clone(),
            status,
            body: String::new(),
        };
        assert!(status(500).is_transient() && status(503).is_transient());
        assert!(status(429).is_transient());
        assert!(!status(400).is_transient() && !status(404).is_transient());
        assert!(!LlmError::Malformed {
            url: url.clone(),
            detail: String::new()
        }
        .is_transient());
    }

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
