//! Many environments at once on real SUMO: the vector env against single envs with the same
//! seeds (same-step autoreset included), and `eval --jobs` against `--jobs 1`.

use crate::common;

use common::{bin, pinned_home};
use sumo_llm_rl::env::vector::{self, VecEnvSpec};
use sumo_llm_rl::env::{Action, Env, EnvConfig, StartKind};
use sumo_llm_rl::sim::Backend;

/// Environment `i`'s action at vector step `t`: all five, differently per environment.
fn action(t: usize, i: usize) -> Action {
    Action::ALL[(t + 2 * i) % Action::ALL.len()]
}

#[test]
fn the_vector_env_equals_single_envs_with_the_same_seeds() {
    let (n, seed, steps) = (2usize, 7u64, 36usize);
    let scenario = common::scenario("highway-fast");
    let spec = VecEnvSpec {
        backend: Backend::Traci,
        sumo: common::sumo().clone(),
        scenario: scenario.clone(),
        cfg: EnvConfig::default(),
        start: StartKind::Main,
        log: None,
    };
    let mut v = vector::launch(spec, n, seed).unwrap();
    let first = v.reset().unwrap();
    let mut outs = Vec::new();
    for t in 0..steps {
        let actions: Vec<Action> = (0..n).map(|i| action(t, i)).collect();
        outs.push(v.step(&actions).unwrap());
    }
    drop(v);
    for (i, first) in first.iter().enumerate() {
        let sim =
            sumo_llm_rl::sim::start(Backend::Traci, common::sumo(), &scenario, 1, false).unwrap();
        let mut env =
            Env::new(sim, scenario.clone(), EnvConfig::default(), StartKind::Main).unwrap();
        let mut ep_seed = seed + i as u64;
        let r = env.reset(ep_seed).unwrap();
        assert_eq!(r.observation, first.observation, "env {i}: first reset");
        let mut ended = 0;
        for (t, out) in outs.iter().enumerate() {
            let single = env.step(action(t, i)).unwrap();
            let info = &out.infos[i];
            assert_eq!(single.record, info.record, "env {i}, step {t}");
            assert_eq!(single.reward, out.rewards[i], "env {i}, step {t}");
            assert_eq!(single.done, info.termination, "env {i}, step {t}");
            let time_limit = single.done == Some(sumo_llm_rl::env::Termination::TimeLimit);
            assert_eq!(out.truncated[i], time_limit, "env {i}, step {t}");
            assert_eq!(out.terminated[i], single.done.is_some() && !time_limit);
            if single.done.is_none() {
                assert_eq!(out.observations[i], single.observation, "env {i}, step {t}");
                assert!(info.final_observation.is_none() && info.reset.is_none());
                continue;
            }
            // Same-step autoreset: the finished episode's last observation in the info, the
            // next episode (seed + i + N) already begun in the returned observation.
            ended += 1;
            assert_eq!(
                info.final_observation,
                Some(single.observation),
                "env {i}, step {t}"
            );
            ep_seed += n as u64;
            let r = env.reset(ep_seed).unwrap();
            assert_eq!(info.reset.as_ref().and_then(|r| r.seed), Some(ep_seed));
            assert_eq!(
                out.observations[i], r.observation,
                "env {i}, reset at step {t}"
            );
        }
        assert!(
            ended >= 1,
            "env {i}: {steps} steps of 30-step episodes end one"
        );
    }
}

/// Workers of a vector in worker processes are the binary under test (`sim-worker`).
fn binary_workers() {
    sumo_llm_rl::sim::remote::set_worker_command(sumo_llm_rl::sim::remote::WorkerCommand {
        program: env!("CARGO_BIN_EXE_sumo-llm-rl").into(),
        args: vec!["sim-worker".into()],
    });
}

#[test]
fn environments_in_worker_processes_step_exactly_as_in_threads() {
    // The libsumo vector's path (the whole environment in a worker, one message a step) on
    // TraCI, so that it runs without libsumo: the same steps, records and resets.
    binary_workers();
    let spec = common::traci_vec_spec(common::scenario("highway-fast"));
    let run = |workers: bool| {
        let mut v = vector::launch_with(spec.clone(), 2, 5, workers).unwrap();
        let first = v.reset().unwrap();
        let steps: Vec<_> = (0..40)
            .map(|t| v.step(&[action(t, 0), action(t, 1)]).unwrap())
            .collect();
        (first, steps)
    };
    let (remote, local) = (run(true), run(false));
    let resets = remote
        .1
        .iter()
        .flat_map(|s| &s.infos)
        .filter(|i| i.reset.is_some());
    assert!(
        resets.count() >= 2,
        "40 steps of 30-step episodes reset each"
    );
    assert_eq!(remote.0, local.0, "first resets");
    for (t, (a, b)) in remote.1.iter().zip(&local.1).enumerate() {
        assert_eq!(a, b, "vector step {t}");
    }
}

#[test]
fn a_libsumo_vector_without_the_feature_names_its_worker_and_an_empty_one_is_refused() {
    let spec = VecEnvSpec {
        backend: Backend::Libsumo,
        sumo: common::sumo().clone(),
        scenario: common::scenario("highway-fast"),
        cfg: EnvConfig::default(),
        start: StartKind::Main,
        log: None,
    };
    // Each environment of a libsumo vector is a worker process (the binary); this build of
    // it has no libsumo, which the error says, naming the worker. With the feature,
    // tests/libsumo.rs runs the vector for real.
    if !cfg!(feature = "libsumo") {
        binary_workers();
        let e = vector::launch(spec.clone(), 2, 0)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("simulator worker") && e.contains("--features libsumo"),
            "{e}"
        );
    }
    let spec = VecEnvSpec {
        backend: Backend::Traci,
        ..spec
    };
    let e = vector::launch(spec, 0, 0).err().unwrap().to_string();
    assert!(e.contains("at least one"), "{e}");
}

fn eval_random(jobs: &str) -> tempfile::TempDir {
    let out = tempfile::tempdir().unwrap();
    common::run(
        bin()
            .args([
                "--net",
                "highway-fast",
                "--agent",
                "random",
                "--episodes",
                "4",
                "--quiet",
            ])
            .arg("--sumo-home")
            .arg(pinned_home())
            .arg("--out")
            .arg(out.path())
            .args(["eval", "--jobs", jobs]),
    );
    out
}

#[test]
fn eval_with_two_jobs_writes_the_same_results_as_one() {
    let one = eval_random("1");
    let two = eval_random("2");
    for file in ["episodes.csv", "metrics.json"] {
        let a = std::fs::read(one.path().join("eval/highway-fast").join(file)).unwrap();
        let b = std::fs::read(two.path().join("eval/highway-fast").join(file)).unwrap();
        assert!(a == b, "{file} differs between --jobs 1 and --jobs 2");
    }
    let csv = std::fs::read_to_string(one.path().join("eval/highway-fast/episodes.csv")).unwrap();
    let episodes: std::collections::BTreeSet<&str> = csv
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').next())
        .collect();
    assert_eq!(episodes.len(), 4, "{episodes:?}");
}

#[test]
fn eval_jobs_out_of_range_or_with_the_llm_agent_are_refused() {
    for (args, want) in [
        (vec!["--agent", "random", "eval", "--jobs", "0"], "--jobs 0"),
        (vec!["--agent", "llm", "eval", "--jobs", "2"], "llm agent"),
        (
            vec![
                "--agent",
                "random",
                "--backend",
                "libsumo",
                "eval",
                "--jobs",
                "2",
            ],
            "--backend traci",
        ),
    ] {
        let out = bin()
            .args(["--net", "highway-fast", "--no-provision"])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(want),
            "{args:?}: {err}"
        );
    }
}

/// Records of a seeded episode on `env`, all five actions in turn.
fn scripted_episode(env: &mut Env, seed: u64) -> Vec<sumo_llm_rl::env::StepRecord> {
    env.reset(seed).unwrap();
    let mut recs = Vec::new();
    loop {
        let mut rec = env.step(action(recs.len(), 0)).unwrap().record;
        // The environment's own episode count differs by construction.
        rec.episode = 0;
        let done = rec.done.is_some();
        recs.push(rec);
        if done {
            return recs;
        }
    }
}

#[test]
fn a_seed_gives_the_same_episode_whatever_its_sumo_ran_before() {
    let s = common::scenario("highway-fast");
    let env = || {
        let sim = sumo_llm_rl::sim::start(Backend::Traci, common::sumo(), &s, 1, false).unwrap();
        Env::new(sim, s.clone(), EnvConfig::default(), StartKind::Main).unwrap()
    };
    let mut used = env();
    scripted_episode(&mut used, 0);
    let after_another = scripted_episode(&mut used, 1);
    let fresh = scripted_episode(&mut env(), 1);
    assert_eq!(after_another, fresh);
}
