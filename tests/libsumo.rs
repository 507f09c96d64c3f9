//! The libsumo backend (`--features libsumo`) against the TraCI backend: the same seed and the
//! same actions give identical per-step records, resets from saved states and continued resets
//! included, for the first simulation of a process. (Some of SUMO's global state survives
//! reloads within a process, so a later libsumo simulation in the same process can differ from
//! a fresh TraCI child while staying deterministic; the sweep runs every training and
//! evaluation in its own process.) The rest of the environment tests run on libsumo with
//! `SUMO_LLM_RL_BACKEND=libsumo cargo test --features libsumo --test env -- --test-threads 1`
//! (`.ci/run` does).
#![cfg(feature = "libsumo")]

mod common;

use sumo_llm_rl::env::{Action, Env, EnvConfig, StartKind, StepRecord};
use sumo_llm_rl::sim::Backend;

fn records(backend: Backend, net: &str) -> (Vec<StepRecord>, &'static str) {
    let s = common::scenario(net);
    let sim = sumo_llm_rl::sim::start(backend, common::pinned(), &s, 1, false).unwrap();
    let name = sim.info().backend;
    let mut env = Env::new(sim, s, EnvConfig::default(), StartKind::Main).unwrap();
    let actions = [
        Action::Faster,
        Action::Idle,
        Action::LaneLeft,
        Action::Faster,
        Action::LaneRight,
        Action::Slower,
        Action::Idle,
    ];
    let mut out = Vec::new();
    // Two seeded episodes (the second of seed 4 from its saved state) and a continued one.
    for (k, seed) in [Some(4), Some(9), Some(4), None].into_iter().enumerate() {
        match seed {
            Some(s) => env.reset(s).unwrap(),
            None => env.reset_continue().unwrap(),
        };
        for a in actions.iter().cycle().skip(k).take(25) {
            let o = env.step(*a).unwrap();
            out.push(o.record);
            if o.done.is_some() {
                break;
            }
        }
    }
    (out, name)
}

#[test]
fn libsumo_matches_traci_and_runs_one_simulation_and_scenario_per_process() {
    // Everything in-process happens in this one test, in this order: the records must come
    // from the first libsumo simulation of the process.
    for net in ["highway-fast"] {
        let (lib, name) = records(Backend::Libsumo, net);
        assert_eq!(name, "libsumo");
        let (tcp, name) = records(Backend::Traci, net);
        assert_eq!(name, "traci");
        assert!(lib.len() > 40, "{net}: {} steps", lib.len());
        // libsumo advances a policy step in one call and must still stop at the SUMO step of
        // a collision, as TraCI's per-step frames do.
        assert!(
            lib.iter().any(|r| r.collision),
            "{net}: no collision to compare"
        );
        assert_eq!(lib.len(), tcp.len(), "{net}");
        for (i, (a, b)) in lib.iter().zip(&tcp).enumerate() {
            assert_eq!(a, b, "{net}: step {i} differs");
        }
    }

    let s = common::scenario("highway-fast");
    let first = sumo_llm_rl::sim::start(Backend::Libsumo, common::pinned(), &s, 1, false);
    let second = sumo_llm_rl::sim::start(Backend::Libsumo, common::pinned(), &s, 1, false);
    let e = second.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(first.is_ok(), "{:?}", first.err().map(|e| e.to_string()));
    assert!(e.contains("one simulation per process"), "{e}");
    // Once the first is gone, a new one starts.
    drop(first);
    assert!(sumo_llm_rl::sim::start(Backend::Libsumo, common::pinned(), &s, 2, false).is_ok());
    // Another scenario in the same process is refused, naming both.
    let other = common::scenario("merge");
    let e = sumo_llm_rl::sim::start(Backend::Libsumo, common::pinned(), &other, 1, false)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        e.contains("one scenario per process") && e.contains("merge"),
        "{e}"
    );
}

fn run_bin(args: &[&str], backend: &str, out: &std::path::Path) {
    let r = common::bin()
        .args(args)
        .args(["--backend", backend, "--quiet"])
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{backend}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
}

#[test]
fn training_and_evaluation_match_across_backends_in_fresh_processes() {
    let d = tempfile::tempdir().unwrap();
    let train = [
        "train",
        "--net",
        "merge",
        "--steps",
        "400",
        "--dqn",
        "learning_starts=100",
        "--checkpoint-every",
        "0",
    ];
    let eval = |net: &'static str| ["eval", "--agent", "random", "--net", net, "--episodes", "3"];
    for b in ["libsumo", "traci"] {
        run_bin(&train, b, &d.path().join(format!("train-{b}")));
        // highway: the policy steps advanced in one call; merge: every step watched near the
        // ramp and the goal.
        for net in ["highway-fast", "highway", "merge"] {
            run_bin(&eval(net), b, &d.path().join(format!("eval-{net}-{b}")));
        }
    }
    let read = |p: &str| std::fs::read(d.path().join(p)).unwrap();
    // Fresh training traffic over 400 steps, exploration and learning: the same episodes and the
    // same weights.
    assert_eq!(
        read("train-libsumo/train.csv"),
        read("train-traci/train.csv")
    );
    assert_eq!(
        read("train-libsumo/model.safetensors"),
        read("train-traci/model.safetensors")
    );
    for net in ["highway-fast", "highway", "merge"] {
        assert_eq!(
            read(&format!("eval-{net}-libsumo/eval/{net}/episodes.csv")),
            read(&format!("eval-{net}-traci/eval/{net}/episodes.csv")),
            "{net}"
        );
    }
    // SUMO's warnings (random actions on merge collide) reach the run's log on both backends,
    // the same ones: libsumo's error log, emptied by SUMO at every reload, loses nothing and
    // repeats nothing.
    let warnings = |b: &str| {
        let log = String::from_utf8_lossy(&read(&format!("eval-merge-{b}/sumo.log"))).into_owned();
        let mut w: Vec<String> = log
            .lines()
            .filter(|l| l.starts_with("Warning:"))
            .map(str::to_owned)
            .collect();
        w.sort();
        w
    };
    let libsumo = warnings("libsumo");
    assert!(
        libsumo.iter().any(|l| l.contains("collision")),
        "{libsumo:?}"
    );
    assert_eq!(libsumo, warnings("traci"));
    let m: serde_json::Value = serde_json::from_slice(&read(
        "eval-highway-fast-libsumo/eval/highway-fast/metrics.json",
    ))
    .unwrap();
    assert_eq!(m["backend"], "libsumo");
}

/// Tests that count this process's workers run one at a time.
static WORKERS: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Workers of a libsumo vector are the binary under test (`sim-worker`), built with libsumo.
fn binary_workers() {
    sumo_llm_rl::sim::remote::set_worker_command(sumo_llm_rl::sim::remote::WorkerCommand {
        program: env!("CARGO_BIN_EXE_sumo-llm-rl").into(),
        args: vec!["sim-worker".into()],
    });
}

fn vec_spec(backend: Backend) -> sumo_llm_rl::env::vector::VecEnvSpec {
    sumo_llm_rl::env::vector::VecEnvSpec {
        backend,
        ..common::traci_vec_spec(common::scenario("highway-fast"))
    }
}

/// Every vector step of `n` environments over `steps` steps of a fixed action pattern.
fn vector_run(backend: Backend, n: usize, steps: usize) -> Vec<sumo_llm_rl::env::vector::VecStep> {
    let mut v = sumo_llm_rl::env::vector::launch(vec_spec(backend), n, 11).unwrap();
    v.reset().unwrap();
    (0..steps)
        .map(|t| {
            let a: Vec<Action> = (0..n).map(|i| Action::ALL[(t * 3 + i) % 5]).collect();
            v.step(&a).unwrap()
        })
        .collect()
}

#[test]
fn a_libsumo_vector_of_worker_processes_gives_the_traci_vectors_records() {
    let _one = WORKERS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    binary_workers();
    // 70 steps of 30-step episodes: every environment resets (autoreset) at least twice.
    let (lib, tra) = (
        vector_run(Backend::Libsumo, 3, 70),
        vector_run(Backend::Traci, 3, 70),
    );
    let resets: usize = lib
        .iter()
        .flat_map(|s| &s.infos)
        .filter(|i| i.reset.is_some())
        .count();
    assert!(resets >= 6, "{resets} resets");
    for (t, (a, b)) in lib.iter().zip(&tra).enumerate() {
        assert_eq!(a, b, "vector step {t}");
    }
}

/// The pids of the processes whose parent is `parent` and whose command line holds `needle`.
fn children(parent: u32, needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
        // pid (comm) state ppid ...
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        let cmd = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
        if ppid == Some(parent) && String::from_utf8_lossy(&cmd).contains(needle) {
            out.push(pid);
        }
    }
    out
}

#[test]
fn a_dead_worker_is_an_error_naming_it() {
    let _one = WORKERS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    binary_workers();
    let mut v = sumo_llm_rl::env::vector::launch(vec_spec(Backend::Libsumo), 2, 3).unwrap();
    v.reset().unwrap();
    let workers = children(std::process::id(), "sim-worker");
    assert_eq!(workers.len(), 2, "{workers:?}");
    // SAFETY: kill(2) on a process of ours.
    unsafe { libc::kill(workers[0] as i32, libc::SIGKILL) };
    let e = (0..5)
        .find_map(|_| v.step(&[Action::Idle, Action::Idle]).err())
        .unwrap()
        .to_string();
    let pid = format!("pid {}", workers[0]);
    assert!(
        e.contains("simulator worker") && e.contains("died") && e.contains(&pid),
        "{e}"
    );
}

#[test]
fn no_worker_outlives_a_killed_training() {
    let dir = tempfile::tempdir().unwrap();
    let mut train = common::pinned_bin()
        .args(["train", "--net", "highway-fast", "--backend", "libsumo"])
        .args(["--envs", "2", "--steps", "100000", "--out"])
        .arg(dir.path().join("run"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut workers = Vec::new();
    while workers.len() < 2 && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(100));
        workers = children(train.id(), "sim-worker");
    }
    assert_eq!(workers.len(), 2, "the training's workers: {workers:?}");
    train.kill().unwrap();
    train.wait().unwrap();
    let gone = |p: &u32| {
        let stat = std::fs::read_to_string(format!("/proc/{p}/stat")).unwrap_or_default();
        // Gone, or a zombie waiting for init to reap it.
        stat.is_empty()
            || stat
                .rsplit_once(')')
                .is_some_and(|(_, r)| r.trim_start().starts_with('Z'))
    };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while !workers.iter().all(gone) && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(
        workers.iter().all(gone),
        "workers alive after their parent: {workers:?}"
    );
}
