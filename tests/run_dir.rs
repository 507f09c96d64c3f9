//! The run directory has one owner (`src/run/dir.rs`): what each command may write where, what
//! `--overwrite` and a resume remove, that a checkpoint is its weights file, that `--jobs N`
//! evaluates the model the training just wrote, and that a lock is never followed through a
//! link. Real SUMO (the pinned one), short trainings.

use crate::common;

use std::path::Path;
use std::process::Output;

fn run(args: &[&str], out: &Path) -> Output {
    common::pinned_bin()
        .args(args)
        .args(["--no-baselines", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

fn refused(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        !o.status.success(),
        "expected a refusal, got success:\n{err}"
    );
    err
}

const TRAIN: &[&str] = &["train", "--net", "highway-fast", "--steps", "40"];

/// `eval` of `agent` for one episode on merge.
fn eval_one(agent: &str) -> [&str; 7] {
    [
        "eval",
        "--agent",
        agent,
        "--net",
        "merge",
        "--episodes",
        "1",
    ]
}

#[test]
fn jobs_after_a_training_evaluate_the_model_it_wrote() {
    let d = tempfile::tempdir().unwrap();
    let episodes = |jobs: &str| {
        let out = d.path().join(format!("jobs{jobs}"));
        let args = [
            "--net",
            "merge",
            "--steps",
            "200",
            "--episodes",
            "3",
            "--jobs",
            jobs,
        ];
        common::ok(&run(&args, &out));
        std::fs::read_to_string(out.join("eval/merge/episodes.csv")).unwrap()
    };
    let one = episodes("1");
    assert!(one.lines().count() > 3, "{one}");
    assert_eq!(episodes("2"), one);
}

#[test]
fn overwrite_and_resume_leave_no_earlier_results_behind() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("r");
    let main = |extra: &[&str]| {
        let mut a = vec!["--net", "highway-fast", "--steps", "40", "--episodes", "1"];
        a.extend_from_slice(extra);
        run(&a, &out)
    };
    common::ok(&main(&["--eval-nets", "highway-fast,merge"]));
    assert!(out.join("eval/merge/metrics.json").is_file());
    common::ok(&main(&["--seed", "7", "--overwrite"]));
    assert!(out.join("eval/highway-fast/metrics.json").is_file());
    assert!(
        !out.join("eval/merge").exists(),
        "--overwrite kept seed 42's merge results"
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(!html.contains("merge"), "the report still shows merge");
    // A resume writes its evaluation anew: the earlier part's nets do not stay.
    let mut a = vec!["--net", "highway-fast", "--steps", "60", "--episodes", "1"];
    a.extend(["--seed", "7", "--resume", "--eval-nets", "merge"]);
    common::ok(&run(&a, &out));
    assert!(out.join("eval/merge/metrics.json").is_file());
    assert!(
        !out.join("eval/highway-fast").exists(),
        "the resume kept the old evaluation"
    );
}

#[test]
fn other_commands_and_foreign_folders_are_refused_before_anything_is_written() {
    let d = tempfile::tempdir().unwrap();
    let trained = d.path().join("trained");
    common::ok(&run(TRAIN, &trained));
    let config = std::fs::read(trained.join("config.toml")).unwrap();
    let err = refused(&run(&eval_one("random"), &trained));
    assert!(
        err.contains("holds a train run") && err.contains("--model"),
        "{err}"
    );
    assert_eq!(std::fs::read(trained.join("config.toml")).unwrap(), config);
    assert!(!trained.join("eval").exists());
    let err = refused(&run(&["import-sb3", "no-such.zip"][..], &trained));
    assert!(err.contains("holds a train run"), "{err}");
    assert_eq!(std::fs::read(trained.join("config.toml")).unwrap(), config);

    // A folder of someone else's files that happen to have our names.
    let theirs = d.path().join("theirs");
    std::fs::create_dir(&theirs).unwrap();
    for f in ["config.toml", "summary.md", "report.html"] {
        std::fs::write(theirs.join(f), "mine").unwrap();
    }
    let err = refused(&run(TRAIN, &theirs));
    assert!(
        err.contains("config.toml") && err.contains("run.json"),
        "{err}"
    );
    for f in ["config.toml", "summary.md", "report.html"] {
        assert_eq!(std::fs::read_to_string(theirs.join(f)).unwrap(), "mine");
    }
    // Files no run writes are refused even with --overwrite, and named.
    std::fs::write(theirs.join("notes.txt"), "keep").unwrap();
    let mut a = TRAIN.to_vec();
    a.push("--overwrite");
    let err = refused(&run(&a, &theirs));
    assert!(err.contains("notes.txt"), "{err}");
    assert_eq!(
        std::fs::read_to_string(theirs.join("config.toml")).unwrap(),
        "mine"
    );
    // An evaluation replaces an earlier evaluation of its own directory.
    let evals = d.path().join("evals");
    let idle = eval_one("idle");
    common::ok(&run(&idle, &evals));
    common::ok(&run(&idle, &evals));
    let owner = std::fs::read_to_string(evals.join("run.json")).unwrap();
    assert!(owner.contains("\"eval\""), "{owner}");
}

#[test]
fn a_checkpoint_is_its_weights_file() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("r");
    common::ok(&run(TRAIN, &out));
    // What a kill between the first checkpoint's two renames leaves.
    std::fs::remove_file(out.join("model.json")).unwrap();
    let weights = std::fs::read(out.join("model.safetensors")).unwrap();
    let err = refused(&run(
        &[
            "train",
            "--net",
            "highway-fast",
            "--steps",
            "40",
            "--seed",
            "7",
        ],
        &out,
    ));
    assert!(err.contains("--resume"), "{err}");
    assert_eq!(
        std::fs::read(out.join("model.safetensors")).unwrap(),
        weights
    );
    let e = d.path().join("e");
    let model = out.join("model.safetensors");
    let args = [
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--net",
        "highway-fast",
        "--episodes",
        "1",
    ];
    common::ok(&run(&args, &e));
    let mut a = vec![
        "train",
        "--net",
        "highway-fast",
        "--steps",
        "80",
        "--resume",
    ];
    a.push("--quiet");
    common::ok(&run(&a, &out));
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["steps"], 80);
}

#[test]
fn a_lock_that_is_a_link_is_refused_and_its_target_untouched() {
    let d = tempfile::tempdir().unwrap();
    let target = d.path().join("precious");
    std::fs::write(&target, "do not truncate").unwrap();
    let out = d.path().join("r");
    std::fs::create_dir(&out).unwrap();
    std::os::unix::fs::symlink(&target, out.join(".lock")).unwrap();
    let err = refused(&run(&eval_one("idle"), &out));
    assert!(
        err.contains(".lock") && err.contains("symbolic link"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "do not truncate");
}
