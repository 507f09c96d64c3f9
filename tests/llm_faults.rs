//! The LLM client and its workers against servers that misbehave in ways no real server does
//! on demand (fault injection only; the real model is tested in tests/llm.rs): a body announced
//! as huge, a body that never ends, a server that never answers; and where the API key goes.

use crate::common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use sumo_llm_rl::llm::cached::{CachedError, CachedLlm, Query};
use sumo_llm_rl::llm::client::{
    url_keeps_secrets, AnswerSet, Decoding, LlmClient, LlmError, LlmSpec, MAX_BODY_BYTES,
};

const MODELS: &str = r#"{"data":[{"id":"m"}]}"#;

/// One request as the fake server saw it.
#[derive(Debug, Clone)]
struct Request {
    path: String,
    auth: Option<String>,
    body: String,
}

fn read_request(s: &mut TcpStream) -> Option<Request> {
    let mut r = BufReader::new(s.try_clone().ok()?);
    let mut line = String::new();
    r.read_line(&mut line).ok()?;
    let path = line.split_whitespace().nth(1)?.to_owned();
    let (mut len, mut auth) = (0usize, None);
    loop {
        let mut h = String::new();
        r.read_line(&mut h).ok()?;
        let h = h.trim_end();
        if h.is_empty() {
            break;
        }
        let (k, v) = h.split_once(':')?;
        match k.to_ascii_lowercase().as_str() {
            "content-length" => len = v.trim().parse().ok()?,
            "authorization" => auth = Some(v.trim().to_owned()),
            _ => {}
        }
    }
    let mut body = vec![0; len];
    r.read_exact(&mut body).ok()?;
    Some(Request {
        path,
        auth,
        body: String::from_utf8_lossy(&body).into_owned(),
    })
}

fn reply(s: &mut TcpStream, status: u16, body: &str) {
    let _ = write!(
        s,
        "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\
         Connection: close\r\n\r\n{body}",
        body.len()
    );
}

/// A loopback server with a thread per connection; `handle` answers each request (and may
/// hold the connection). Returns its URL and every request it received.
fn serve(
    handle: impl Fn(&Request, &mut TcpStream) + Send + Sync + 'static,
) -> (String, Arc<Mutex<Vec<Request>>>) {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", l.local_addr().unwrap());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let (handle, log) = (Arc::new(handle), seen.clone());
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(mut s) = s else { continue };
            let (handle, log) = (handle.clone(), log.clone());
            std::thread::spawn(move || {
                if let Some(req) = read_request(&mut s) {
                    log.lock().unwrap().push(req.clone());
                    if req.path == "/v1/models" {
                        reply(&mut s, 200, MODELS);
                    } else {
                        handle(&req, &mut s);
                    }
                }
            });
        }
    });
    (url, seen)
}

fn client(url: &str, timeout_s: u64) -> LlmClient {
    let spec: LlmSpec = format!("openai:m@{url}").parse().unwrap();
    let mut c = LlmClient::connect_with_key(
        spec,
        Decoding::default(),
        Duration::from_secs(timeout_s),
        None,
    )
    .unwrap();
    c.retry.retries = 0;
    c
}

#[test]
fn a_body_announced_as_huge_is_refused_before_it_is_read() {
    // Announces 10 GB, sends a little and holds the connection: only the header can tell.
    let (url, _) = serve(|_, s| {
        let _ = write!(
            s,
            "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 10000000000\r\n\r\n{{"
        );
        std::thread::sleep(Duration::from_secs(120));
    });
    let e = client(&url, 60)
        .complete("p", AnswerSet::ACTION)
        .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, LlmError::Malformed { .. }), "{msg}");
    assert!(
        msg.contains("10000000000-byte") && msg.contains(&url),
        "{msg}"
    );
}

#[test]
fn an_endless_body_is_cut_off_at_the_cap_without_reading_it_all() {
    // Chunked, no Content-Length, 64 KiB chunks until the client hangs up (or 256 MiB).
    let (sent_tx, sent_rx) = mpsc::channel::<u64>();
    let sent_tx = Mutex::new(sent_tx);
    let (url, _) = serve(move |_, s| {
        let _ = write!(
            s,
            "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
        );
        let chunk = vec![b' '; 64 << 10];
        let mut sent = 0u64;
        while sent < 256 << 20 {
            let ok = write!(s, "{:x}\r\n", chunk.len()).is_ok()
                && s.write_all(&chunk).is_ok()
                && s.write_all(b"\r\n").is_ok();
            if !ok {
                break;
            }
            sent += chunk.len() as u64;
        }
        let _ = sent_tx.lock().unwrap().send(sent);
    });
    let e = client(&url, 60)
        .complete("p", AnswerSet::ACTION)
        .unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, LlmError::Malformed { .. }) && msg.contains("past"),
        "{msg}"
    );
    let sent = sent_rx.recv_timeout(Duration::from_secs(60)).unwrap();
    // The cap plus what the sockets' buffers held when the client hung up.
    assert!(
        sent < MAX_BODY_BYTES + (32 << 20),
        "the server got {sent} bytes out"
    );
}

#[test]
fn the_api_key_goes_only_to_https_or_loopback_unless_allowed() {
    for (url, ok) in [
        ("https://api.example.com", true),
        ("http://127.0.0.1:8080", true),
        ("http://127.0.0.2:8080", true),
        ("http://localhost:11434", true),
        ("http://[::1]:8080", true),
        ("http://10.0.0.5:11434", false),
        ("http://llm.example.com", false),
        ("http://127.0.0.1.example.com", false),
    ] {
        assert_eq!(url_keeps_secrets(url), ok, "{url}");
    }
    let key = Some("sekrit".to_string());
    // TEST-NET-1: nothing answers there, so the refusal must come before any connection.
    let far: LlmSpec = "openai:m@http://192.0.2.1:9".parse().unwrap();
    let t = Duration::from_secs(1);
    let e = LlmClient::connect_with_key(far.clone(), Decoding::default(), t, key.clone())
        .err()
        .unwrap();
    let msg = e.to_string();
    assert!(matches!(e, LlmError::InsecureKey { .. }), "{msg}");
    assert!(
        msg.contains("http://192.0.2.1:9") && msg.contains("--llm-allow-insecure-key"),
        "{msg}"
    );
    // Opted in: it tries (and finds nobody).
    let allowed = LlmSpec {
        allow_insecure_key: true,
        ..far
    };
    let e = LlmClient::connect_with_key(allowed, Decoding::default(), t, key.clone())
        .err()
        .unwrap();
    assert!(e.is_transient(), "{e}");

    let (url, seen) = serve(|_, s| {
        reply(
            s,
            200,
            r#"{"choices":[{"message":{"role":"assistant","content":"2"}}]}"#,
        );
    });
    let spec: LlmSpec = format!("openai:m@{url}").parse().unwrap();
    let c = LlmClient::connect_with_key(spec, Decoding::default(), t * 30, key).unwrap();
    c.complete("p", AnswerSet::ACTION).unwrap();
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), 2, "{seen:?}");
    for r in seen.iter() {
        assert_eq!(r.auth.as_deref(), Some("Bearer sekrit"), "{r:?}");
    }
}

#[test]
fn the_binary_refuses_the_key_for_a_plain_http_host_naming_the_url() {
    let dir = tempfile::tempdir().unwrap();
    let r = common::bin()
        .args([
            "eval",
            "--agent",
            "llm",
            "--net",
            "highway-fast",
            "--episodes",
            "1",
        ])
        .args(["--llm", "openai:m@http://192.0.2.1:9", "--quiet"])
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .arg("--out")
        .arg(dir.path().join("run"))
        .env(sumo_llm_rl::llm::client::API_KEY_ENV, "sekrit")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("refusing to send the API key") && err.contains("http://192.0.2.1:9"),
        "{err}"
    );
    assert!(
        !err.contains("sekrit") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn a_stop_after_an_error_leaves_hanging_requests_behind_without_retrying_them() {
    // "FAIL" is refused at once (HTTP 400, not retried); everything else hangs. Each hanging
    // request would take 4 tries of 20 s plus backoff (over 80 s) if stopping waited for it.
    let hanging = Arc::new(AtomicUsize::new(0));
    let count = hanging.clone();
    let (url, seen) = serve(move |req, s| {
        if req.body.contains("FAIL") {
            reply(s, 400, r#"{"error":"bad request"}"#);
        } else {
            count.fetch_add(1, Ordering::SeqCst);
            std::thread::sleep(Duration::from_secs(300));
        }
    });
    let mut c = client(&url, 20);
    c.retry.retries = 3;
    let mut llm = CachedLlm::new(c, None).with_workers(4);
    let q = |p: &str| Query::Text {
        prompt: p.to_owned(),
        answers: AnswerSet::SCORE,
    };
    let fail = llm.begin(q("FAIL")).unwrap();
    let pending: Vec<_> = (0..3)
        .map(|i| llm.begin(q(&format!("HANG {i}"))).unwrap())
        .collect();
    let t = std::time::Instant::now();
    while hanging.load(Ordering::SeqCst) < 3 {
        assert!(t.elapsed() < Duration::from_secs(60), "requests not sent");
        std::thread::sleep(Duration::from_millis(10));
    }
    let e = llm.finish(fail).unwrap_err();
    assert!(
        matches!(e, CachedError::Llm(LlmError::Status { status: 400, .. })),
        "{e}"
    );
    // The run stops: everything is dropped, as a failed training does.
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        drop(pending);
        drop(llm);
        let _ = tx.send(());
    });
    // A bound only to turn a wait for the timeouts and retries into a failure.
    assert!(
        rx.recv_timeout(Duration::from_secs(60)).is_ok(),
        "stopping waited for the hanging requests' timeouts and retries"
    );
    assert_eq!(hanging.load(Ordering::SeqCst), 3, "a request was retried");
    let chats = seen
        .lock()
        .unwrap()
        .iter()
        .filter(|r| r.path != "/v1/models")
        .count();
    assert_eq!(chats, 4);
}

const TWO: &str = r#"{"choices":[{"message":{"role":"assistant","content":"2"}}]}"#;

fn text(prompt: &str) -> Query {
    Query::Text {
        prompt: prompt.into(),
        answers: AnswerSet::ACTION,
    }
}

#[test]
fn answers_that_arrive_after_a_failure_are_kept_in_the_cache() {
    // "fail" is refused at once; the others are answered a little later, after the caller
    // has already seen the failure and stopped (a fault a real server gives on no demand).
    let (url, seen) = serve(|req, s| {
        if req.body.contains("fail") {
            reply(s, 500, r#"{"error":"boom"}"#);
        } else {
            std::thread::sleep(Duration::from_millis(300));
            reply(s, 200, TWO);
        }
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cache.sqlite");
    let cache = sumo_llm_rl::llm::cache::AnswerCache::open(&path).unwrap();
    let mut llm = CachedLlm::new(client(&url, 30), Some(cache)).with_workers(4);
    let first = llm.begin(text("fail")).unwrap();
    let rest: Vec<_> = (0..3)
        .map(|i| llm.begin(text(&format!("p{i}"))).unwrap())
        .collect();
    // All three are on the wire (a loaded machine may take a while to send them) and are
    // answered 300 ms after arriving, so their answers come after the failure is seen.
    let sent = |seen: &Mutex<Vec<Request>>| {
        let n = seen
            .lock()
            .unwrap()
            .iter()
            .filter(|r| r.body.contains("\"p"))
            .count();
        n
    };
    let t = std::time::Instant::now();
    while sent(&seen) < 3 && t.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let e = llm.finish(first).unwrap_err();
    assert!(matches!(e, CachedError::Llm(_)), "{e}");
    // The run stops: the three tickets are never finished.
    drop(rest);
    drop(llm);
    let answered = seen
        .lock()
        .unwrap()
        .iter()
        .filter(|r| r.body.contains("\"p"))
        .count();
    assert_eq!(answered, 3);
    let cache = sumo_llm_rl::llm::cache::AnswerCache::open(&path).unwrap();
    assert_eq!(
        cache.len().unwrap(),
        3,
        "the answers that arrived are cached"
    );
}

#[test]
fn requests_add_up_when_a_shared_prompt_fails_first() {
    // The first request of the prompt fails, every later one is answered: the duplicate in
    // flight finds no answer in the cache and asks again itself.
    let calls = Arc::new(AtomicUsize::new(0));
    let counted = calls.clone();
    let (url, _) = serve(move |_, s| {
        if counted.fetch_add(1, Ordering::SeqCst) == 0 {
            std::thread::sleep(Duration::from_millis(100));
            reply(s, 500, r#"{"error":"boom"}"#);
        } else {
            reply(s, 200, TWO);
        }
    });
    let dir = tempfile::tempdir().unwrap();
    let cache = sumo_llm_rl::llm::cache::AnswerCache::open(&dir.path().join("c.sqlite")).unwrap();
    let mut llm = CachedLlm::new(client(&url, 30), Some(cache)).with_workers(2);
    let a = llm.begin(text("same")).unwrap();
    let b = llm.begin(text("same")).unwrap();
    assert!(llm.finish(a).is_err());
    assert!(llm.finish(b).is_ok());
    let s = llm.stats.report();
    assert_eq!(s.requests, 2, "{s:?}");
    assert_eq!(s.requests, s.cache_hits + s.calls + s.errors, "{s:?}");
    assert_eq!((s.cache_hits, s.calls, s.errors), (0, 1, 1), "{s:?}");
}

#[test]
fn sampled_decoding_sends_no_temperature_or_seed_and_reads_no_cache() {
    let (url, seen) = serve(|_, s| reply(s, 200, TWO));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cache.sqlite");
    let spec: LlmSpec = format!("openai:m@{url}").parse().unwrap();
    let decoding = Decoding {
        sampled: true,
        ..Decoding::default()
    };
    let c = LlmClient::connect_with_key(spec, decoding, Duration::from_secs(10), None).unwrap();
    let cache = sumo_llm_rl::llm::cache::AnswerCache::open(&path).unwrap();
    let mut llm = CachedLlm::new(c, Some(cache)).with_workers(2);
    for _ in 0..3 {
        let t = llm.begin(text("same prompt")).unwrap();
        llm.finish(t).unwrap();
    }
    // A fresh sample per call: three calls, none answered by the cache.
    let s = llm.stats.report();
    assert_eq!((s.calls, s.cache_hits), (3, 0), "{s:?}");
    let bodies: Vec<serde_json::Value> = seen
        .lock()
        .unwrap()
        .iter()
        .filter(|r| r.path == "/v1/chat/completions")
        .map(|r| serde_json::from_str(&r.body).unwrap())
        .collect();
    assert_eq!(bodies.len(), 3);
    for b in &bodies {
        assert!(
            b.get("temperature").is_none() && b.get("seed").is_none(),
            "{b}"
        );
    }
    // Deterministic decoding sends both, as before.
    let (url, seen) = serve(|_, s| reply(s, 200, TWO));
    client(&url, 10).complete("p", AnswerSet::ACTION).unwrap();
    let body: serde_json::Value =
        serde_json::from_str(&seen.lock().unwrap().last().unwrap().body).unwrap();
    assert_eq!(body["temperature"], 0.0);
    assert_eq!(body["seed"], 42);
}

/// A loopback listener that records every request line and its Authorization header, and
/// answers 404 (a stand-in for a proxy or a redirect target: it only has to be seen).
/// What a recorder saw: each request's target and Authorization header.
type Seen = Arc<Mutex<Vec<(String, Option<String>)>>>;

fn recorder() -> (String, Seen) {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", l.local_addr().unwrap());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let log = seen.clone();
    std::thread::spawn(move || {
        for s in l.incoming() {
            let Ok(mut s) = s else { continue };
            if let Some(r) = read_request(&mut s) {
                log.lock().unwrap().push((r.path, r.auth));
                reply(&mut s, 404, r#"{"error":"not here"}"#);
            }
        }
    });
    (url, seen)
}

/// A client for model "m" at `url` with the API key "sekrit".
fn keyed_client(url: &str) -> LlmClient {
    let spec: LlmSpec = format!("openai:m@{url}").parse().unwrap();
    let key = Some("sekrit".into());
    LlmClient::connect_with_key(spec, Decoding::default(), Duration::from_secs(10), key).unwrap()
}

/// `eval --agent llm` for one episode against `url`, with `envs` set.
fn eval_llm(url: &str, out: &std::path::Path, envs: &[(&str, &str)]) -> std::process::Output {
    let mut cmd = common::bin();
    cmd.args([
        "eval",
        "--agent",
        "llm",
        "--net",
        "highway-fast",
        "--episodes",
        "1",
    ])
    .args(["--llm", &format!("openai:m@{url}"), "--quiet"])
    .args(["--llm-retries", "0"])
    .arg("--sumo-home")
    .arg(common::pinned_home())
    .arg("--out")
    .arg(out);
    for v in [
        "HTTP_PROXY",
        "http_proxy",
        "HTTPS_PROXY",
        "https_proxy",
        "ALL_PROXY",
        "all_proxy",
    ] {
        cmd.env_remove(v);
    }
    cmd.env_remove("NO_PROXY").env_remove("no_proxy");
    cmd.envs(envs.iter().copied());
    cmd.output().unwrap()
}

const ONE: &str = r#"{"choices":[{"message":{"role":"assistant","content":"1"}}]}"#;

#[test]
fn a_request_with_the_key_ignores_the_environments_proxy() {
    let (proxy, via_proxy) = recorder();
    let (url, direct) = serve(|_, s| reply(s, 200, ONE));
    let dir = tempfile::tempdir().unwrap();
    let proxies = [
        ("HTTP_PROXY", proxy.as_str()),
        ("ALL_PROXY", proxy.as_str()),
    ];
    // Without a key the environment's proxy is honoured: the proxy is real to this client.
    let r = eval_llm(&url, &dir.path().join("no-key"), &proxies);
    assert!(!r.status.success(), "the proxy answers 404 to everything");
    assert!(
        !via_proxy.lock().unwrap().is_empty(),
        "no request reached the proxy"
    );
    via_proxy.lock().unwrap().clear();
    direct.lock().unwrap().clear();
    // With the key: straight to the loopback server, nothing through the proxy.
    let mut envs = proxies.to_vec();
    envs.push((sumo_llm_rl::llm::client::API_KEY_ENV, "sekrit"));
    let r = eval_llm(&url, &dir.path().join("key"), &envs);
    common::ok(&r);
    assert!(
        via_proxy.lock().unwrap().is_empty(),
        "{:?}",
        via_proxy.lock().unwrap()
    );
    let direct = direct.lock().unwrap();
    assert!(direct.len() >= 2, "{direct:?}");
    assert!(direct
        .iter()
        .all(|r| r.auth.as_deref() == Some("Bearer sekrit")));
}

#[test]
fn an_explicit_proxy_is_used_only_where_it_cannot_read_the_key() {
    let key = Some("sekrit".to_string());
    let t = Duration::from_secs(5);
    let with_proxy = |url: &str, proxy: &str| LlmSpec {
        proxy: Some(proxy.to_owned()),
        ..format!("openai:m@{url}").parse().unwrap()
    };
    // A loopback proxy may see the key: it is this machine.
    let (proxy, seen) = recorder();
    let e = LlmClient::connect_with_key(
        with_proxy("http://127.0.0.1:9", &proxy),
        Decoding::default(),
        t,
        key.clone(),
    )
    .err()
    .unwrap();
    assert!(matches!(e, LlmError::Status { status: 404, .. }), "{e}");
    let seen = seen.lock().unwrap().clone();
    assert_eq!(seen.len(), 1, "{seen:?}");
    assert_eq!(seen[0].0, "http://127.0.0.1:9/v1/models");
    assert_eq!(seen[0].1.as_deref(), Some("Bearer sekrit"));
    // A remote proxy would read a plain-http request: refused before anything is sent.
    let far = "http://192.0.2.1:9";
    let e = LlmClient::connect_with_key(
        with_proxy("http://127.0.0.1:9", far),
        Decoding::default(),
        t,
        key.clone(),
    )
    .err()
    .unwrap();
    let msg = e.to_string();
    assert!(matches!(e, LlmError::InsecureProxy { .. }), "{msg}");
    assert!(
        msg.contains(far) && msg.contains("http://127.0.0.1:9"),
        "{msg}"
    );
    // An https URL is tunnelled through it: allowed (and unreachable here).
    let e = LlmClient::connect_with_key(
        with_proxy("https://192.0.2.1:9", far),
        Decoding::default(),
        Duration::from_secs(1),
        key.clone(),
    )
    .err()
    .unwrap();
    assert!(e.is_transient(), "{e}");
    // A proxy that is not a URL is named.
    let e = LlmClient::connect_with_key(
        with_proxy("http://127.0.0.1:9", "http://[bad"),
        Decoding::default(),
        t,
        None,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("--llm-proxy \"http://[bad\""), "{e}");
}

#[test]
fn with_the_key_no_redirect_is_followed_and_the_location_is_named() {
    let (elsewhere, seen_there) = recorder();
    let target = format!("{elsewhere}/v1/chat/completions");
    let (url, _) = serve(move |_, s| {
        let _ = write!(
            s,
            "HTTP/1.1 307 Temporary Redirect\r\nLocation: {target}\r\nContent-Length: 0\r\n\
             Connection: close\r\n\r\n"
        );
    });
    let c = keyed_client(&url);
    let e = c.complete("p", AnswerSet::ACTION).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, LlmError::Redirected { status: 307, .. }),
        "{msg}"
    );
    assert!(msg.contains(&elsewhere) && msg.contains(&url), "{msg}");
    assert!(
        seen_there.lock().unwrap().is_empty(),
        "the redirect was followed"
    );
}

#[test]
fn a_key_the_server_echoes_appears_in_no_message_or_file() {
    let (url, _) = serve(|req, s| {
        let body = format!(
            r#"{{"error":"Incorrect API key provided: {}"}}"#,
            req.auth.clone().unwrap_or_default()
        );
        reply(s, 401, &body);
    });
    let c = keyed_client(&url);
    let e = c.complete("p", AnswerSet::ACTION).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, LlmError::Status { status: 401, .. }), "{msg}");
    assert!(
        !msg.contains("sekrit") && msg.contains("$SUMO_LLM_RL_API_KEY"),
        "{msg}"
    );
    // Through the binary: stderr, stdout and every file of the run.
    let dir = tempfile::tempdir().unwrap();
    let r = eval_llm(
        &url,
        &dir.path().join("run"),
        &[(sumo_llm_rl::llm::client::API_KEY_ENV, "sekrit")],
    );
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("HTTP 401"), "{err}");
    common::assert_nowhere(dir.path(), &[&r.stdout, &r.stderr], "sekrit");
}

#[test]
fn a_body_that_trickles_forever_on_an_open_socket_times_out() {
    let (url, _) = serve(|_, s| {
        let _ = write!(
            s,
            "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n"
        );
        for _ in 0..600 {
            if s.write_all(b" ").is_err() {
                return;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    });
    let t = std::time::Instant::now();
    let e = client(&url, 2)
        .complete("p", AnswerSet::ACTION)
        .unwrap_err();
    assert!(matches!(e, LlmError::Timeout { .. }), "{e}");
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
}

#[test]
fn the_api_key_never_reaches_an_ollama_host() {
    let (url, seen) = serve(|req, s| {
        if req.path == "/api/tags" {
            reply(s, 200, r#"{"models":[{"name":"m:latest"}]}"#);
        } else {
            reply(s, 404, "{}");
        }
    });
    let spec: LlmSpec = format!("ollama:m@{url}").parse().unwrap();
    let key = Some("sekrit".to_owned());
    LlmClient::connect_with_key(spec, Decoding::default(), Duration::from_secs(10), key).unwrap();
    let seen = seen.lock().unwrap();
    assert!(seen.iter().any(|r| r.path == "/api/tags"), "{seen:?}");
    assert!(seen.iter().all(|r| r.auth.is_none()), "{seen:?}");
}
