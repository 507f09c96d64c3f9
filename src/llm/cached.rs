//! An LLM client with its answer cache, optional concurrent workers and statistics: calls,
//! cache hits, retries, fallbacks, latencies and the time the caller spent blocked.
//!
//! Requests are split in two: [`CachedLlm::begin`] answers from the cache or hands the request
//! to a worker and returns a [`Ticket`]; [`CachedLlm::finish`] blocks until that answer is
//! there. Callers finish tickets in the order they began them, so results never depend on
//! which server reply happened to arrive first. Without workers, `finish` makes the call
//! itself (the sequential behaviour).

use std::collections::HashMap;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::Serialize;

use super::cache::{self, AnswerCache, CacheError};
use super::client::{Answer, AnswerSet, LlmClient, LlmError};

#[derive(Debug, thiserror::Error)]
pub enum CachedError {
    #[error(transparent)]
    Llm(#[from] LlmError),
    #[error(transparent)]
    Cache(#[from] CacheError),
    #[error("the LLM workers stopped unexpectedly")]
    WorkersGone,
}

/// What to do when a request still fails after its retries.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum OnLlmError {
    /// Stop the run (a training run saves its checkpoint first).
    #[default]
    Stop,
    /// Use the fallback answer (IDLE, score 0) and count it.
    Fallback,
}

/// Calls, cache use, fallbacks and latencies, reported in `metrics.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LlmStats {
    /// Requests answered (from the server or the cache).
    pub requests: u64,
    /// Requests that went to the server.
    pub calls: u64,
    /// Requests answered by the cache or by an identical request already in flight.
    pub cache_hits: u64,
    pub cache_hit_rate: f64,
    /// Answers replaced by the fallback: unreadable text, or a request that failed after its
    /// retries under `--on-llm-error fallback`.
    pub fallbacks: u64,
    /// Requests that failed after their retries.
    pub errors: u64,
    /// Retries made (connection errors, timeouts, 429, 5xx).
    pub retries: u64,
    pub latency_p50_ms: f64,
    pub latency_p95_ms: f64,
    /// Sum of the server calls' latencies, seconds.
    pub call_s: f64,
    /// Time the caller was blocked waiting for answers, seconds (less than `call_s` when
    /// requests run concurrently with the simulation).
    pub wait_s: f64,
    #[serde(skip)]
    latencies_ms: Vec<f64>,
}

impl LlmStats {
    fn record_call(&mut self, latency: Duration, retries: u32) {
        let ms = latency.as_secs_f64() * 1e3;
        self.calls += 1;
        self.retries += u64::from(retries);
        self.call_s += ms / 1e3;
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

    /// One line for a progress bar.
    pub fn progress(&self) -> String {
        format!(
            "LLM {} calls, {:.0} % cached, {} fallbacks",
            self.calls,
            100.0 * self.cache_hit_rate,
            self.fallbacks
        )
    }
}

/// What is asked.
#[derive(Debug, Clone, PartialEq)]
pub enum Query {
    /// The text answer (parsed by the caller).
    Text { prompt: String, answers: AnswerSet },
    /// The probabilities of the answers `0..=answers.max`.
    Distribution { prompt: String, answers: AnswerSet },
}

/// What comes back.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Text(String),
    Distribution(Vec<f64>),
}

impl Query {
    fn run(&self, client: &LlmClient) -> Result<Answer<Reply>, LlmError> {
        match self {
            Query::Text { prompt, answers } => {
                let a = client.complete(prompt, *answers)?;
                Ok(Answer {
                    value: Reply::Text(a.value),
                    latency: a.latency,
                    retries: a.retries,
                })
            }
            Query::Distribution { prompt, answers } => {
                let a = client.distribution(prompt, *answers)?;
                Ok(Answer {
                    value: Reply::Distribution(a.value),
                    latency: a.latency,
                    retries: a.retries,
                })
            }
        }
    }

    fn mode(&self) -> String {
        match self {
            Query::Text { .. } => "text".into(),
            // The action distribution keeps the key it always had; scores changed meaning
            // when "10" became an answer of its own.
            Query::Distribution { answers, .. } if answers.max <= 9 => {
                let d: Vec<String> = (0..=answers.max).map(|d| d.to_string()).collect();
                format!("logprobs:{}", d.join(","))
            }
            Query::Distribution { answers, .. } => format!("logprobs:0..{}", answers.max),
        }
    }

    fn prompt(&self) -> &str {
        match self {
            Query::Text { prompt, .. } | Query::Distribution { prompt, .. } => prompt,
        }
    }
}

fn encode(r: &Reply) -> String {
    match r {
        Reply::Text(t) => t.clone(),
        Reply::Distribution(p) => serde_json::to_string(p).unwrap_or_default(),
    }
}

fn decode(q: &Query, v: String) -> Option<Reply> {
    match q {
        Query::Text { .. } => Some(Reply::Text(v)),
        Query::Distribution { answers, .. } => serde_json::from_str::<Vec<f64>>(&v)
            .ok()
            .filter(|p| p.len() == answers.max as usize + 1)
            .map(Reply::Distribution),
    }
}

/// A request begun with [`CachedLlm::begin`].
#[derive(Debug)]
pub struct Ticket(TicketKind);

#[derive(Debug)]
enum TicketKind {
    Ready(Reply),
    /// With a worker; `first` is false for a duplicate of a request already in flight.
    Sent {
        id: u64,
        key: String,
        query: Query,
        first: bool,
    },
    /// Without workers: the call happens in `finish`.
    Deferred {
        key: String,
        query: Query,
    },
}

type Job = (u64, Query);
type Done = (u64, Result<Answer<Reply>, LlmError>);

/// A fixed set of threads, each with its own clone of the client.
struct Pool {
    jobs: Option<mpsc::Sender<Job>>,
    done: mpsc::Receiver<Done>,
    threads: Vec<JoinHandle<()>>,
    next_id: u64,
    /// Answers that arrived before their ticket was finished.
    arrived: HashMap<u64, Result<Answer<Reply>, LlmError>>,
    /// The id of each key in flight, so identical prompts cost one call.
    in_flight: HashMap<String, u64>,
}

impl Pool {
    fn new(client: &LlmClient, workers: usize) -> Pool {
        let (jobs, rx) = mpsc::channel::<Job>();
        let (tx, done) = mpsc::channel::<Done>();
        let rx = std::sync::Arc::new(std::sync::Mutex::new(rx));
        let threads = (0..workers)
            .map(|_| {
                let client = client.clone();
                let rx = rx.clone();
                let tx = tx.clone();
                std::thread::spawn(move || loop {
                    let job = match rx.lock() {
                        Ok(r) => r.recv(),
                        Err(_) => return,
                    };
                    let Ok((id, q)) = job else { return };
                    if tx.send((id, q.run(&client))).is_err() {
                        return;
                    }
                })
            })
            .collect();
        Pool {
            jobs: Some(jobs),
            done,
            threads,
            next_id: 0,
            arrived: HashMap::new(),
            in_flight: HashMap::new(),
        }
    }

    fn wait(&mut self, id: u64) -> Result<Result<Answer<Reply>, LlmError>, CachedError> {
        loop {
            if let Some(r) = self.arrived.remove(&id) {
                return Ok(r);
            }
            let (got, r) = self.done.recv().map_err(|_| CachedError::WorkersGone)?;
            self.arrived.insert(got, r);
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        // Closing the queue ends the workers once their current request returns.
        self.jobs = None;
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

pub struct CachedLlm {
    pub client: LlmClient,
    pub cache: Option<AnswerCache>,
    pub stats: LlmStats,
    pool: Option<Pool>,
}

impl CachedLlm {
    pub fn new(client: LlmClient, cache: Option<AnswerCache>) -> Self {
        CachedLlm {
            client,
            cache,
            stats: LlmStats::default(),
            pool: None,
        }
    }

    /// Runs up to `workers` requests at once in background threads (0: none, every call
    /// blocks the caller).
    pub fn with_workers(mut self, workers: usize) -> Self {
        self.pool = (workers > 0).then(|| Pool::new(&self.client, workers));
        self
    }

    pub fn workers(&self) -> usize {
        self.pool.as_ref().map_or(0, |p| p.threads.len())
    }

    fn key(&self, q: &Query) -> String {
        let s = &self.client.spec;
        let d = serde_json::to_string(&self.client.decoding).unwrap_or_default();
        let backend = format!("{:?}@{}", s.backend, s.url);
        cache::key(&backend, &s.model, &d, &q.mode(), q.prompt())
    }

    fn lookup(&mut self, key: &str, q: &Query) -> Result<Option<Reply>, CachedError> {
        Ok(match &mut self.cache {
            Some(c) => c.get(key)?.and_then(|v| decode(q, v)),
            None => None,
        })
    }

    /// Starts `query`: from the cache, joined to an identical request in flight, or sent.
    pub fn begin(&mut self, query: Query) -> Result<Ticket, CachedError> {
        let key = self.key(&query);
        if let Some(r) = self.lookup(&key, &query)? {
            self.stats.record_request(true);
            return Ok(Ticket(TicketKind::Ready(r)));
        }
        let Some(pool) = &mut self.pool else {
            self.stats.record_request(false);
            return Ok(Ticket(TicketKind::Deferred { key, query }));
        };
        // A duplicate finds its answer in the cache once the original finished; without a
        // cache it would have to ask again, so it is sent like any other request.
        let joined = self
            .cache
            .is_some()
            .then(|| pool.in_flight.get(&key))
            .flatten();
        if let Some(&id) = joined {
            self.stats.record_request(true);
            return Ok(Ticket(TicketKind::Sent {
                id,
                key,
                query,
                first: false,
            }));
        }
        self.stats.record_request(false);
        let id = pool.next_id;
        pool.next_id += 1;
        pool.jobs
            .as_ref()
            .ok_or(CachedError::WorkersGone)?
            .send((id, query.clone()))
            .map_err(|_| CachedError::WorkersGone)?;
        pool.in_flight.insert(key.clone(), id);
        Ok(Ticket(TicketKind::Sent {
            id,
            key,
            query,
            first: true,
        }))
    }

    /// The answer of `ticket`, waiting for it if needed. A failure after the retries is
    /// counted in `errors` and returned.
    pub fn finish(&mut self, ticket: Ticket) -> Result<Reply, CachedError> {
        let t = Instant::now();
        let r = self.finish_inner(ticket);
        self.stats.wait_s += t.elapsed().as_secs_f64();
        if matches!(r, Err(CachedError::Llm(_))) {
            self.stats.errors += 1;
        }
        r
    }

    fn finish_inner(&mut self, ticket: Ticket) -> Result<Reply, CachedError> {
        let (key, answer) = match ticket.0 {
            TicketKind::Ready(r) => return Ok(r),
            TicketKind::Deferred { key, query } => {
                let a = query.run(&self.client);
                (key, a)
            }
            TicketKind::Sent {
                key,
                query,
                first: false,
                ..
            } => {
                // Tickets finish in order, so the original already finished and, if it
                // succeeded, its answer is in the cache. Otherwise ask again ourselves.
                if let Some(r) = self.lookup(&key, &query)? {
                    return Ok(r);
                }
                let a = query.run(&self.client);
                (key, a)
            }
            TicketKind::Sent {
                id,
                key,
                first: true,
                ..
            } => {
                let pool = self.pool.as_mut().ok_or(CachedError::WorkersGone)?;
                let a = pool.wait(id)?;
                pool.in_flight.remove(&key);
                (key, a)
            }
        };
        let a = answer?;
        self.stats.record_call(a.latency, a.retries);
        if let Some(c) = &mut self.cache {
            c.put(&key, &encode(&a.value))?;
        }
        Ok(a.value)
    }
}
