//! The RL-only job end to end on real SUMO: a short `train` then `eval` on highway-fast writes
//! every file with sane values, and the same seed twice gives identical metrics.

use crate::common;

use std::path::Path;

fn train_and_eval(dir: &Path) -> serde_json::Value {
    let out = common::pinned_bin()
        .args([
            "train",
            "--net",
            "highway-fast",
            "--steps",
            "2000",
            "--checkpoint-every",
            "1000",
        ])
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    common::ok(&out);
    for f in [
        "model.safetensors",
        "model.json",
        "train.csv",
        "config.toml",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["steps"], 2000);
    assert_eq!(meta["obs_mode"], "paper");
    assert_eq!(meta["config"]["gamma"], 0.98);
    let train_csv = std::fs::read_to_string(dir.join("train.csv")).unwrap();
    assert!(
        train_csv.lines().count() > 20,
        "many training episodes: {train_csv}"
    );

    let eval_dir = dir.join("evaluation");
    let out = common::pinned_bin()
        .args([
            "eval",
            "--net",
            "highway-fast",
            "--episodes",
            "10",
            "--model",
        ])
        .arg(dir)
        .arg("--out")
        .arg(&eval_dir)
        .output()
        .unwrap();
    common::ok(&out);
    let m: serde_json::Value = serde_json::from_slice(
        &std::fs::read(eval_dir.join("eval/highway-fast/metrics.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(m["episodes"], 10);
    let sr = m["success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&sr));
    let ci = m["success_ci95"].as_array().unwrap();
    assert!(ci[0].as_f64().unwrap() <= sr && sr <= ci[1].as_f64().unwrap());
    let speed = m["speed_score"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&speed));
    let ms = m["mean_speed"].as_f64().unwrap();
    assert!((15.0..=33.4).contains(&ms), "{ms}");
    assert!(m["mean_length"].as_f64().unwrap() >= 1.0);
    assert!(m["mean_vehicles_nearby"].as_f64().unwrap() > 1.0);
    let csv = std::fs::read_to_string(eval_dir.join("eval/highway-fast/episodes.csv")).unwrap();
    assert!(csv.lines().count() > 10);
    m
}

#[test]
fn short_training_run_writes_everything_and_is_reproducible() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let ma = train_and_eval(a.path());
    let mb = train_and_eval(b.path());
    assert_eq!(ma, mb, "same seed, same metrics");
    assert_eq!(
        std::fs::read(a.path().join("model.safetensors")).unwrap(),
        std::fs::read(b.path().join("model.safetensors")).unwrap(),
        "same seed, same weights"
    );
}

#[test]
fn resume_continues_from_the_checkpoint() {
    let d = tempfile::tempdir().unwrap();
    let out = common::pinned_bin()
        .args([
            "train",
            "--net",
            "highway-fast",
            "--steps",
            "600",
            "--dqn",
            "learning_starts=100",
        ])
        .arg("--out")
        .arg(d.path())
        .output()
        .unwrap();
    common::ok(&out);
    let out = common::pinned_bin()
        .args([
            "train",
            "--net",
            "highway-fast",
            "--steps",
            "900",
            "--dqn",
            "learning_starts=100",
            "--resume",
        ])
        .arg("--out")
        .arg(d.path())
        .output()
        .unwrap();
    common::ok(&out);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["steps"], 900);
    // A different configuration is refused by name.
    let out = common::pinned_bin()
        .args([
            "train",
            "--net",
            "highway-fast",
            "--steps",
            "1000",
            "--dqn",
            "gamma=0.9",
            "--resume",
        ])
        .arg("--out")
        .arg(d.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("dqn.gamma: 0.98 -> 0.9"), "{err}");
    // A bad override names the key.
    let out = common::pinned_bin()
        .args(["train", "--net", "highway-fast", "--dqn", "gama=0.9"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("gama"));
}

#[test]
fn a_new_training_into_a_finished_run_is_refused_unless_asked() {
    let d = tempfile::tempdir().unwrap();
    let train = |extra: &[&str]| {
        common::pinned_bin()
            .args(["train", "--net", "highway-fast", "--steps", "40"])
            .args(extra)
            .arg("--out")
            .arg(d.path())
            .output()
            .unwrap()
    };
    common::ok(&train(&[]));
    let read = |f: &str| std::fs::read(d.path().join(f)).unwrap();
    let (weights, config) = (read("model.safetensors"), read("config.toml"));
    let r = train(&["--seed", "7"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{err}");
    let named = err.contains(&d.path().display().to_string());
    assert!(
        named && err.contains("--resume") && err.contains("--overwrite"),
        "{err}"
    );
    // Nothing of the finished run was touched.
    assert_eq!(read("model.safetensors"), weights);
    assert_eq!(read("config.toml"), config);
    common::ok(&train(&["--seed", "7", "--overwrite"]));
    assert_ne!(read("model.safetensors"), weights);
}

#[test]
fn two_runs_started_together_get_their_own_default_directories() {
    let run = || {
        common::idle_eval(1)
            .stderr(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (run(), run());
    let dir_of = |c: std::process::Child| {
        let out = c.wait_with_output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let dir = text
            .lines()
            .find_map(|l| {
                l.split_once("results in ")
                    .map(|(_, d)| d.trim().to_owned())
            })
            .unwrap_or_else(|| panic!("no results line in {text}"));
        std::path::PathBuf::from(dir)
    };
    let (da, db) = (dir_of(a), dir_of(b));
    let both_done = [&da, &db]
        .iter()
        .all(|d| d.join("eval/highway-fast/metrics.json").is_file());
    let _ = std::fs::remove_dir_all(&da);
    let _ = std::fs::remove_dir_all(&db);
    assert_ne!(da, db);
    assert!(both_done);
}

#[test]
fn idle_and_random_stand_beside_every_result_computed_once_and_kept() {
    let d = tempfile::tempdir().unwrap();
    // Seven episodes: a key no other test uses, so the kept files below are this test's.
    let main = |out: &str, extra: &[&str]| {
        common::pinned_bin_own_cache()
            .args(["--net", "highway-fast", "--steps", "100", "--episodes", "7"])
            .args(["--dqn", "learning_starts=50"])
            .args(extra)
            .arg("--out")
            .arg(d.path().join(out))
            .output()
            .unwrap()
    };
    let r = main("a", &[]);
    common::ok(&r);
    let stdout = String::from_utf8_lossy(&r.stdout);
    for row in [
        "| highway-fast | rl |",
        "| highway-fast | idle (baseline) |",
        "| highway-fast | random (baseline) |",
        "| highway-fast | sumo (baseline) |",
    ] {
        assert!(stdout.contains(row), "{row} not in {stdout}");
    }
    assert!(
        stdout.contains("highway-fast: rl SR") && stdout.contains("SUMO's driver 1.00 at"),
        "no verdict with SUMO's driver in {stdout}"
    );
    // summary.md and report.html open with the verdict.
    let md = std::fs::read_to_string(d.path().join("a/summary.md")).unwrap();
    assert!(md.starts_with("highway-fast: rl SR"), "{md}");
    let html = std::fs::read_to_string(d.path().join("a/report.html")).unwrap();
    let verdict = html
        .find("class=\"verdict\"")
        .expect("no verdict in report.html");
    assert!(verdict < html.find("<h2>Metrics").unwrap());
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let eval = d.path().join("a/eval/highway-fast");
    let b = read(&eval.join("baselines.json"));
    // The same episodes as an IDLE evaluation of its own.
    let idle = common::idle_eval(7)
        .arg("--out")
        .arg(d.path().join("idle"))
        .output()
        .unwrap();
    common::ok(&idle);
    let own = read(&d.path().join("idle/eval/highway-fast/metrics.json"));
    for k in ["success_rate", "mean_return", "speed_score", "mean_length"] {
        assert_eq!(b["agents"]["idle"][k], own[k], "{k}");
    }
    assert!(!d
        .path()
        .join("idle/eval/highway-fast/baselines.json")
        .exists());
    assert!(html.contains("idle (baseline)") && html.contains("random (baseline)"));
    assert!(html.contains("sumo (baseline)"));
    assert!(b["kept_in"]["sumo"].is_string(), "{b}");
    // Kept inside --out, and reused: a mark put into the kept file shows in the next run
    // there (`--overwrite` keeps the cache) and in one naming the cache.
    let cache = d.path().join("a/baseline-cache");
    let kept = std::path::PathBuf::from(b["kept_in"]["idle"].as_str().unwrap());
    assert!(kept.starts_with(&cache), "{kept:?}");
    let mut k = read(&kept);
    k["metrics"]["mean_return"] = serde_json::json!(-123.5);
    std::fs::write(&kept, k.to_string()).unwrap();
    let r = main("a", &["--overwrite"]);
    common::ok(&r);
    assert!(String::from_utf8_lossy(&r.stdout).contains("-123.50"));
    let r = main("b", &["--baseline-cache", cache.to_str().unwrap()]);
    common::ok(&r);
    assert!(String::from_utf8_lossy(&r.stdout).contains("-123.50"));
    assert!(!d.path().join("b/baseline-cache").exists());
    let r = main("c", &["--no-baselines"]);
    common::ok(&r);
    assert!(!d.path().join("c/eval/highway-fast/baselines.json").exists());
    assert!(!String::from_utf8_lossy(&r.stdout).contains("(baseline)"));
}

#[test]
fn continued_traffic_with_no_gap_for_the_ego_goes_on_with_fresh_traffic() {
    // One insertion attempt on dense highway: the running traffic soon leaves no gap (the
    // training used to stop there, after about 60 steps, with "could not insert the ego").
    let d = tempfile::tempdir().unwrap();
    let env = d.path().join("env.toml");
    std::fs::write(&env, "[ego]\ninsert_attempts = 1\n").unwrap();
    let out = common::pinned_bin()
        .args(["train", "--net", "highway", "--steps", "1500", "-q"])
        .args(["--train-resets", "continue"])
        .arg("--env-config")
        .arg(&env)
        .arg("--out")
        .arg(d.path().join("run"))
        .output()
        .unwrap();
    common::ok(&out);
    assert_eq!(common::model_json(&d.path().join("run"))["steps"], 1500);
}

#[test]
fn the_policy_is_the_best_snapshot_on_validation_episodes_and_evaluation_reads_it() {
    let d = tempfile::tempdir().unwrap();
    let train = |dir: &Path, extra: &[&str]| {
        let out = common::pinned_bin()
            .args(["train", "--net", "highway-fast", "--steps", "600"])
            .args(["--dqn", "learning_starts=100", "--dqn", "select_every=200"])
            .args(["--dqn", "select_episodes=3"])
            .args(extra)
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap();
        common::ok(&out);
    };
    train(d.path(), &["--dqn", "select_candidates=4"]);
    let sel: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("selection.json")).unwrap()).unwrap();
    assert_eq!(sel["episodes"], 3);
    assert_eq!(sel["first_seed"], 500_000, "no evaluation episode's seed");
    let cands = sel["candidates"].as_array().unwrap();
    let steps: Vec<u64> = cands.iter().map(|c| c["step"].as_u64().unwrap()).collect();
    assert_eq!(
        steps,
        [200, 400, 600],
        "the last snapshots, ending at the final step"
    );
    // The choice is the highest success rate, then speed score, then the later step.
    let key = |c: &serde_json::Value| {
        let f = |k: &str| c[k].as_f64().unwrap();
        (
            f("success_rate"),
            f("speed_score"),
            c["step"].as_u64().unwrap(),
        )
    };
    let best = cands
        .iter()
        .max_by(|a, b| key(a).partial_cmp(&key(b)).unwrap())
        .unwrap();
    let chosen = sel["chosen"].as_u64().unwrap();
    assert_eq!(best["step"].as_u64(), Some(chosen), "{sel}");
    let snapshot = d
        .path()
        .join(format!("candidates/step-{chosen}.safetensors"));
    let policy = std::fs::read(d.path().join("policy.safetensors")).unwrap();
    assert_eq!(policy, std::fs::read(&snapshot).unwrap());
    // The final snapshot is the checkpoint's weights (training is the same either way).
    let last = std::fs::read(d.path().join("candidates/step-600.safetensors")).unwrap();
    let model = sumo_llm_rl::agent::train::load_policy(
        &d.path().join("model.safetensors"),
        &sumo_llm_rl::env::ObsMode::Paper.into(),
    )
    .unwrap();
    let final_snapshot = sumo_llm_rl::agent::train::load_policy(
        &d.path().join("candidates/step-600.safetensors"),
        &sumo_llm_rl::env::ObsMode::Paper.into(),
    )
    .unwrap();
    let q = |m: &sumo_llm_rl::agent::dqn::Dqn| m.q().q_values(&[0.5, 1.0, 0.3, 0.7], m.device());
    assert_eq!(q(&model).unwrap(), q(&final_snapshot).unwrap());
    assert!(!last.is_empty());
    // Evaluating the run's directory evaluates the chosen snapshot.
    let e = tempfile::tempdir().unwrap();
    let of_dir = common::eval_model(d.path(), "highway-fast", 3, &e.path().join("a"));
    let of_snapshot = common::eval_model(&snapshot, "highway-fast", 3, &e.path().join("b"));
    assert_eq!(of_dir["success_rate"], of_snapshot["success_rate"]);
    assert_eq!(of_dir["mean_return"], of_snapshot["mean_return"]);
    // What the directory is read as is policy.safetensors, whichever candidate it holds.
    let first = d.path().join("candidates/step-200.safetensors");
    std::fs::copy(&first, d.path().join("policy.safetensors")).unwrap();
    let load = |p: &Path| {
        sumo_llm_rl::agent::train::load_policy(p, &sumo_llm_rl::env::ObsMode::Paper.into()).unwrap()
    };
    assert_ne!(
        q(&load(&first)).unwrap(),
        q(&model).unwrap(),
        "200 steps apart"
    );
    assert_eq!(q(&load(d.path())).unwrap(), q(&load(&first)).unwrap());
    // Off (both profiles' default), the policy is the final weights: no snapshots, no choice.
    let p = tempfile::tempdir().unwrap();
    train(p.path(), &[]);
    assert!(!p.path().join("candidates").exists());
    assert!(!p.path().join("selection.json").exists());
}

#[test]
fn the_kinematics_observation_trains_a_sixteen_value_network_that_only_it_evaluates() {
    let d = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let ours = std::fs::read_to_string(root.join("configs/env.toml")).unwrap();
    let env = d.path().join("env.toml");
    let wide = ours.replacen("[observation]\n", "[observation]\nkinematics = true\n", 1);
    std::fs::write(&env, wide).unwrap();
    let run = d.path().join("run");
    let out = common::pinned_bin()
        .args(["train", "--net", "highway-fast", "--steps", "600"])
        .arg("--env-config")
        .arg(&env)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    common::ok(&out);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["config"]["obs_dim"], 16);
    let eval = |env_config: Option<&Path>| {
        let mut cmd = common::pinned_bin();
        cmd.args(["eval", "--net", "highway-fast", "--episodes", "2"])
            .args(["--no-baselines", "--model"])
            .arg(&run)
            .arg("--out")
            .arg(d.path().join("eval"))
            .arg("--overwrite");
        if let Some(e) = env_config {
            cmd.arg("--env-config").arg(e);
        }
        cmd.output().unwrap()
    };
    let out = eval(Some(&env));
    common::ok(&out);
    let m: serde_json::Value = serde_json::from_slice(
        &std::fs::read(d.path().join("eval/eval/highway-fast/metrics.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(m["episodes"], 2);
    // Under the paper's four values the network would read twelve zeros: refused, by name.
    let out = eval(None);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("takes 16") && e.contains("kinematics"), "{e}");
}
