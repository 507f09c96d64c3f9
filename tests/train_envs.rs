//! Training on many environments at once (`--envs N`) on real SUMO: one environment through
//! the vector code gives the bytes of the single-environment loop (which `--envs 1` runs), two
//! are deterministic and write what a resume needs, and what cannot run is refused by name.

use crate::common;

use std::path::Path;

use indicatif::ProgressBar;
use sumo_llm_rl::agent::dqn::{Dqn, DqnConfig};
use sumo_llm_rl::agent::train::{self, EnvAdapter, TrainResets, VecEnvAdapter};
use sumo_llm_rl::env::vector;

const SEED: u64 = 42;

fn weights(dqn: &Dqn, dir: &Path, name: &str) -> Vec<u8> {
    let path = dir.join(name);
    dqn.save_weights(&path).unwrap();
    std::fs::read(path).unwrap()
}

/// The same seeded training through the single-environment loop and through a vector of one:
/// the same episodes and the same weights, byte for byte.
fn single_and_vector_of_one(cfg: DqnConfig, resets: TrainResets, steps: u64) {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::scenario("highway-fast");
    let mut env = common::traci_env(&scenario, SEED);
    let mut single = Dqn::new(cfg.clone()).unwrap();
    let mut adapter = EnvAdapter::with_resets(&mut env, SEED, resets);
    let hidden = ProgressBar::hidden();
    let a = train::train(&mut single, &mut adapter, steps, None, &hidden).unwrap();
    drop(env);

    let spec = common::traci_vec_spec(scenario);
    let mut v = VecEnvAdapter::new(vector::launch(spec, 1, SEED).unwrap(), SEED, resets);
    let mut vec1 = Dqn::new(cfg).unwrap();
    let b = train::train_vec(&mut vec1, &mut v, steps, None, &hidden).unwrap();
    assert!(a.episodes.len() > 10, "{} episodes", a.episodes.len());
    assert_eq!(a.episodes, b.episodes, "{resets:?}: the episodes");
    assert_eq!(single.gradient_steps(), vec1.gradient_steps());
    assert!(single.gradient_steps() > 0);
    assert_eq!(
        weights(&single, dir.path(), "a.safetensors"),
        weights(&vec1, dir.path(), "b.safetensors"),
        "{resets:?}: the weights"
    );
}

#[test]
fn one_environment_through_the_vector_trains_the_same_bytes_as_without() {
    let cfg = DqnConfig {
        learning_starts: 200,
        ..DqnConfig::default()
    };
    single_and_vector_of_one(cfg.clone(), TrainResets::Seeded, 700);
    let overlap = DqnConfig {
        overlap: true,
        ..cfg
    };
    single_and_vector_of_one(overlap, TrainResets::Continue, 700);
}

/// `train` on highway-fast with `--envs envs` for `steps` steps, and `extra`.
fn train(dir: &Path, (envs, steps): (&str, &str), extra: &[&str]) -> std::process::Output {
    common::bin()
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .args([
            "--quiet",
            "train",
            "--net",
            "highway-fast",
            "--steps",
            steps,
        ])
        .args(["--dqn", "learning_starts=200", "--checkpoint-every", "300"])
        .args(["--train-resets", "seeded", "--envs", envs])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap()
}

const TWO: (&str, &str) = ("2", "800");

#[test]
fn two_environments_train_deterministically_and_resume_only_as_two() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    common::ok(&train(a.path(), TWO, &[]));
    common::ok(&train(b.path(), TWO, &[]));
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(a.path(), "train.csv"), read(b.path(), "train.csv"));
    assert_eq!(
        read(a.path(), "model.safetensors"),
        read(b.path(), "model.safetensors")
    );
    let meta: serde_json::Value = serde_json::from_slice(&read(a.path(), "model.json")).unwrap();
    assert_eq!(meta["envs"], 2);
    assert_eq!(meta["steps"], 800);
    let config = String::from_utf8(read(a.path(), "config.toml")).unwrap();
    assert!(config.contains("envs = 2"), "{config}");
    // Two streams of episodes: one environment's follow each other (each begins where the
    // one before ended), two environments' overlap; every one ends on a whole vector step.
    let rows = train::read_train_csv(&a.path().join("train.csv")).unwrap();
    assert!(rows.len() > 10, "{} episodes", rows.len());
    let overlapping = rows
        .windows(2)
        .filter(|w| w[1].end_step - u64::from(w[1].length) < w[0].end_step)
        .count();
    assert!(overlapping > 0, "episodes one after another: {rows:?}");
    assert!(rows.iter().all(|r| r.end_step % 2 == 0));
    assert!(rows.iter().enumerate().all(|(i, r)| r.episode == i as u64));

    // A resume asks for the checkpoint's number of environments.
    let o = train(a.path(), ("1", "1000"), &["--resume"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "resumed with another --envs");
    assert!(
        err.contains("--envs 2") && err.contains("--envs 1"),
        "{err}"
    );
    common::ok(&train(a.path(), ("2", "1000"), &["--resume"]));
    let meta: serde_json::Value = serde_json::from_slice(&read(a.path(), "model.json")).unwrap();
    assert_eq!(meta["steps"], 1000);
    assert!(
        train::read_train_csv(&a.path().join("train.csv"))
            .unwrap()
            .len()
            > rows.len()
    );
}

#[test]
fn what_many_environments_cannot_do_is_refused_by_flag() {
    let d = tempfile::tempdir().unwrap();
    for (args, extra, needle) in [
        (TWO, &["--gui"][..], "--gui"),
        (
            TWO,
            &["--agent", "llm", "--llm", "ollama:x"][..],
            "llm agent does not train",
        ),
        (("2", "801"), &[][..], "multiple of 2"),
        (("0", "800"), &[][..], "--envs 0"),
    ] {
        let o = train(d.path(), args, extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?} was accepted");
        assert!(
            err.contains("--envs") && err.contains(needle),
            "{extra:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // libsumo on N environments is a worker process each (tests/libsumo.rs); a build without
    // libsumo says so, naming the worker.
    if !cfg!(feature = "libsumo") {
        let o = train(d.path(), TWO, &["--backend", "libsumo"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{err}");
        assert!(
            err.contains("simulator worker 0") && err.contains("--features libsumo"),
            "{err}"
        );
    }
}

#[test]
fn a_resumed_training_continues_the_seed_sequence_where_it_left_off() {
    // Episode k of a training is always the same traffic, whether the process began at 0 or
    // resumed after k episodes; a resume never replays episode 0's.
    let scenario = common::scenario("highway-fast");
    let start = || common::traci_env(&scenario, SEED);
    use sumo_llm_rl::agent::train::RlEnv;
    for resets in [TrainResets::Seeded, TrainResets::Continue] {
        let mut env = start();
        let mut fresh = EnvAdapter::with_resets(&mut env, SEED, TrainResets::Seeded);
        let first: Vec<_> = (0..4).map(|_| fresh.reset().unwrap()).collect();
        assert_ne!(first[0], first[3]);
        let mut env = start();
        let mut resumed = EnvAdapter::with_resets(&mut env, SEED, resets).resumed_after(3);
        assert_eq!(resumed.reset().unwrap(), first[3], "{resets:?}");
        assert_eq!(resumed.episodes_started(), vec![4]);
    }
}
