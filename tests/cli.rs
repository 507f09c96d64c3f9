//! The binary as a user runs it: the main job, SUMO discovery, and its error messages.

mod common;

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sumo-llm-rl"))
}

fn pinned_home() -> String {
    let s = common::pinned();
    s.home.clone().unwrap().display().to_string()
}

#[test]
fn main_job_drives_and_records_the_sumo_version() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args(["--net", "merge.sumocfg", "--quiet", "--sumo-home"])
        .arg(pinned_home())
        .arg("--out")
        .arg(out_dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("SUMO 1.28.0"), "{stdout}");
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.path().join("run.json")).unwrap()).unwrap();
    assert_eq!(run["sumo_version"], "1.28.0");
    assert_eq!(run["scenario"], "merge");
    assert!(run["views"].as_array().unwrap().len() >= 5);
    let csv = std::fs::read_to_string(out_dir.path().join("drive.csv")).unwrap();
    assert!(csv.lines().count() >= 6, "{csv}");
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
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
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
