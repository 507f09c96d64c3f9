//! A stand-in for a batching GPU LLM server, on loopback: OpenAI-compatible (`/v1/models`,
//! `/v1/chat/completions`, with and without `logprobs`), each request answered after a fixed
//! latency, at most `slots` at once (the rest wait for a slot, as on a server with that many
//! parallel sequences), the answer taken from a hash of the prompt. It is labelled as what it
//! is wherever it is used: it measures how the harness overlaps requests, not a model, and it
//! answers the same prompt the same way every time, which a real server with a prompt cache
//! does not promise (the byte-identity tests need that).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use serde_json::{json, Value};

/// The model name the stand-in serves.
pub const MODEL: &str = "standin";
/// Largest request body read (a prompt is a few hundred bytes).
const MAX_BODY: usize = 1 << 20;

/// A running stand-in; dropping it stops accepting connections.
pub struct StandIn {
    pub url: String,
    stop: Arc<AtomicBool>,
    served: Arc<AtomicU64>,
    accept: Option<JoinHandle<()>>,
    addr: std::net::SocketAddr,
}

impl StandIn {
    /// Requests answered so far.
    pub fn served(&self) -> u64 {
        self.served.load(Ordering::SeqCst)
    }

    /// `openai:standin@URL`, for `--llm`.
    pub fn spec(&self) -> String {
        format!("openai:{MODEL}@{}", self.url)
    }
}

impl Drop for StandIn {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the accept loop.
        let _ = TcpStream::connect(self.addr);
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }
}

/// At most `n` requests served at once.
struct Slots {
    free: Mutex<usize>,
    freed: Condvar,
}

impl Slots {
    fn serve<T>(&self, f: impl FnOnce() -> T) -> T {
        let mut free = self
            .free
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        while *free == 0 {
            free = self
                .freed
                .wait(free)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
        *free -= 1;
        drop(free);
        let out = f();
        *self
            .free
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) += 1;
        self.freed.notify_one();
        out
    }
}

/// Starts a stand-in on 127.0.0.1 answering each request after `latency`, `slots` at once.
pub fn start(latency: Duration, slots: usize) -> std::io::Result<StandIn> {
    let listener = TcpListener::bind("127.0.0.1:0")?;
    let addr = listener.local_addr()?;
    let stop = Arc::new(AtomicBool::new(false));
    let served = Arc::new(AtomicU64::new(0));
    let slots = Arc::new(Slots {
        free: Mutex::new(slots.max(1)),
        freed: Condvar::new(),
    });
    let (stop2, served2) = (stop.clone(), served.clone());
    let accept = std::thread::spawn(move || {
        for conn in listener.incoming() {
            if stop2.load(Ordering::SeqCst) {
                return;
            }
            let Ok(conn) = conn else { continue };
            let (slots, served, stop) = (slots.clone(), served2.clone(), stop2.clone());
            std::thread::spawn(move || serve_connection(conn, &slots, latency, &served, &stop));
        }
    });
    Ok(StandIn {
        url: format!("http://{addr}"),
        stop,
        served,
        accept: Some(accept),
        addr,
    })
}

/// Requests on one keep-alive connection until the client closes it.
fn serve_connection(
    conn: TcpStream,
    slots: &Slots,
    latency: Duration,
    served: &AtomicU64,
    stop: &AtomicBool,
) {
    let _ = conn.set_nodelay(true);
    let Ok(write) = conn.try_clone() else { return };
    let mut write = write;
    let mut read = BufReader::new(conn);
    while !stop.load(Ordering::SeqCst) {
        let Some((path, body)) = read_request(&mut read) else {
            return;
        };
        let reply = match path.as_str() {
            "/v1/models" => json!({"object": "list", "data": [{"id": MODEL}]}),
            "/v1/chat/completions" => slots.serve(|| {
                std::thread::sleep(latency);
                served.fetch_add(1, Ordering::SeqCst);
                completion(&body)
            }),
            _ => json!({"error": format!("no such endpoint {path}")}),
        };
        let text = reply.to_string();
        // One write: a head and body written apart meet the client's delayed ACK (40 ms).
        let whole = format!(
            "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{text}",
            text.len()
        );
        if write.write_all(whole.as_bytes()).is_err() {
            return;
        }
    }
}

/// One HTTP/1.1 request: its path and body; None when the connection ends or is not HTTP.
fn read_request(r: &mut BufReader<TcpStream>) -> Option<(String, Value)> {
    let mut line = String::new();
    r.read_line(&mut line).ok().filter(|n| *n > 0)?;
    let path = line.split_whitespace().nth(1)?.to_owned();
    let mut length = 0usize;
    loop {
        let mut h = String::new();
        r.read_line(&mut h).ok().filter(|n| *n > 0)?;
        let h = h.trim_end();
        if h.is_empty() {
            break;
        }
        if let Some((k, v)) = h.split_once(':') {
            if k.eq_ignore_ascii_case("content-length") {
                length = v.trim().parse().ok()?;
            }
        }
    }
    if length > MAX_BODY {
        return None;
    }
    let mut body = vec![0u8; length];
    r.read_exact(&mut body).ok()?;
    Some((path, serde_json::from_slice(&body).unwrap_or(Value::Null)))
}

/// FNV-1a: a stable hash of the prompt, the same on every machine and build.
fn hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The answers the prompt allows: 0..=4 for the action prompt, else 0..=10 (the scores).
fn largest_answer(prompt: &str) -> u64 {
    if prompt.contains("(0-4)") {
        4
    } else {
        10
    }
}

/// The chat completion for `body`: the answer `hash % (max + 1)` as text, and with
/// `logprobs` a distribution over the answers peaked at it.
fn completion(body: &Value) -> Value {
    let prompt = body
        .pointer("/messages/0/content")
        .and_then(Value::as_str)
        .unwrap_or_default();
    let h = hash(prompt);
    let max = largest_answer(prompt);
    let answer = h % (max + 1);
    let mut choice = json!({
        "index": 0,
        "message": {"role": "assistant", "content": answer.to_string()},
        "finish_reason": "stop",
    });
    if body.get("logprobs").and_then(Value::as_bool) == Some(true) {
        // A softmax over the answers: the hashed one most likely, the others by distance,
        // with a spread that also comes from the hash.
        let spread = 1.0 + (h >> 32) as f64 % 3.0;
        let logits: Vec<f64> = (0..=max)
            .map(|a| -((a as f64 - answer as f64).abs()) / spread)
            .collect();
        let z = logits.iter().map(|l| l.exp()).sum::<f64>().ln();
        let top: Vec<Value> = (0..=max)
            .map(|a| json!({"token": a.to_string(), "logprob": logits[a as usize] - z}))
            .collect();
        choice["logprobs"] =
            json!({"content": [{"token": answer.to_string(), "top_logprobs": top}]});
    }
    json!({"object": "chat.completion", "model": MODEL, "choices": [choice]})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_come_from_the_prompt_and_stay_in_range() {
        let ask = |p: &str, logprobs: bool| {
            completion(&json!({"messages": [{"role": "user", "content": p}], "logprobs": logprobs}))
        };
        let a = ask("Score this action from 0 to 10", false);
        let text = a
            .pointer("/choices/0/message/content")
            .unwrap()
            .as_str()
            .unwrap();
        assert!(text.parse::<u64>().unwrap() <= 10);
        assert_eq!(a, ask("Score this action from 0 to 10", false));
        let act = ask("Respond with only the action number (0-4).", true);
        let top = act
            .pointer("/choices/0/logprobs/content/0/top_logprobs")
            .unwrap()
            .as_array()
            .unwrap();
        assert_eq!(top.len(), 5);
        let total: f64 = top
            .iter()
            .map(|t| t["logprob"].as_f64().unwrap().exp())
            .sum();
        assert!((total - 1.0).abs() < 1e-9, "{total}");
    }
}
