//! The LLM agents at the server's speed, exactly the paper's protocol: shaped training with
//! any number of scoring requests in flight, and on a vector of environments, gives the bytes
//! of sequential scoring; LLM-only evaluation with `--jobs N` the episodes of `--jobs 1`.
//!
//! The server here is `bench::standin`, a loopback stand-in for a batching GPU server that
//! answers from a hash of the prompt. It is a fake on purpose: byte identity needs a server
//! that answers a prompt the same way every time, which the real test server does not
//! promise (llama.cpp's answers move with its prompt-cache state, docs/llm-test-server.md).
//! `tests/llm.rs` runs the same comparisons against the real test LLM, through its cache.

use crate::common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use indicatif::ProgressBar;
use sumo_llm_rl::agent::dqn::{Dqn, DqnConfig};
use sumo_llm_rl::agent::llm_policy::ReadMode;
use sumo_llm_rl::agent::llm_scorer::LlmScorer;
use sumo_llm_rl::agent::shaping::{LlmShaper, Scheme};
use sumo_llm_rl::agent::train::{self, EnvAdapter, TrainResets, VecEnvAdapter};
use sumo_llm_rl::bench::standin;
use sumo_llm_rl::env::vector;
use sumo_llm_rl::llm::cached::{CachedLlm, OnLlmError};
use sumo_llm_rl::llm::client::{Decoding, LlmClient};
use sumo_llm_rl::llm::prompt::{PromptKind, Template};

const SEED: u64 = 42;

fn standin() -> standin::StandIn {
    standin::start(Duration::from_millis(2), 8).unwrap()
}

/// `train --agent shaped` on highway-fast against `llm` into `out`, with `extra`.
fn shaped(llm: &str, out: &Path, extra: &[&str]) -> std::process::Output {
    common::pinned_bin()
        .args(["train", "--agent", "shaped", "--net", "highway-fast"])
        .args(["--llm", llm, "--dqn", "learning_starts=60"])
        .args(["--checkpoint-every", "100"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// The bytes a training leaves that must not depend on how it was scored.
fn trained_bytes(out: &Path) -> (Vec<u8>, String) {
    (
        std::fs::read(out.join("model.safetensors")).unwrap(),
        std::fs::read_to_string(out.join("train.csv")).unwrap(),
    )
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn any_number_of_scores_in_flight_trains_the_bytes_of_sequential_scoring() {
    let server = standin();
    let dir = tempfile::tempdir().unwrap();
    for (overlap, envs) in [("false", "1"), ("true", "1"), ("false", "2")] {
        let mut reference = None;
        for in_flight in ["0", "1", "7", "64"] {
            let out = dir.path().join(format!("o{overlap}-e{envs}-f{in_flight}"));
            let r = shaped(
                &server.spec(),
                &out,
                &[
                    "--steps",
                    "240",
                    "--envs",
                    envs,
                    "--llm-in-flight",
                    in_flight,
                    "--dqn",
                    &format!("overlap={overlap}"),
                    // Its own cache: every run asks the server itself.
                    "--llm-cache",
                    out.join("cache.sqlite").to_str().unwrap(),
                ],
            );
            common::ok(&r);
            let j = json(&out.join("train-llm.json"));
            assert_eq!(j["in_flight"], in_flight.parse::<u64>().unwrap());
            let llm = &j["llm"];
            let n = |k: &str| llm[k].as_u64().unwrap();
            assert!(n("calls") > 20, "{llm}");
            assert_eq!(n("requests"), n("cache_hits") + n("calls") + n("errors"));
            let bytes = trained_bytes(&out);
            let scored = bytes
                .1
                .lines()
                .skip(1)
                .filter(|l| !l.ends_with(','))
                .count();
            assert!(scored > 3, "episodes with an LLM score:\n{}", bytes.1);
            match &reference {
                None => reference = Some(bytes),
                Some(r) => assert!(
                    *r == bytes,
                    "overlap {overlap}, --envs {envs}: {in_flight} in flight differs from \
                     sequential scoring:\n{}\n{}",
                    r.1,
                    bytes.1
                ),
            }
        }
    }
}

fn scorer(url: &str) -> LlmScorer {
    let spec = format!("openai:{}@{url}", standin::MODEL).parse().unwrap();
    let client = LlmClient::connect(spec, Decoding::default(), Duration::from_secs(10)).unwrap();
    let template = Template::load(PromptKind::Shaping, &common::root().join("prompts")).unwrap();
    let llm = CachedLlm::new(client, None).with_workers(5);
    LlmScorer::new(llm, template, ReadMode::Text, OnLlmError::Stop)
}

fn weights(dqn: &Dqn, dir: &Path, name: &str) -> Vec<u8> {
    let path: PathBuf = dir.join(name);
    dqn.save_weights(&path).unwrap();
    std::fs::read(path).unwrap()
}

#[test]
fn shaped_training_on_a_vector_of_one_is_the_single_loop_byte_for_byte() {
    let server = standin();
    let dir = tempfile::tempdir().unwrap();
    let cfg = DqnConfig {
        learning_starts: 100,
        ..DqnConfig::default()
    };
    let (steps, hidden) = (400, ProgressBar::hidden());
    let scenario = common::scenario("highway-fast");
    let mut env = common::traci_env(&scenario, SEED);
    let mut single = Dqn::new(cfg.clone()).unwrap();
    let mut adapter = EnvAdapter::with_resets(&mut env, SEED, TrainResets::Seeded);
    let mut sc = scorer(&server.url);
    let mut shaper = LlmShaper::new(&mut sc, Scheme::Centered);
    let a = train::train_shaped(
        &mut single,
        &mut adapter,
        Some(&mut shaper),
        steps,
        None,
        &hidden,
    )
    .unwrap();
    drop(env);

    let spec = common::traci_vec_spec(scenario);
    let vector = vector::launch(spec, 1, SEED).unwrap();
    let mut v = VecEnvAdapter::new(vector, SEED, TrainResets::Seeded);
    let mut vec1 = Dqn::new(cfg).unwrap();
    let mut sc = scorer(&server.url);
    let mut shaper = LlmShaper::new(&mut sc, Scheme::Centered);
    let b = train::train_vec_shaped(&mut vec1, &mut v, Some(&mut shaper), steps, None, &hidden)
        .unwrap();
    assert!(a.episodes.len() > 5, "{} episodes", a.episodes.len());
    let scored = a.episodes.iter().filter(|e| e.llm_score.is_some()).count();
    assert!(scored > a.episodes.len() / 2, "{:?}", a.episodes);
    assert_eq!(a.episodes, b.episodes);
    assert!(single.gradient_steps() > 0);
    assert_eq!(
        weights(&single, dir.path(), "a.safetensors"),
        weights(&vec1, dir.path(), "b.safetensors")
    );
}

#[test]
fn llm_only_evaluation_on_many_jobs_gives_the_episodes_of_one() {
    let server = standin();
    let dir = tempfile::tempdir().unwrap();
    let eval = |jobs: &str| {
        let out = dir.path().join(format!("j{jobs}"));
        let r = common::pinned_bin()
            .args(["eval", "--agent", "llm", "--llm", &server.spec()])
            .args(["--net", "merge", "--episodes", "6", "--jobs", jobs])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        common::ok(&r);
        let dir = out.join("eval").join("merge");
        let csv = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
        (csv, json(&dir.join("metrics.json")))
    };
    let (one, m1) = eval("1");
    let (three, m3) = eval("3");
    assert!(one.lines().count() > 6 * 5, "{one}");
    assert_eq!(one, three);
    // The main command (train, then evaluate; the llm agent only evaluates) with --jobs.
    let out = dir.path().join("main");
    let r = common::pinned_bin()
        .args(["--agent", "llm", "--llm", &server.spec()])
        .args(["--net", "merge", "--episodes", "6", "--jobs", "2"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    common::ok(&r);
    let main = std::fs::read_to_string(out.join("eval/merge/episodes.csv")).unwrap();
    assert_eq!(one, main);
    // Every worker's LLM statistics are in metrics.json, added up.
    let requests = |m: &serde_json::Value| m["llm"]["requests"].as_u64().unwrap();
    assert_eq!(requests(&m1), requests(&m3), "{m1}\n{m3}");
    assert!(m3["llm"]["calls"].as_u64().unwrap() > 0, "{m3}");
}

#[test]
fn a_resume_with_other_llm_settings_is_refused_naming_both() {
    let server = standin();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    common::ok(&shaped(&server.spec(), &out, &["--steps", "20"]));
    let other = standin();
    let prompts = dir.path().join("prompts");
    std::fs::create_dir(&prompts).unwrap();
    for f in ["action.txt", "shaping.txt"] {
        std::fs::copy(common::root().join("prompts").join(f), prompts.join(f)).unwrap();
    }
    for (extra, named) in [
        (vec!["--llm-mode", "logprobs"], "mode"),
        (vec!["--llm-decoding", "sampled"], "decoding"),
        (vec!["--llm-constraint", "grammar"], "constraint"),
    ] {
        let mut args = vec!["--steps", "40", "--resume"];
        args.extend(&extra);
        let r = shaped(&server.spec(), &out, &args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{extra:?} resumed");
        assert!(err.contains(&format!("LLM {named}")), "{extra:?}: {err}");
    }
    let r = shaped(&other.spec(), &out, &["--steps", "40", "--resume"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("LLM url") && err.contains(&server.url) && err.contains(&other.url),
        "{err}"
    );
    // Prompts are compared by content: another scoring prompt is refused by its hash ...
    let changed = dir.path().join("changed");
    std::fs::create_dir(&changed).unwrap();
    std::fs::copy(prompts.join("action.txt"), changed.join("action.txt")).unwrap();
    let text = std::fs::read_to_string(prompts.join("shaping.txt")).unwrap();
    std::fs::write(changed.join("shaping.txt"), format!("{text}\nBe strict.\n")).unwrap();
    let args = [
        "--steps",
        "40",
        "--resume",
        "--prompts",
        changed.to_str().unwrap(),
    ];
    let r = shaped(&server.spec(), &out, &args);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("shaping_prompt_sha256"),
        "{err}"
    );
    // ... and the same settings resume, with the same prompts under another path.
    let args = [
        "--steps",
        "40",
        "--resume",
        "--prompts",
        prompts.to_str().unwrap(),
    ];
    common::ok(&shaped(&server.spec(), &out, &args));
    assert_eq!(json(&out.join("model.json"))["steps"], 40);
}
