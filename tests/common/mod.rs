//! Shared test helpers: the SUMO under test and the shipped scenarios.
//!
//! The SUMO under test is chosen explicitly, never taken from `PATH`: the pinned 1.28 in the
//! project's `.venv` (provisioned by the same code the binary uses), or the installation named
//! by `SUMO_UNDER_TEST` (a SUMO home, a bin directory or a `sumo` binary; `.ci/run` sets it to
//! Debian's 1.15 for a second pass of the TraCI tests).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use sumo_llm_rl::provision::{self, Origin, SumoInstall};
use sumo_llm_rl::scenario::Scenario;
use sumo_llm_rl::traci::{launch, Client, SumoProcess, VehicleSpec};

/// The binary under test, with the baselines of every test in one cache (each test's own
/// `--out` would compute them again; `bin_own_cache` for a test of the cache's place).
pub fn bin() -> std::process::Command {
    let mut c = bin_own_cache();
    c.arg("--baseline-cache")
        .arg(Path::new(env!("CARGO_TARGET_TMPDIR")).join("baseline-cache"));
    c
}

/// A run directory's checkpoint description, `model.json`.
pub fn model_json(run: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(run.join("model.json")).unwrap()).unwrap()
}

/// The binary under test as a user runs it.
pub fn bin_own_cache() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_sumo-llm-rl"))
}

/// The pinned SUMO's home, for `--sumo-home`.
pub fn pinned_home() -> PathBuf {
    pinned().home.clone().expect("the pinned SUMO has a home")
}

/// The binary under test on the pinned SUMO, without progress bars (the tests' shared
/// baseline cache as [`bin`]).
pub fn pinned_bin() -> std::process::Command {
    let mut c = bin();
    c.arg("--sumo-home").arg(pinned_home()).arg("--quiet");
    c
}

/// [`pinned_bin`] with the run's own baseline cache (inside its `--out`).
#[allow(dead_code)]
pub fn pinned_bin_own_cache() -> std::process::Command {
    let mut c = bin_own_cache();
    c.arg("--sumo-home").arg(pinned_home()).arg("--quiet");
    c
}

/// `eval --agent idle` on highway-fast for `episodes` episodes with the pinned SUMO (the
/// caller adds `--out` and anything else).
#[allow(dead_code)]
pub fn idle_eval(episodes: u32) -> std::process::Command {
    let mut c = pinned_bin();
    c.args([
        "eval",
        "--agent",
        "idle",
        "--net",
        "highway-fast",
        "--episodes",
    ])
    .arg(episodes.to_string());
    c
}

/// Evaluates the checkpoint `model` on `net` for `episodes` episodes into `out` with the
/// pinned SUMO, and returns that net's `metrics.json`.
pub fn eval_model(model: &Path, net: &str, episodes: u32, out: &Path) -> serde_json::Value {
    let o = pinned_bin()
        .args(["eval", "--model"])
        .arg(model)
        .args(["--eval-nets", net, "--episodes", &episodes.to_string()])
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    ok(&o);
    let path = out.join("eval").join(net).join("metrics.json");
    serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap()
}

/// Fails the test, showing the standard error, unless `out` is a success; returns that
/// standard error (progress messages and warnings).
pub fn ok(out: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    err
}

/// The backend the environment tests run on: `SUMO_LLM_RL_BACKEND=libsumo` (with
/// `--features libsumo`; run with `--test-threads 1`, libsumo being one simulation per
/// process) or traci (default).
pub fn backend() -> sumo_llm_rl::sim::Backend {
    match std::env::var("SUMO_LLM_RL_BACKEND").as_deref() {
        Ok("libsumo") => sumo_llm_rl::sim::Backend::Libsumo,
        Ok("traci" | "") | Err(_) => sumo_llm_rl::sim::Backend::Traci,
        Ok(other) => panic!("SUMO_LLM_RL_BACKEND={other:?}: expected traci or libsumo"),
    }
}

/// Runs a command, failing the test with its output if it fails; returns its standard output.
pub fn run(cmd: &mut std::process::Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every file and directory below `dir`, each directory's contents before it.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            v.extend(files_under(&p));
        }
        v.push(p);
    }
    v
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn sumo() -> &'static SumoInstall {
    static SUMO: OnceLock<SumoInstall> = OnceLock::new();
    SUMO.get_or_init(
        || match std::env::var_os("SUMO_UNDER_TEST").filter(|s| !s.is_empty()) {
            Some(p) => SumoInstall::from_path(Path::new(&p), Origin::Explicit)
                .unwrap_or_else(|e| panic!("SUMO_UNDER_TEST={}: {e}", Path::new(&p).display())),
            None => provision::pinned(&root()).unwrap_or_else(|e| panic!("pinned SUMO: {e}")),
        },
    )
}

/// The pinned 1.28 (the cross-check with Python needs its venv).
pub fn pinned() -> &'static SumoInstall {
    static SUMO: OnceLock<SumoInstall> = OnceLock::new();
    SUMO.get_or_init(|| provision::pinned(&root()).unwrap_or_else(|e| panic!("pinned SUMO: {e}")))
}

pub fn scenario(name: &str) -> Scenario {
    Scenario::load(name, &root()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The driving environment on `scenario` over TraCI, default settings and start, its SUMO
/// seeded with `seed` (what `--envs 1` trains on).
pub fn traci_env(scenario: &Scenario, seed: u64) -> sumo_llm_rl::env::Env {
    use sumo_llm_rl::env::{Env, EnvConfig, StartKind};
    let backend = sumo_llm_rl::sim::Backend::Traci;
    let sim = sumo_llm_rl::sim::start(backend, sumo(), scenario, seed, false).unwrap();
    Env::new(sim, scenario.clone(), EnvConfig::default(), StartKind::Main).unwrap()
}

/// The vector of the same environments as [`traci_env`] (no SUMO log).
pub fn traci_vec_spec(scenario: Scenario) -> sumo_llm_rl::env::vector::VecEnvSpec {
    sumo_llm_rl::env::vector::VecEnvSpec {
        backend: sumo_llm_rl::sim::Backend::Traci,
        sumo: sumo().clone(),
        scenario,
        cfg: sumo_llm_rl::env::EnvConfig::default(),
        start: sumo_llm_rl::env::StartKind::Main,
        log: None,
    }
}

/// SUMO on a scenario at the end of its warm-up with the ego inserted at its configured start
/// (SUMO's own insertion, as the Python client would do it), driven by our client.
pub async fn client_with_ego(sumo: &SumoInstall, name: &str, seed: u64) -> (SumoProcess, Client) {
    let s = scenario(name);
    let mut opts = sumo_llm_rl::sim::traci::scenario_options(sumo, &s, false);
    opts.seed = seed;
    let (proc, mut c) = launch(&opts).await.unwrap();
    c.simulation_step(s.ego.episode.warmup_s).await.unwrap();
    let start = s.ego.ego.main_start();
    c.route_add("ego_route", &start.route).await.unwrap();
    let spec = VehicleSpec {
        route: "ego_route".into(),
        vtype: "ego".into(),
        depart: "now".into(),
        depart_lane: start.depart_lane.to_string(),
        depart_pos: start.depart_pos.to_string(),
        depart_speed: start.depart_speed.to_string(),
    };
    c.vehicle_add("ego", &spec).await.unwrap();
    for _ in 0..600 {
        c.simulation_step(0.0).await.unwrap();
        if c.departed_ids().await.unwrap().iter().any(|v| v == "ego") {
            return (proc, c);
        }
    }
    panic!("{name}: the ego was not inserted within 600 steps");
}

pub mod llm;
pub mod reference;

/// Fails if `needle` is in any of `outputs` or in any file under `dir` (recursively).
#[allow(dead_code)]
pub fn assert_nowhere(dir: &Path, outputs: &[&[u8]], needle: &str) {
    let has = |b: &[u8]| b.windows(needle.len()).any(|w| w == needle.as_bytes());
    for (i, o) in outputs.iter().enumerate() {
        assert!(
            !has(o),
            "{needle:?} in output {i}: {}",
            String::from_utf8_lossy(o)
        );
    }
    let mut files = 0;
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                files += 1;
                assert!(
                    !has(&std::fs::read(&p).unwrap()),
                    "{needle:?} in {}",
                    p.display()
                );
            }
        }
    }
    assert!(files > 0, "no files under {}", dir.display());
}
