//! The Python package (`python/`, `pip install ./python`): built by maturin from PyPI into a
//! venv under `target/` that sees the reference venv's Gymnasium, Stable-Baselines3 and torch,
//! then checked by `python/tests/checks.py` against real SUMO: Gymnasium's `check_env` on the
//! three scenarios, our binary's `episodes.csv` replayed step for step, the vector env against
//! single environments, SB3's DQN through both (its models evaluated by `import-sb3` and
//! `eval`), and the libsumo backend against TraCI.
//!
//! Ignored by the README's `cargo test --release` (the wheel build alone is a release
//! compile of the crate with pyo3, minutes on a fresh clone); `.ci/run` runs them all.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The maturin the package is built with (PyPI).
const MOVIEPY: &str = "moviepy==2.2.1";
const MATURIN: &str = "maturin==1.16.0";

fn venv() -> PathBuf {
    common::root().join("target").join("python-pkg-venv")
}

/// A Python expression's value in `python`.
fn python_value(python: &Path, expr: &str) -> String {
    let out = Command::new(python)
        .args(["-c", &format!("print({expr})")])
        .output()
        .unwrap();
    common::ok(&out);
    String::from_utf8(out.stdout).unwrap().trim().to_owned()
}

/// The package's venv with maturin, made from the reference venv's interpreter and seeing its
/// packages through a `.pth` file (torch is downloaded once).
fn make_venv() -> PathBuf {
    let reference = common::reference::python();
    let dir = venv();
    let python = dir.join("bin").join("python");
    let has = |args: &[&str]| {
        python.is_file()
            && Command::new(&python)
                .args(args)
                .output()
                .is_ok_and(|o| o.status.success())
    };
    let pip_install = |spec: &str| {
        common::run(Command::new(&python).args([
            "-m",
            "pip",
            "install",
            "-q",
            "--disable-pip-version-check",
            spec,
        ]));
    };
    if !has(&["-m", "maturin", "--version"]) {
        common::run(Command::new(&reference).arg("-m").arg("venv").arg(&dir));
        pip_install(MATURIN);
    }
    // gymnasium.wrappers.RecordVideo writes its videos with moviepy (its ffmpeg from
    // imageio-ffmpeg's wheel).
    if !has(&["-c", "import moviepy"]) {
        pip_install(MOVIEPY);
    }
    let purelib = python_value(&reference, "__import__('sysconfig').get_paths()['purelib']");
    let ours = python_value(&python, "__import__('sysconfig').get_paths()['purelib']");
    std::fs::write(
        Path::new(&ours).join("reference-venv.pth"),
        format!("{purelib}\n"),
    )
    .unwrap();
    python
}

/// Builds the wheel (the workspace's `target/`, so only our crates compile) and installs it;
/// once per test process, serialised with other processes by a lock file.
fn python() -> &'static Path {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        let dir = venv();
        std::fs::create_dir_all(dir.parent().unwrap()).unwrap();
        let lock = std::fs::File::create(dir.with_extension("lock")).unwrap();
        lock.lock().unwrap();
        let python = make_venv();
        let wheels = common::root().join("target").join("python-wheels");
        let _ = std::fs::remove_dir_all(&wheels);
        let mut build = Command::new(&python);
        build
            .args(["-m", "maturin", "build", "--release", "--quiet", "-m"])
            .arg(common::root().join("python").join("Cargo.toml"))
            .arg("-i")
            .arg(&python)
            .arg("--out")
            .arg(&wheels);
        // The outer `cargo test`'s variables describe the test crate, not this build.
        for (k, _) in std::env::vars_os() {
            let k = k.to_string_lossy().into_owned();
            if k.starts_with("CARGO_") && k != "CARGO_HOME" && k != "CARGO_TARGET_DIR" {
                build.env_remove(&k);
            }
        }
        common::run(&mut build);
        let wheel = std::fs::read_dir(&wheels)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|e| e == "whl"))
            .expect("maturin wrote a wheel");
        common::run(
            Command::new(&python)
                .args(["-m", "pip", "install", "-q", "--disable-pip-version-check"])
                .args(["--no-deps", "--force-reinstall"])
                .arg(&wheel),
        );
        python
    })
}

/// Runs `checks.py COMMAND ARGS` (from outside the checkout, so the installed package is
/// imported); its JSON result.
fn check(command: &str, args: &[&Path]) -> serde_json::Value {
    let script = common::root()
        .join("python")
        .join("tests")
        .join("checks.py");
    let out = Command::new(python())
        .arg(&script)
        .arg(command)
        .args(args)
        .current_dir(std::env::temp_dir())
        .env("PYTHONWARNINGS", "ignore")
        .env("SUMO_HOME", common::pinned_home())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "checks.py {command} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    serde_json::from_str(stdout.lines().last().unwrap_or_default())
        .unwrap_or_else(|e| panic!("checks.py {command}: {e}: {stdout}"))
}

#[test]
#[ignore = "the wheel build and SB3 runs take minutes: .ci/run runs them (cargo test --release --test python_pkg -- --ignored)"]
fn check_env_spaces_seeding_and_errors() {
    let r = check("api", &[]);
    for id in ["Highway-v0", "HighwayFast-v0", "Merge-v0"] {
        assert!(r[format!("sumo_llm_rl/{id}")].as_u64().unwrap() > 0, "{r}");
    }
    // The same message as the binary's for the same mistake.
    let msg = r["unknown_net"].as_str().unwrap();
    let o = common::bin()
        .args(["eval", "--agent", "idle", "--net", "no-such-net", "--quiet"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains(msg),
        "{msg}\nvs the binary's:\n{err}"
    );
}

#[test]
#[ignore = "the wheel build and SB3 runs take minutes: .ci/run runs them (cargo test --release --test python_pkg -- --ignored)"]
fn episodes_replay_the_binarys_eval_step_for_step() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = common::pinned_bin()
        .args(["eval", "--agent", "random", "--episodes", "3"])
        .args(["--eval-nets", "highway,highway-fast,merge"])
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    common::ok(&o);
    let r = check("replay", &[&run]);
    for net in ["highway", "highway-fast", "merge"] {
        assert!(r[net].as_u64().unwrap() >= 3, "{r}");
    }
}

#[test]
#[ignore = "the wheel build and SB3 runs take minutes: .ci/run runs them (cargo test --release --test python_pkg -- --ignored)"]
fn vector_env_equals_single_envs_with_the_same_seeds() {
    let r = check("vector", &[]);
    assert!(r["episodes"].as_u64().unwrap() >= 4, "{r}");
}

#[test]
#[ignore = "the wheel build and SB3 runs take minutes: .ci/run runs them (cargo test --release --test python_pkg -- --ignored)"]
fn libsumo_backend_gives_the_traci_episode() {
    let r = check("libsumo", &[]);
    assert!(r["steps"].as_u64().unwrap() >= 1, "{r}");
    // The libsumo vector (a worker process per environment) over 70 steps, episodes ending.
    assert_eq!(r["vector_steps"].as_u64(), Some(70), "{r}");
}

#[test]
#[ignore = "the wheel build and SB3 runs take minutes: .ci/run runs them (cargo test --release --test python_pkg -- --ignored)"]
fn sb3_dqn_trains_through_the_package_and_evaluates_in_our_eval() {
    let dir = tempfile::tempdir().unwrap();
    let r = check("sb3", &[dir.path()]);
    assert!(r["single"].as_u64().unwrap() >= 3000, "{r}");
    assert!(r["vector"].as_u64().unwrap() >= 3000, "{r}");
    for name in ["single", "vector"] {
        let ours = dir.path().join(format!("{name}-ours"));
        let o = common::bin()
            .arg("import-sb3")
            .arg(dir.path().join(format!("{name}.zip")))
            .arg("--out")
            .arg(&ours)
            .output()
            .unwrap();
        common::ok(&o);
        let run = dir.path().join(format!("{name}-eval"));
        let m = common::eval_model(&ours, "highway-fast", 2, &run);
        assert_eq!(m["episodes"], 2, "{name}");
    }
}

#[test]
#[ignore = "the wheel build and SB3 runs take minutes: .ci/run runs them (cargo test --release --test python_pkg -- --ignored)"]
fn rgb_array_frames_and_a_video_without_a_display() {
    let dir = tempfile::tempdir().unwrap();
    let r = check("render", &[dir.path()]);
    // One frame for the reset and one per step, with the ego drawn.
    let (frames, steps) = (r["frames"].as_u64().unwrap(), r["steps"].as_u64().unwrap());
    assert!(steps > 5 && frames == steps + 1, "{r}");
}

#[test]
#[ignore = "the wheel build and SB3 runs take minutes: .ci/run runs them (cargo test --release --test python_pkg -- --ignored)"]
fn the_package_readme_example_runs_as_written() {
    let readme = common::root().join("python").join("README.md");
    let r = check("readme", &[&readme]);
    assert!(r["lines"].as_u64().unwrap() <= 15, "{r}");
}

/// sumo-gui for real: needs an X display; `.ci/run` runs it under Xvfb.
#[test]
#[ignore = "needs an X display: .ci/run runs it under Xvfb"]
fn check_env_passes_its_render_check_with_sumo_gui() {
    assert!(std::env::var_os("DISPLAY").is_some(), "run under xvfb-run");
    check("human", &[]);
}
