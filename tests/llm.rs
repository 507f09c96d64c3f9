//! LLM backends and the LLM-only agent against a real LLM (SmolLM2-135M on llama.cpp's server,
//! see tests/common/llm.rs), plus Ollama's API and server faults on small local servers that
//! speak the documented shapes (Ollama cannot be installed here; the fakes exist only for
//! that and for faults a real server cannot produce on demand).
//!
//! These tests assert mechanics (valid actions, probabilities, fallbacks counted,
//! determinism), not the driving quality of a 135M model.

mod common;

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::Duration;

use sumo_llm_rl::env::Observation;
use sumo_llm_rl::llm::client::{Decoding, LlmClient, LlmError, LlmSpec};
use sumo_llm_rl::llm::parse::parse_action;
use sumo_llm_rl::llm::prompt::{action_prompt, PromptKind, Template};

fn template() -> Template {
    Template::load(PromptKind::Action, &common::root().join("prompts")).unwrap()
}

fn obs() -> Observation {
    Observation {
        speed: 25.0,
        ttc: [1.0, 4.0, 10.0],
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
    let a = c.complete(&prompt).unwrap();
    let b = c.complete(&prompt).unwrap();
    assert_eq!(
        a.text, b.text,
        "temperature 0 and a fixed seed are deterministic"
    );
    let parsed = parse_action(&a.text);
    assert!((0..5).contains(&parsed.value()));

    let (p, _) = c
        .first_token_distribution(&prompt, &["0", "1", "2", "3", "4"])
        .unwrap();
    assert_eq!(p.len(), 5);
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{p:?}");
    assert!(p.iter().all(|x| (0.0..=1.0).contains(x)));
    let (q, _) = c
        .first_token_distribution(&prompt, &["0", "1", "2", "3", "4"])
        .unwrap();
    for (x, y) in p.iter().zip(&q) {
        assert!((x - y).abs() < 1e-4, "{p:?} vs {q:?}");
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
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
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

/// A one-shot HTTP server on loopback answering every request with `respond(path, body)`.
fn fake_server(respond: fn(&str, &str) -> Option<(u16, String)>) -> String {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", l.local_addr().unwrap());
    std::thread::spawn(move || {
        for s in l.incoming().take(16) {
            let Ok(mut s) = s else { continue };
            let mut buf = vec![0u8; 65536];
            let n = s.read(&mut buf).unwrap_or(0);
            let req = String::from_utf8_lossy(&buf[..n]).into_owned();
            let path = req.split_whitespace().nth(1).unwrap_or("").to_owned();
            let body = req.split("\r\n\r\n").nth(1).unwrap_or("").to_owned();
            match respond(&path, &body) {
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
    let a = c.complete("prompt").unwrap();
    assert_eq!(parse_action(&a.text).value(), 3, "{}", a.text);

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
    let connect = |url: &str, t: u64| {
        let spec: LlmSpec = format!("ollama:qwen3:14b@{url}").parse().unwrap();
        LlmClient::connect(spec, Decoding::default(), Duration::from_secs(t)).unwrap()
    };
    let e = connect(&err500, 5).complete("p").unwrap_err();
    assert!(matches!(e, LlmError::Status { status: 500, .. }), "{e}");
    let e = connect(&garbage, 5).complete("p").unwrap_err();
    assert!(matches!(e, LlmError::Malformed { .. }), "{e}");
    let t = std::time::Instant::now();
    let e = connect(&hang, 1).complete("p").unwrap_err();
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

#[test]
fn shaped_training_for_each_scheme_is_deterministic() {
    let server = common::llm::start();
    let model = client_for(&server).spec.model.clone();
    let dirs = tempfile::tempdir().unwrap();
    let train = |scheme: &str, name: &str| {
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
            .args(["--steps", "25", "--dqn", "learning_starts=10", "--quiet"])
            .arg("--llm")
            .arg(format!("openai:{model}@{}", server.url))
            .arg("--sumo-home")
            .arg(common::pinned_home())
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        dir
    };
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
}
