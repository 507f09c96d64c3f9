//! LLM backends and the LLM-only agent against a real LLM (SmolLM2-135M on llama.cpp's server,
//! see tests/common/llm.rs), plus Ollama's API and server faults on small local servers that
//! speak the documented shapes (Ollama cannot be installed here; the fakes exist only for
//! that and for faults a real server cannot produce on demand).
//!
//! These tests assert mechanics (valid actions, probabilities, fallbacks counted,
//! determinism), not the driving quality of a 135M model.

use crate::common;

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::Duration;

use std::sync::atomic::{AtomicUsize, Ordering};
use sumo_llm_rl::env::Observation;

use sumo_llm_rl::llm::client::{AnswerSet, Constraint, Decoding, LlmClient, LlmError, LlmSpec};
use sumo_llm_rl::llm::parse::{parse_action, parse_score};
use sumo_llm_rl::llm::prompt::{action_prompt, PromptKind, Template};

fn template() -> Template {
    Template::load(PromptKind::Action, &common::root().join("prompts")).unwrap()
}

fn obs() -> Observation {
    Observation {
        speed: 25.0,
        ttc: [1.0, 4.0, 10.0],
        lanes: None,
    }
}

fn client_for(server: &common::llm::LlamaServer) -> LlmClient {
    // llama.cpp serves one model; ask it for its name.
    let probe: LlmSpec = format!("openai:probe@{}", server.url).parse().unwrap();
    let model = match LlmClient::connect(probe, Decoding::default(), Duration::from_secs(60)) {
        Err(LlmError::MissingModel { available, .. }) => available,
        Ok(_) => "probe".into(),
        Err(e) => panic!("{e}"),
    };
    let spec: LlmSpec = format!("openai:{model}@{}", server.url).parse().unwrap();
    LlmClient::connect(spec, Decoding::default(), Duration::from_secs(60)).unwrap()
}

#[test]
fn openai_backend_text_and_logprobs_with_the_real_model() {
    let server = common::llm::start();
    let c = client_for(&server);
    let prompt = action_prompt(&template(), &obs());
    let a = c.complete(&prompt, AnswerSet::ACTION).unwrap();
    let b = c.complete(&prompt, AnswerSet::ACTION).unwrap();
    assert_eq!(
        a.value, b.value,
        "temperature 0 and a fixed seed are deterministic"
    );
    assert_eq!(a.retries, 0);
    let parsed = parse_action(&a.value);
    assert!((0..5).contains(&parsed.value()));

    let p = c.distribution(&prompt, AnswerSet::ACTION).unwrap().value;
    assert_eq!(p.len(), 5);
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{p:?}");
    assert!(p.iter().all(|x| (0.0..=1.0).contains(x)));
    let q = c.distribution(&prompt, AnswerSet::ACTION).unwrap().value;
    for (x, y) in p.iter().zip(&q) {
        assert!((x - y).abs() < 1e-4, "{p:?} vs {q:?}");
    }

    // Scores 0..10: "10" is two tokens, its mass split off the "1" by a second request.
    let shaping = Template::load(PromptKind::Shaping, &common::root().join("prompts")).unwrap();
    let sp = sumo_llm_rl::llm::prompt::shaping_prompt(
        &shaping,
        &obs(),
        sumo_llm_rl::env::Action::Faster,
        &obs(),
    );
    let s = c.distribution(&sp, AnswerSet::SCORE).unwrap().value;
    assert_eq!(s.len(), 11);
    assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{s:?}");
    assert!(
        s[10] > 0.0,
        "the model gives \"10\" some probability: {s:?}"
    );
}

#[test]
fn grammar_and_json_schema_constraints_give_valid_answers() {
    let server = common::llm::start();
    let base = client_for(&server);
    let shaping = Template::load(PromptKind::Shaping, &common::root().join("prompts")).unwrap();
    let observations = [
        obs(),
        Observation {
            speed: 30.0,
            ttc: [10.0, 0.5, 2.0],
            lanes: None,
        },
        Observation {
            speed: 21.0,
            ttc: [1.0, 1.0, 1.0],
            lanes: None,
        },
    ];
    for constraint in [Constraint::Grammar, Constraint::JsonSchema] {
        let c = LlmClient::connect(
            base.spec.clone(),
            Decoding {
                constraint,
                ..Default::default()
            },
            Duration::from_secs(60),
        )
        .unwrap();
        for o in &observations {
            // Unconstrained, this model rarely answers with a bare digit (see
            // docs/llm-test-server.md); constrained, every answer parses.
            let a = c
                .complete(&action_prompt(&template(), o), AnswerSet::ACTION)
                .unwrap();
            let p = parse_action(&a.value);
            assert!(!p.is_fallback(), "{constraint:?}: {:?} -> {p:?}", a.value);
            let sp = sumo_llm_rl::llm::prompt::shaping_prompt(
                &shaping,
                o,
                sumo_llm_rl::env::Action::Idle,
                o,
            );
            let a = c.complete(&sp, AnswerSet::SCORE).unwrap();
            let p = parse_score(&a.value);
            assert!(!p.is_fallback(), "{constraint:?}: {:?} -> {p:?}", a.value);
            assert!((0.0..=10.0).contains(&p.value()));
        }
    }
}

#[test]
fn a_missing_model_is_refused_with_what_is_there() {
    let server = common::llm::start();
    let spec: LlmSpec = format!("openai:no-such-model@{}", server.url)
        .parse()
        .unwrap();
    let e = LlmClient::connect(spec, Decoding::default(), Duration::from_secs(30))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("no-such-model") && e.contains(&server.url),
        "{e}"
    );
    assert!(
        e.contains("gguf") || e.contains("SmolLM") || e.contains("it has"),
        "{e}"
    );
}

#[test]
fn the_llm_only_agent_drives_counts_its_calls_and_hits_its_cache() {
    let server = common::llm::start();
    let model = client_for(&server).spec.model.clone();
    let out_dir = tempfile::tempdir().unwrap();
    let cache = out_dir.path().join("shared-cache.sqlite");
    let eval = |mode: &str, name: &str| -> serde_json::Value {
        let out = common::bin()
            .args([
                "eval",
                "--agent",
                "llm",
                "--net",
                "highway-fast",
                "--episodes",
                "2",
                "--quiet",
            ])
            .arg("--llm")
            .arg(format!("openai:{model}@{}", server.url))
            .args(["--llm-mode", mode])
            .arg("--llm-cache")
            .arg(&cache)
            .arg("--sumo-home")
            .arg(common::pinned_home())
            .arg("--out")
            .arg(out_dir.path().join(name))
            .output()
            .unwrap();
        common::ok(&out);
        serde_json::from_slice(
            &std::fs::read(
                out_dir
                    .path()
                    .join(name)
                    .join("eval/highway-fast/metrics.json"),
            )
            .unwrap(),
        )
        .unwrap()
    };
    for mode in ["text", "logprobs"] {
        let m = eval(mode, mode);
        assert_eq!(m["episodes"], 2);
        let steps = m["mean_length"].as_f64().unwrap() * 2.0;
        let llm = &m["llm"];
        assert_eq!(
            llm["requests"].as_f64().unwrap(),
            steps,
            "{mode}: one request per step"
        );
        let calls = llm["calls"].as_f64().unwrap();
        assert!(calls >= 1.0 && calls <= steps);
        assert!(llm["fallbacks"].as_f64().unwrap() <= steps);
        if mode == "logprobs" {
            assert_eq!(llm["fallbacks"], 0, "no parse failures with logprobs");
        }
        assert!(llm["latency_p50_ms"].as_f64().unwrap() > 0.0);
        // The same evaluation again: every answer comes from the cache, same results.
        let again = eval(mode, &format!("{mode}-again"));
        assert_eq!(again["llm"]["calls"], 0, "{mode}: all cached");
        assert_eq!(again["llm"]["cache_hit_rate"], 1.0);
        for k in [
            "success_rate",
            "lane_changes_commanded",
            "speed_score",
            "mean_return",
        ] {
            assert_eq!(again[k], m[k], "{mode}: {k}");
        }
    }
}

/// A one-shot HTTP server on loopback answering every request with `respond(path, body)`:
/// `Some((status, body))`, `Some((0, body))` to cut the body short, `None` to hang.
fn fake_server(respond: fn(&str, &str) -> Option<(u16, String)>) -> String {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", l.local_addr().unwrap());
    std::thread::spawn(move || {
        for s in l.incoming().take(10_000) {
            let Ok(mut s) = s else { continue };
            let mut buf = vec![0u8; 65536];
            let n = s.read(&mut buf).unwrap_or(0);
            let req = String::from_utf8_lossy(&buf[..n]).into_owned();
            let path = req.split_whitespace().nth(1).unwrap_or("").to_owned();
            let body = req.split("\r\n\r\n").nth(1).unwrap_or("").to_owned();
            match respond(&path, &body) {
                // Cut: promise a body and close the connection halfway through it.
                Some((0, text)) => {
                    let _ = write!(
                        s,
                        "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{}",
                        text.len() * 2,
                        text
                    );
                }
                Some((code, text)) => {
                    let _ = write!(
                        s,
                        "HTTP/1.1 {code} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{text}",
                        text.len()
                    );
                }
                // Hang: hold the connection without answering.
                None => std::thread::sleep(Duration::from_secs(30)),
            }
        }
    });
    url
}

const TAGS: &str = r#"{"models":[{"name":"qwen3:14b"},{"name":"gemma3:12b"}]}"#;

#[test]
fn ollama_api_shapes_on_a_local_server() {
    // Speaks Ollama's documented /api/tags and /api/generate; checks what we send.
    let url = fake_server(|path, body| match path {
        "/api/tags" => Some((200, TAGS.into())),
        "/api/generate" => {
            let v: serde_json::Value = serde_json::from_str(body).ok()?;
            let ok = v["model"] == "qwen3:14b"
                && v["stream"] == false
                && v["think"] == false
                && v["options"]["temperature"] == 0.0
                && v["options"]["seed"] == 42;
            // --llm-constraint json-schema sends Ollama's `format` schema; none sends nothing.
            let schema_ok = match v["prompt"].as_str() {
                Some("constrained") => {
                    v["format"]["type"] == "integer" && v["format"]["maximum"] == 4
                }
                _ => v.get("format").is_none(),
            };
            let ok = ok && schema_ok;
            Some((
                200,
                format!(
                    r#"{{"response":"<think>x</think>{}","done":true}}"#,
                    if ok { 3 } else { 9 }
                ),
            ))
        }
        _ => Some((404, "{}".into())),
    });
    let spec: LlmSpec = format!("ollama:qwen3:14b@{url}").parse().unwrap();
    let c = LlmClient::connect(spec, Decoding::default(), Duration::from_secs(5)).unwrap();
    let a = c.complete("prompt", AnswerSet::ACTION).unwrap();
    assert_eq!(parse_action(&a.value).value(), 3, "{}", a.value);
    let json = Decoding {
        constraint: Constraint::JsonSchema,
        ..Default::default()
    };
    let spec: LlmSpec = format!("ollama:qwen3:14b@{url}").parse().unwrap();
    let c = LlmClient::connect(spec.clone(), json, Duration::from_secs(5)).unwrap();
    let a = c.complete("constrained", AnswerSet::ACTION).unwrap();
    assert_eq!(parse_action(&a.value).value(), 3, "{}", a.value);
    // GBNF is llama.cpp's; Ollama is refused at start with what to use instead.
    let grammar = Decoding {
        constraint: Constraint::Grammar,
        ..Default::default()
    };
    let e = LlmClient::connect(spec, grammar, Duration::from_secs(5))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("json-schema"), "{e}");

    let spec: LlmSpec = format!("ollama:llama3@{url}").parse().unwrap();
    let e = LlmClient::connect(spec, Decoding::default(), Duration::from_secs(5))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("llama3") && e.contains("qwen3:14b, gemma3:12b"),
        "{e}"
    );
}

#[test]
fn server_faults_are_errors_not_hangs_or_panics() {
    let err500 = fake_server(|p, _| {
        Some(match p {
            "/api/tags" => (200, TAGS.into()),
            _ => (500, "{\"error\":\"boom\"}".into()),
        })
    });
    let garbage = fake_server(|p, _| {
        Some(match p {
            "/api/tags" => (200, TAGS.into()),
            _ => (200, "\u{0}\u{1}not json at all".into()),
        })
    });
    let hang = fake_server(|p, _| match p {
        "/api/tags" => Some((200, TAGS.into())),
        _ => None,
    });
    let cut = fake_server(|p, _| {
        Some(match p {
            "/api/tags" => (200, TAGS.into()),
            _ => (0, "{\"response\":\"3\",\"done\":true}".into()),
        })
    });
    let connect = |url: &str, t: u64| {
        let spec: LlmSpec = format!("ollama:qwen3:14b@{url}").parse().unwrap();
        let mut c = LlmClient::connect(spec, Decoding::default(), Duration::from_secs(t)).unwrap();
        c.retry.retries = 0;
        c
    };
    let a = AnswerSet::ACTION;
    let e = connect(&err500, 5).complete("p", a).unwrap_err();
    assert!(matches!(e, LlmError::Status { status: 500, .. }), "{e}");
    assert!(e.is_transient());
    let e = connect(&garbage, 5).complete("p", a).unwrap_err();
    assert!(matches!(e, LlmError::Malformed { .. }), "{e}");
    assert!(!e.is_transient(), "a garbage answer is not retried");
    let e = connect(&cut, 5).complete("p", a).unwrap_err();
    assert!(matches!(e, LlmError::Unreachable { .. }), "{e}");
    assert!(e.is_transient(), "a body cut short is retried");
    let t = std::time::Instant::now();
    let e = connect(&hang, 1).complete("p", a).unwrap_err();
    assert!(
        matches!(e, LlmError::Timeout { .. } | LlmError::Unreachable { .. }),
        "{e}"
    );
    assert!(t.elapsed() < Duration::from_secs(10));
    // Nobody listening.
    let spec: LlmSpec = "ollama:qwen3:14b@http://127.0.0.1:9".parse().unwrap();
    let e = LlmClient::connect(spec, Decoding::default(), Duration::from_secs(2))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("127.0.0.1:9"), "{e}");
}

static FLAKY_CALLS: AtomicUsize = AtomicUsize::new(0);

#[test]
fn transient_failures_are_retried_with_backoff() {
    // Fails twice with 503, then answers: the client retries and reports it.
    let url = fake_server(|p, _| {
        Some(match p {
            "/api/tags" => (200, TAGS.into()),
            _ if FLAKY_CALLS.fetch_add(1, Ordering::SeqCst) < 2 => (503, "{}".into()),
            _ => (200, r#"{"response":"2","done":true}"#.into()),
        })
    });
    let spec: LlmSpec = format!("ollama:qwen3:14b@{url}").parse().unwrap();
    let mut c = LlmClient::connect(spec, Decoding::default(), Duration::from_secs(5)).unwrap();
    c.retry.backoff = Duration::from_millis(50);
    let a = c.complete("p", AnswerSet::ACTION).unwrap();
    assert_eq!((a.value.as_str(), a.retries), ("2", 2));
    // Backoff doubles: 50 + 100 ms at least.
    assert!(a.latency >= Duration::from_millis(150), "{:?}", a.latency);
    // Retries run out: the last error comes back.
    FLAKY_CALLS.store(0, Ordering::SeqCst);
    c.retry.retries = 1;
    let e = c.complete("p", AnswerSet::ACTION).unwrap_err();
    assert!(matches!(e, LlmError::Status { status: 503, .. }), "{e}");
}

const MODELS: &str = r#"{"data":[{"id":"m"}]}"#;
const SEVEN: &str = r#"{"choices":[{"message":{"role":"assistant","content":"7"}}]}"#;
static DYING_CALLS: AtomicUsize = AtomicUsize::new(0);

fn shaped_cmd(llm: &str, steps: &str, out: &std::path::Path) -> std::process::Command {
    let mut cmd = common::bin();
    cmd.args(["train", "--agent", "shaped", "--net", "highway-fast"])
        .args(["--steps", steps, "--dqn", "learning_starts=10", "--quiet"])
        .args(["--llm", llm])
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .arg("--out")
        .arg(out);
    cmd
}

#[test]
fn an_llm_that_dies_stops_training_with_a_checkpoint_and_the_run_resumes() {
    // A server that scores ten transitions, then fails the next request and its one retry,
    // then works again (a fault the real server cannot produce on demand).
    let url = fake_server(|p, _| {
        Some(match p {
            "/v1/models" => (200, MODELS.into()),
            _ if !(10..12).contains(&DYING_CALLS.fetch_add(1, Ordering::SeqCst)) => {
                (200, SEVEN.into())
            }
            _ => (500, r#"{"error":"out of memory"}"#.into()),
        })
    });
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let r = shaped_cmd(&format!("openai:m@{url}"), "40", &out)
        .args(["--llm-in-flight", "0", "--llm-retries", "1"])
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("HTTP 500") && err.contains("Resume with:") && err.contains("--resume"),
        "{err}"
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    let stopped_at = meta["steps"].as_u64().unwrap();
    assert!((10..40).contains(&stopped_at), "{meta}");
    assert!(out.join("model.safetensors").is_file());
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("train-llm.json")).unwrap()).unwrap();
    assert_eq!(j["finished"], false);
    assert_eq!(j["llm"]["errors"], 1);
    // The ten answers are in the cache.
    let cache = sumo_llm_rl::llm::cache::AnswerCache::open(&out.join("llm-cache.sqlite")).unwrap();
    assert_eq!(cache.len().unwrap(), 10);
    drop(cache);

    // Another server (the real test LLM) is refused: the checkpoint was scored by "m".
    let server = common::llm::start();
    let model = client_for(&server).spec.model.clone();
    let r = shaped_cmd(&format!("openai:{model}@{}", server.url), "40", &out)
        .arg("--resume")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("LLM model \"m\""),
        "{err}"
    );
    // Resuming against the same server, working again, finishes the run.
    let r = shaped_cmd(&format!("openai:m@{url}"), "40", &out)
        .arg("--resume")
        .output()
        .unwrap();
    common::ok(&r);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["steps"], 40);
    // The stopped process's LLM statistics are kept beside the resumed one's.
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("train-llm.json")).unwrap()).unwrap();
    assert_eq!(j["finished"], true, "{j}");
    assert_eq!(j["earlier"][0]["finished"], false, "{j}");
    assert_eq!(j["earlier"][0]["llm"]["errors"], 1, "{j}");
}

static DEAD_CALLS: AtomicUsize = AtomicUsize::new(0);

#[test]
fn on_llm_error_fallback_trains_on_and_counts_the_fallbacks() {
    let url = fake_server(|p, _| {
        Some(match p {
            "/v1/models" => (200, MODELS.into()),
            _ if DEAD_CALLS.fetch_add(1, Ordering::SeqCst) < 5 => (200, SEVEN.into()),
            _ => (503, "{}".into()),
        })
    });
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let r = shaped_cmd(&format!("openai:m@{url}"), "20", &out)
        .args(["--on-llm-error", "fallback", "--llm-retries", "0"])
        .output()
        .unwrap();
    common::ok(&r);
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("train-llm.json")).unwrap()).unwrap();
    let llm = &j["llm"];
    let n = |k: &str| llm[k].as_u64().unwrap();
    let errors = n("errors");
    // Every request was answered by the cache, by the server, or failed and fell back.
    assert_eq!(
        n("requests"),
        n("cache_hits") + n("calls") + errors,
        "{llm}"
    );
    assert!(errors >= 5, "{llm}");
    assert_eq!(llm["fallbacks"], errors, "{llm}");
    assert_eq!(llm["calls"], 5, "{llm}");
    assert_eq!(j["finished"], true);
}

#[test]
fn scores_in_flight_train_the_bytes_of_sequential_scoring_with_the_real_llm() {
    // Every stretch's scores are awaited before the next gradient step, so the weights and
    // the episode log do not depend on how many requests were in flight. llama.cpp's answer
    // to one prompt can change with its prompt-cache state (docs/llm-test-server.md), so the
    // reference is the sequential run reading the concurrent run's answers from the shared
    // cache: every transition scored by the answer to its own prompt.
    let server = common::llm::start();
    let model = client_for(&server).spec.model.clone();
    let dir = tempfile::tempdir().unwrap();
    let llm = format!("openai:{model}@{}", server.url);
    let cache = dir.path().join("shared-cache.sqlite");
    let run = |n: &str| {
        let out = dir.path().join(format!("c{n}"));
        let r = shaped_cmd(&llm, "60", &out)
            .args(["--llm-in-flight", n, "--dqn", "learning_starts=20"])
            .arg("--llm-cache")
            .arg(&cache)
            .output()
            .unwrap();
        common::ok(&r);
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("train-llm.json")).unwrap()).unwrap();
        assert_eq!(j["in_flight"], n.parse::<u64>().unwrap());
        let weights = std::fs::read(out.join("model.safetensors")).unwrap();
        (
            std::fs::read_to_string(out.join("train.csv")).unwrap(),
            weights,
            j,
        )
    };
    let (concurrent, w_concurrent, live) = run("4");
    assert!(concurrent.lines().count() > 1, "{concurrent}");
    assert!(live["llm"]["calls"].as_u64().unwrap() > 0, "{live}");
    let (sequential, w_sequential, cached) = run("0");
    assert_eq!(
        cached["llm"]["calls"], 0,
        "the reference reads every answer from the cache"
    );
    assert_eq!(sequential, concurrent);
    assert!(w_sequential == w_concurrent, "the weights differ");
    // The run replayed from its answers alone (--llm-cache-only): nothing is sent, and the
    // weights and the episode log are the bytes of the live run.
    let replay = |out: &std::path::Path, extra: &[&str]| {
        shaped_cmd(&llm, "60", out)
            .args(["--llm-cache-only", "--dqn", "learning_starts=20"])
            .args(extra)
            .arg("--llm-cache")
            .arg(&cache)
            .output()
            .unwrap()
    };
    let out = dir.path().join("replay");
    common::ok(&replay(&out, &[]));
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("train-llm.json")).unwrap()).unwrap();
    assert_eq!(j["llm"]["calls"], 0, "{j}");
    assert_eq!(
        std::fs::read_to_string(out.join("train.csv")).unwrap(),
        concurrent
    );
    assert!(std::fs::read(out.join("model.safetensors")).unwrap() == w_concurrent);
    // A prompt the cache lacks (another seed's traffic) stops the replay instead of a call.
    let r = replay(&dir.path().join("miss"), &["--seed", "7"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("the cache has no answer"),
        "{err}"
    );
}

#[test]
fn shaped_training_for_each_scheme_is_deterministic() {
    let server = common::llm::start();
    let model = client_for(&server).spec.model.clone();
    let dirs = tempfile::tempdir().unwrap();
    let train_for = |scheme: &str, name: &str, steps: &str| {
        let dir = dirs.path().join(name);
        let out = common::bin()
            .args([
                "train",
                "--agent",
                "shaped",
                "--scheme",
                scheme,
                "--net",
                "highway-fast",
            ])
            .args(["--steps", steps, "--dqn", "learning_starts=10", "--quiet"])
            .arg("--llm")
            .arg(format!("openai:{model}@{}", server.url))
            .arg("--sumo-home")
            .arg(common::pinned_home())
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        common::ok(&out);
        dir
    };
    let train = |scheme: &str, name: &str| train_for(scheme, name, "25");
    for scheme in ["dense", "averaged", "centered"] {
        let dir = train(scheme, scheme);
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("train-llm.json")).unwrap()).unwrap();
        let calls = j["llm"]["requests"].as_u64().unwrap();
        // One score per transition that does not end an episode.
        let csv = std::fs::read_to_string(dir.join("train.csv")).unwrap();
        let ended = csv.lines().count() as u64 - 1;
        assert!(
            calls <= 25 && calls + ended >= 24,
            "{calls} calls, {ended} episodes"
        );
        assert!(j["llm"]["fallbacks"].as_u64().unwrap() <= calls);
        let share = j["llm_wait_share"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&share), "{share}");
        assert!(dir.join("model.safetensors").is_file());
    }
    // Temperature 0 and a fixed seed: the same run twice gives the same weights.
    let again = train("dense", "dense-again");
    assert_eq!(
        std::fs::read(dirs.path().join("dense/model.safetensors")).unwrap(),
        std::fs::read(again.join("model.safetensors")).unwrap()
    );
    // Every finished episode logs the mean LLM score of its scored steps (at least two end
    // by the 30 s time limit within 70 steps), which the run's train figure draws.
    let long = train_for("dense", "dense-long", "70");
    let rows = sumo_llm_rl::agent::train::read_train_csv(&long.join("train.csv")).unwrap();
    assert!(rows.len() >= 2, "{rows:?}");
    for r in rows.iter().filter(|r| r.length >= 2) {
        let s = r
            .llm_score
            .unwrap_or_else(|| panic!("no llm_score in {r:?}"));
        assert!((0.0..=10.0).contains(&s), "{r:?}");
    }
    assert!(std::fs::read_to_string(long.join("train.svg"))
        .unwrap()
        .contains("LLM score (0-10)"));
}

/// An OpenAI-style answer whose first-token logprobs put `logprob` on "7".
fn logprobs_answer(logprob: f64) -> String {
    format!(
        r#"{{"choices":[{{"message":{{"role":"assistant","content":"7"}},"logprobs":{{"content":[{{"token":"7","logprob":0.0,"top_logprobs":[{{"token":"7","logprob":{logprob}}},{{"token":"3","logprob":-1.0}}]}}]}}}}]}}"#
    )
}

#[test]
fn an_overflowing_logprob_never_poisons_the_weights() {
    // A logprob of 1000 is e^1000 = inf, and the renormalised distribution NaN; a real server
    // cannot be made to send it, hence the fake. Before the fix the NaN score became the
    // shaped reward and every weight NaN.
    let url = fake_server(|p, _| {
        Some(match p {
            "/v1/models" => (200, MODELS.into()),
            _ => (200, logprobs_answer(1000.0)),
        })
    });
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let r = shaped_cmd(&format!("openai:m@{url}"), "30", &out)
        .args(["--llm-mode", "logprobs", "--dqn", "batch_size=8"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    let (dqn, _) =
        sumo_llm_rl::agent::train::load_checkpoint(&out, &sumo_llm_rl::env::ObsMode::Paper.into())
            .unwrap();
    assert!(
        dqn.gradient_steps() > 0,
        "training must have updated the weights"
    );
    let q = dqn
        .q()
        .q_values(&[25.0, 3.0, 5.0, 10.0], dqn.device())
        .unwrap();
    assert!(q.iter().all(|v| v.is_finite()), "{q:?}");
    let csv = std::fs::read_to_string(out.join("train.csv")).unwrap();
    assert!(!csv.contains("NaN"), "{csv}");
    // The unreadable distributions were counted as fallbacks (score 0).
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("train-llm.json")).unwrap()).unwrap();
    assert!(j["llm"]["fallbacks"].as_u64().unwrap() > 0, "{j}");
}

#[test]
fn the_api_key_is_in_no_file_a_run_writes_nor_in_its_output() {
    // The real server ignores the header; the key still travels with every request (loopback),
    // so each place a run writes is where it could leak.
    let key = "sk-test-0f1e2d3c4b5a";
    let server = common::llm::start();
    let model = client_for(&server).spec.model.clone();
    let llm = format!("openai:{model}@{}", server.url);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let r = shaped_cmd(&llm, "60", &out)
        .args(["--episodes", "1", "--llm-in-flight", "4"])
        .env(sumo_llm_rl::llm::client::API_KEY_ENV, key)
        .env("RUST_LOG", "debug")
        .output()
        .unwrap();
    common::ok(&r);
    assert!(out.join("config.toml").is_file() && out.join("llm-cache.sqlite").is_file());
    let e = common::bin()
        .args([
            "eval",
            "--agent",
            "llm",
            "--net",
            "highway-fast",
            "--episodes",
            "1",
        ])
        .args(["--llm", &llm, "--quiet"])
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .arg("--out")
        .arg(dir.path().join("llm-only"))
        .env(sumo_llm_rl::llm::client::API_KEY_ENV, key)
        .env("RUST_LOG", "debug")
        .output()
        .unwrap();
    common::ok(&e);
    common::assert_nowhere(
        dir.path(),
        &[&r.stdout, &r.stderr, &e.stdout, &e.stderr],
        key,
    );
}
