//! The binary as a user runs it: the main job, SUMO discovery, and its error messages.

use crate::common;

use common::{bin, pinned_home};

#[test]
fn main_job_evaluates_and_records_the_sumo_version() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args([
            "--net",
            "highway.sumocfg",
            "--agent",
            "idle",
            "--quiet",
            "--sumo-home",
        ])
        .arg(pinned_home())
        .arg("--out")
        .arg(out_dir.path())
        .output()
        .unwrap();
    common::ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("| SR |") && stdout.contains("| LC |") && stdout.contains("| speed |"),
        "{stdout}"
    );
    let eval_dir = out_dir.path().join("eval").join("highway");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(eval_dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["sumo_version"], "1.28.0");
    assert_eq!(m["net"], "highway");
    assert_eq!(m["episodes"], 10, "the smoke path drives 10 episodes");
    assert_eq!(m["lane_changes_commanded"], 0.0, "IDLE never changes lanes");
    let sr = m["success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&sr));
    let cfg = std::fs::read_to_string(out_dir.path().join("config.toml")).unwrap();
    assert!(
        cfg.contains("sumo_version = \"1.28.0\"") && cfg.contains("[env.reward]"),
        "{cfg}"
    );
    let csv = std::fs::read_to_string(eval_dir.join("episodes.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.starts_with("episode,seed,step,time,speed,lane"),
        "{header}"
    );
    assert!(csv.lines().count() > 10);
}

#[test]
fn unknown_net_lists_the_available_ones() {
    let out = bin().args(["--net", "nowhere"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("nowhere") && err.contains("highway.sumocfg"),
        "{err}"
    );
}

#[test]
fn no_provision_without_sumo_says_what_to_run() {
    let empty = tempfile::tempdir().unwrap();
    let out = bin()
        .args(["sumo", "--no-provision"])
        .env_remove("SUMO_HOME")
        .env("PATH", empty.path())
        .env("SUMO_LLM_RL_ROOT", empty.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--no-provision") && err.contains("pip install eclipse-sumo==1.28.0"),
        "{err}"
    );
}

#[test]
fn discovery_order_flag_then_env() {
    let out = bin()
        .args(["sumo", "--sumo-home"])
        .arg(pinned_home())
        .env("SUMO_HOME", "/nonexistent")
        .output()
        .unwrap();
    common::ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("1.28.0 (Flag)"));
    let out = bin()
        .args(["sumo"])
        .env("SUMO_HOME", "/nonexistent-sumo-home")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("$SUMO_HOME=/nonexistent-sumo-home"));
    let out = bin()
        .args(["sumo"])
        .env("SUMO_HOME", pinned_home())
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("(EnvSumoHome)"));
}

#[test]
fn eval_on_eval_nets_needs_no_net() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args([
            "eval",
            "--agent",
            "idle",
            "--eval-nets",
            "highway-fast,merge",
            "--episodes",
            "2",
            "--quiet",
            "--sumo-home",
        ])
        .arg(pinned_home())
        .arg("--out")
        .arg(out_dir.path())
        .output()
        .unwrap();
    common::ok(&out);
    for net in ["highway-fast", "merge"] {
        let m: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out_dir.path().join("eval").join(net).join("metrics.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            (m["net"].as_str(), m["episodes"].as_u64()),
            (Some(net), Some(2))
        );
    }
    // Training still needs a net.
    let out = bin()
        .args(["train", "--eval-nets", "merge", "--quiet"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--net is required"));
}

#[test]
fn the_paper_profile_sets_the_papers_flags_and_explicit_flags_win() {
    let run = |extra: &[&str]| {
        let out_dir = tempfile::tempdir().unwrap();
        let out = bin()
            .args([
                "eval",
                "--agent",
                "idle",
                "--net",
                "highway-fast",
                "--episodes",
                "1",
            ])
            .args(extra)
            .args(["--quiet", "--sumo-home"])
            .arg(pinned_home())
            .arg("--out")
            .arg(out_dir.path())
            .output()
            .unwrap();
        common::ok(&out);
        let text = std::fs::read_to_string(out_dir.path().join("config.toml")).unwrap();
        text.parse::<toml::Table>().unwrap()
    };
    let get = |t: &toml::Table, path: &str| {
        let mut v = toml::Value::Table(t.clone());
        for k in path.split('.') {
            v = v.get(k).unwrap_or_else(|| panic!("{path} in {t}")).clone();
        }
        v.to_string()
    };
    let paper = run(&["--profile", "paper"]);
    for (key, want) in [
        ("profile", "\"paper\""),
        ("llm_in_flight", "16"),
        ("llm_decoding.sampled", "true"),
        ("llm_mode", "\"paper\""),
        ("train_resets", "\"seeded\""),
        ("llm_decoding.max_tokens", "0"),
        ("env.observation.mode", "\"paper\""),
        ("dqn.double_q", "false"),
        ("dqn.target_update_interval", "1000"),
    ] {
        assert_eq!(get(&paper, key), want, "{key}");
    }
    // The paper trains on the reward it reports: no [training] table at all.
    assert!(paper["env"].get("training").is_none(), "{paper}");
    let ours = run(&[]);
    for (key, want) in [
        ("profile", "\"default\""),
        ("llm_in_flight", "16"),
        ("llm_mode", "\"text\""),
        ("train_resets", "\"seeded\""),
        ("llm_decoding.max_tokens", "8"),
        ("dqn.double_q", "true"),
        ("dqn.target_update_interval", "250"),
        ("env.training.normalize", "false"),
    ] {
        assert_eq!(get(&ours, key), want, "{key}");
    }
    // Our decoding is deterministic: the field is left out (cache keys stay as they were).
    assert!(ours["llm_decoding"].get("sampled").is_none(), "{ours}");
    let mixed = run(&[
        "--profile",
        "paper",
        "--llm-in-flight",
        "3",
        "--llm-decoding",
        "deterministic",
        "--obs-mode",
        "geometric",
    ]);
    assert_eq!(get(&mixed, "llm_in_flight"), "3");
    assert!(mixed["llm_decoding"].get("sampled").is_none(), "{mixed}");
    assert_eq!(get(&mixed, "env.observation.mode"), "\"geometric\"");
    assert_eq!(get(&mixed, "llm_mode"), "\"paper\"");
}

#[test]
fn bench_python_without_the_package_names_the_interpreter_and_the_script() {
    let out = bin()
        .args(["bench", "--python", "/nonexistent/python3", "--runs", "1"])
        .arg("--sumo-home")
        .arg(pinned_home())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/python3") && err.contains("bench.py"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}
