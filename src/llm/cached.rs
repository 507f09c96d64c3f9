//! An LLM client with its answer cache, optional concurrent workers and statistics: calls,
//! cache hits, retries, fallbacks, latencies and the time the caller spent blocked.
//!
//! Requests are split in two: [`CachedLlm::begin`] answers from the cache or hands the request
//! to a worker and returns a [`Ticket`]; [`CachedLlm::finish`] blocks until that answer is
//! there. Callers finish tickets in the order they began them, so results never depend on
//! which server reply happened to arrive first. Without workers, `finish` makes the call
//! itself (the sequential behaviour).
//!
//! A worker that panics answers its request with [`CachedError::WorkerPanicked`] instead of
//! leaving the caller waiting. Dropping the workers (a run that stops) starts no queued request
//! and no retry, and waits at most [`STOP_GRACE`] for requests in flight.

use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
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
    #[error("an LLM worker panicked: {0}")]
    WorkerPanicked(String),
    /// `--llm-cache-only`: the cache has no answer for a prompt, so this run asks something
    /// the cached one did not.
    #[error(
        "--llm-cache-only: the cache has no answer for the prompt {prompt:?}; this run asks \
         what the cached run did not (another setting, model or prompt), so it cannot be \
         replayed from it"
    )]
    Miss { prompt: String },
}

/// How long stopping waits for requests in flight before leaving them behind; a request left
/// behind ends at its own timeout, without retrying.
pub const STOP_GRACE: Duration = Duration::from_secs(2);

/// What to do when a request still fails after its retries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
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

    /// Adds `other`'s counts and latencies (another client's, e.g. another evaluation
    /// worker's) to these.
    pub fn merge(&mut self, other: &LlmStats) {
        self.requests += other.requests;
        self.calls += other.calls;
        self.cache_hits += other.cache_hits;
        self.fallbacks += other.fallbacks;
        self.errors += other.errors;
        self.retries += other.retries;
        self.call_s += other.call_s;
        self.wait_s += other.wait_s;
        self.latencies_ms.extend_from_slice(&other.latencies_ms);
        self.refresh_hit_rate();
    }

    fn record_request(&mut self, hit: bool) {
        self.requests += 1;
        if hit {
            self.cache_hits += 1;
        }
        self.refresh_hit_rate();
    }

    fn refresh_hit_rate(&mut self) {
        self.cache_hit_rate = if self.requests > 0 {
            self.cache_hits as f64 / self.requests as f64
        } else {
            0.0
        };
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
type Outcome = Result<Answer<Reply>, LlmError>;
/// A request's outcome, or the message of the panic that ended it.
type Done = (u64, Result<Outcome, String>);
/// What a worker does with a query (the client's call; a panicking one in tests).
type Runner = Arc<dyn Fn(&Query) -> Outcome + Send + Sync>;

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

/// A fixed set of threads, each with its own clone of the client.
struct Pool {
    jobs: Option<mpsc::Sender<Job>>,
    done: mpsc::Receiver<Done>,
    threads: Vec<JoinHandle<()>>,
    /// Set when the pool is dropped: queued requests are skipped, retries not started.
    stop: Arc<AtomicBool>,
    next_id: u64,
    /// Answers (or panics) that arrived before their ticket was finished.
    arrived: HashMap<u64, Result<Outcome, String>>,
    /// The id of each key in flight, so identical prompts cost one call.
    in_flight: HashMap<String, u64>,
}

impl Pool {
    fn new(client: &LlmClient, workers: usize) -> Pool {
        let stop = Arc::new(AtomicBool::new(false));
        let client = client.clone().with_cancel(stop.clone());
        Pool::with_runner(workers, stop, Arc::new(move |q: &Query| q.run(&client)))
    }

    fn with_runner(workers: usize, stop: Arc<AtomicBool>, run: Runner) -> Pool {
        let (jobs, rx) = mpsc::channel::<Job>();
        let (tx, done) = mpsc::channel::<Done>();
        let rx = Arc::new(Mutex::new(rx));
        let threads = (0..workers)
            .map(|_| {
                let (rx, tx, run, stop) = (rx.clone(), tx.clone(), run.clone(), stop.clone());
                std::thread::spawn(move || loop {
                    let job = match rx.lock() {
                        Ok(r) => r.recv(),
                        Err(_) => return,
                    };
                    let Ok((id, q)) = job else { return };
                    if stop.load(Ordering::SeqCst) {
                        return;
                    }
                    let r = catch_unwind(AssertUnwindSafe(|| run(&q))).map_err(panic_message);
                    if tx.send((id, r)).is_err() {
                        return;
                    }
                })
            })
            .collect();
        Pool {
            jobs: Some(jobs),
            done,
            threads,
            stop,
            next_id: 0,
            arrived: HashMap::new(),
            in_flight: HashMap::new(),
        }
    }

    /// Queues `q`; returns its id.
    fn submit(&mut self, q: Query) -> Result<u64, CachedError> {
        let id = self.next_id;
        self.jobs
            .as_ref()
            .ok_or(CachedError::WorkersGone)?
            .send((id, q))
            .map_err(|_| CachedError::WorkersGone)?;
        self.next_id += 1;
        Ok(id)
    }

    fn wait(&mut self, id: u64) -> Result<Outcome, CachedError> {
        loop {
            if let Some(r) = self.arrived.remove(&id) {
                return r.map_err(CachedError::WorkerPanicked);
            }
            let (got, r) = self.done.recv().map_err(|_| CachedError::WorkersGone)?;
            self.arrived.insert(got, r);
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        // Closing the queue ends idle workers; `stop` keeps busy ones from starting anything
        // new. A request in flight cannot be interrupted (blocking HTTP), so after the grace
        // its worker is left to end at its timeout instead of holding up the stop.
        self.stop.store(true, Ordering::SeqCst);
        self.jobs = None;
        let deadline = Instant::now() + STOP_GRACE;
        for t in self.threads.drain(..) {
            while !t.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

pub struct CachedLlm {
    pub client: LlmClient,
    pub cache: Option<AnswerCache>,
    pub stats: LlmStats,
    pool: Option<Pool>,
    /// Answer from the cache only, refusing a miss (a replay of a run from its answers).
    cache_only: bool,
}

impl CachedLlm {
    pub fn new(client: LlmClient, cache: Option<AnswerCache>) -> Self {
        CachedLlm {
            client,
            cache,
            stats: LlmStats::default(),
            pool: None,
            cache_only: false,
        }
    }

    /// Answers only from the cache: a prompt it does not hold is an error, never a call, so
    /// a run replays bit for bit from the answers an earlier run received.
    pub fn cache_only(mut self) -> Self {
        self.cache_only = true;
        self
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

    /// Whether answers are fresh samples (the model's own sampling, `--llm-decoding
    /// sampled`): then the cache is not read and identical prompts are not joined, since each
    /// call is meant to draw anew. Their answers are still written, under their own key.
    fn samples(&self) -> bool {
        self.client.decoding.sampled
    }

    /// Starts `query`: from the cache, joined to an identical request in flight, or sent.
    /// A request is counted in the statistics when it is finished (a cache hit at once).
    pub fn begin(&mut self, query: Query) -> Result<Ticket, CachedError> {
        let key = self.key(&query);
        let samples = self.samples();
        let cached = if samples {
            None
        } else {
            self.lookup(&key, &query)?
        };
        if let Some(r) = cached {
            self.stats.record_request(true);
            return Ok(Ticket(TicketKind::Ready(r)));
        }
        if self.cache_only {
            let prompt: String = query.prompt().chars().take(120).collect();
            return Err(CachedError::Miss { prompt });
        }
        let Some(pool) = &mut self.pool else {
            return Ok(Ticket(TicketKind::Deferred { key, query }));
        };
        // A duplicate finds its answer in the cache once the original finished; without a
        // cache it would have to ask again, so it is sent like any other request.
        let joined = (self.cache.is_some() && !samples)
            .then(|| pool.in_flight.get(&key))
            .flatten();
        if let Some(&id) = joined {
            return Ok(Ticket(TicketKind::Sent {
                id,
                key,
                query,
                first: false,
            }));
        }
        let id = pool.submit(query.clone())?;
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
            // Every finished request is a hit, a call or an error.
            self.stats.record_request(false);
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
                    self.stats.record_request(true);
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
                let a = pool.wait(id);
                // Whatever became of it, the request is no longer in flight: a duplicate that
                // joined a failed one would otherwise be sent outside the pool's cap.
                pool.in_flight.remove(&key);
                (key, a?)
            }
        };
        let a = answer?;
        self.stats.record_request(false);
        self.stats.record_call(a.latency, a.retries);
        if let Some(c) = &mut self.cache {
            c.put(&key, &encode(&a.value))?;
        }
        Ok(a.value)
    }

    /// Puts into the cache every answer that has arrived, or arrives within [`STOP_GRACE`],
    /// for a request whose ticket will never be finished (the run stopped): what the server
    /// computed is not lost. Failed requests and requests still out after the grace are left.
    fn salvage(&mut self) {
        let (Some(pool), Some(cache)) = (&mut self.pool, &mut self.cache) else {
            return;
        };
        // Nothing queued starts now; what is in flight may still arrive.
        pool.stop.store(true, Ordering::SeqCst);
        let mut keys: HashMap<u64, String> =
            pool.in_flight.drain().map(|(k, id)| (id, k)).collect();
        let deadline = Instant::now() + STOP_GRACE;
        loop {
            for (id, r) in pool.arrived.drain() {
                let Some(key) = keys.remove(&id) else {
                    continue;
                };
                if let Ok(Ok(a)) = r {
                    if let Err(e) = cache.put(&key, &encode(&a.value)) {
                        tracing::warn!(error = %e, "could not keep an arrived LLM answer");
                    }
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if keys.is_empty() || left.is_zero() {
                return;
            }
            match pool.done.recv_timeout(left) {
                Ok((id, r)) => {
                    pool.arrived.insert(id, r);
                }
                Err(_) => return,
            }
        }
    }
}

impl Drop for CachedLlm {
    fn drop(&mut self) {
        self.salvage();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn query(prompt: &str) -> Query {
        Query::Text {
            prompt: prompt.into(),
            answers: AnswerSet::ACTION,
        }
    }

    /// Runs `f` on a thread; `None` if it has not returned after a minute (a hang, which is
    /// the failure these tests look for; the bound is no timing assertion).
    fn within_a_minute<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> Option<T> {
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(f());
        });
        rx.recv_timeout(Duration::from_secs(60)).ok()
    }

    #[test]
    fn a_worker_that_panics_fails_its_request_instead_of_hanging_the_caller() {
        // Two workers: the one that panics is not the last holder of the answer channel, so
        // only the panic itself can tell the caller.
        let run: Runner = Arc::new(|q: &Query| match q.prompt() {
            "boom" => panic!("scorer exploded"),
            p => Ok(Answer {
                value: Reply::Text(p.to_owned()),
                latency: Duration::ZERO,
                retries: 0,
            }),
        });
        let r = within_a_minute(move || {
            let mut pool = Pool::with_runner(2, Arc::new(AtomicBool::new(false)), run);
            let ok = pool.submit(query("fine")).unwrap();
            let boom = pool.submit(query("boom")).unwrap();
            let first = pool.wait(ok).map(|a| a.map(|a| a.value));
            (first, pool.wait(boom).err().map(|e| e.to_string()))
        })
        .expect("the caller hung on the panicked request");
        assert!(
            matches!(r.0, Ok(Ok(Reply::Text(ref t))) if t == "fine"),
            "{:?}",
            r.0
        );
        let e = r.1.expect("the panicked request gave an answer");
        assert!(
            e.contains("panicked") && e.contains("scorer exploded"),
            "{e}"
        );
    }

    #[test]
    fn a_request_whose_worker_panicked_is_no_longer_in_flight() {
        let server = crate::bench::standin::start(Duration::from_millis(1), 2).unwrap();
        let spec = server.spec().parse().unwrap();
        let client = LlmClient::connect_with_key(
            spec,
            super::super::client::Decoding::default(),
            Duration::from_secs(10),
            None,
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let cache = AnswerCache::open(&dir.path().join("c.sqlite")).unwrap();
        let mut llm = CachedLlm::new(client, Some(cache));
        let run: Runner = Arc::new(|_: &Query| panic!("scorer exploded"));
        llm.pool = Some(Pool::with_runner(2, Arc::new(AtomicBool::new(false)), run));
        let t = llm.begin(query("boom")).unwrap();
        let e = llm.finish(t).unwrap_err();
        assert!(matches!(e, CachedError::WorkerPanicked(_)), "{e}");
        let pool = llm.pool.as_ref().unwrap();
        assert!(pool.in_flight.is_empty(), "{:?}", pool.in_flight);
    }

    #[test]
    fn stopping_starts_no_queued_request() {
        let started = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let (release_tx, release_rx) = mpsc::channel::<()>();
        let release_rx = Arc::new(Mutex::new(release_rx));
        let counted = started.clone();
        // One worker held inside its first request until the pool is dropped.
        let run: Runner = Arc::new(move |_q: &Query| {
            counted.fetch_add(1, Ordering::SeqCst);
            let _ = release_rx.lock().map(|r| r.recv());
            Err(LlmError::Timeout {
                url: "http://x".into(),
                after: Duration::ZERO,
            })
        });
        let mut pool = Pool::with_runner(1, Arc::new(AtomicBool::new(false)), run);
        for i in 0..5 {
            pool.submit(query(&i.to_string())).unwrap();
        }
        while started.load(Ordering::SeqCst) == 0 {
            std::thread::sleep(Duration::from_millis(5));
        }
        let stop = pool.stop.clone();
        let dropped = std::thread::spawn(move || drop(pool));
        while !stop.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(5));
        }
        drop(release_tx);
        dropped.join().unwrap();
        assert_eq!(started.load(Ordering::SeqCst), 1, "a queued request ran");
    }
}
