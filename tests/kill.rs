//! Survival on real SUMO: `train` and a small `sweep` killed with SIGKILL at seeded random
//! moments and resumed each time end with every cell done once, every file readable, a
//! `train.csv` with one row per episode numbered consecutively and complete evaluations; a
//! resume keeps the earlier rows of `train.csv`, and a resume that does not fit its checkpoint
//! is refused before anything is written; a SUMO killed under training stops it with a resume
//! command that finishes the run; a plain sweep and a shard sweep of one directory never run
//! the same cell twice.

use crate::common;

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use common::ok;

use rand::{Rng, SeedableRng};
use sumo_llm_rl::agent::train;
use sumo_llm_rl::env::ObsMode;

/// The binary with the pinned SUMO, in a process group of its own (so that a kill reaches
/// its children too).
fn bin() -> Command {
    let mut c = common::pinned_bin();
    c.process_group(0);
    c
}

fn train_args(out: &Path, steps: u64) -> Vec<String> {
    [
        "train",
        "--net",
        "highway-fast",
        "--steps",
        &steps.to_string(),
        "--checkpoint-every",
        "100",
        "--dqn",
        "learning_starts=50",
        "--out",
        &out.display().to_string(),
    ]
    .map(String::from)
    .to_vec()
}

/// Kills `child` and everything in its process group, and reaps it.
fn kill_group(child: &mut Child) {
    // SAFETY: kill(2) on the process group we created for this child.
    unsafe {
        libc::kill(-(child.id() as i32), libc::SIGKILL);
    }
    let _ = child.wait();
}

/// Runs `cmd()` `attempts` times, each time killing it (SIGKILL to its group) at a random
/// moment drawn from `rng`: after `progress()` has grown by 0 or 1 (a checkpoint, a cell
/// event) and then 0 to 500 ms more. Tying the moments to progress rather than to the clock
/// keeps the kills landing mid-run on fast and slow machines alike. Returns how many runs
/// were killed while still running.
fn kill_repeatedly(
    mut cmd: impl FnMut() -> Command,
    attempts: usize,
    progress: impl Fn() -> u64,
    after_kill: impl Fn(),
    rng: &mut rand_chacha::ChaCha8Rng,
) -> usize {
    let mut killed = 0;
    for _ in 0..attempts {
        let grow = rng.random_range(0..=1u64);
        let extra = Duration::from_millis(rng.random_range(0..500));
        let base = progress();
        let mut child = cmd()
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let t = Instant::now();
        while child.try_wait().unwrap().is_none() && progress() < base + grow {
            assert!(t.elapsed() < Duration::from_secs(300), "no progress");
            std::thread::sleep(Duration::from_millis(5));
        }
        let t = Instant::now();
        while t.elapsed() < extra && child.try_wait().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        if child.try_wait().unwrap().is_none() {
            killed += 1;
        }
        kill_group(&mut child);
        after_kill();
    }
    killed
}

/// What a resume would start from in `dir` is one consistent checkpoint: the weights carry
/// their own description, the metadata read is that one (whatever `model.json` says), the
/// learner loads at its step, and `train.csv` holds every row it covers.
fn check_consistent(dir: &Path) {
    let weights = dir.join("model.safetensors");
    if !weights.is_file() {
        assert!(
            !dir.join("model.json").is_file(),
            "model.json without weights"
        );
        return;
    }
    // Killed between the first weights and the first model.json: the weights are the
    // checkpoint (they carry their own description), and the next run resumes them.
    assert!(train::has_checkpoint(dir), "weights that are no checkpoint");
    let own = train::meta_in_weights(&weights)
        .unwrap()
        .expect("weights without their description");
    let (_, meta) = train::read_meta(dir).unwrap();
    assert_eq!(meta.steps, own.steps);
    let (dqn, _) = train::load_checkpoint(dir, &ObsMode::Paper.into()).unwrap();
    assert_eq!(dqn.steps(), own.steps);
    let rows = train::resumed_rows(dir, &meta).unwrap();
    assert_eq!(Some(rows.len() as u64), own.logged_episodes);
}

/// The steps of the checkpoint in `dir`, in checkpoints of 100 (0 without one).
fn checkpoints(dir: &Path) -> u64 {
    std::fs::read(dir.join("model.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|m| m["steps"].as_u64())
        .map_or(0, |s| s / 100)
}

/// A row of `train.csv` (read as a user would, not through the library).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
struct Row {
    episode: u64,
    end_step: u64,
    length: u64,
    episode_return: f64,
    env_return: f64,
    termination: Option<String>,
}

fn meta(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap()
}

/// Checks `train.csv` in `dir`: one row per episode, numbered 0, 1, ... with increasing end
/// steps, within `steps`; returns the rows.
fn check_train_log(dir: &Path, steps: u64) -> Vec<Row> {
    let mut r = csv::Reader::from_path(dir.join("train.csv")).unwrap();
    let rows: Vec<Row> = r.deserialize().map(|row| row.unwrap()).collect();
    let meta = meta(dir);
    assert_eq!(meta["steps"], steps);
    assert!(rows.len() > 10, "{} episodes", rows.len());
    let mut prev_end = 0;
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.episode, i as u64, "row {}: {r:?}", i + 1);
        assert!(
            r.end_step >= prev_end + r.length && r.end_step <= steps,
            "row {} overlaps the one before: {r:?}",
            i + 1
        );
        prev_end = r.end_step;
    }
    train::load_checkpoint(dir, &ObsMode::Paper.into()).unwrap();
    rows
}

/// Every result file under `dir` parses (JSON, CSV, TOML, the checkpoint); a temporary file
/// of a killed writer (a dot file) is not a result.
fn check_readable(dir: &Path) -> usize {
    let mut n = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if name.starts_with('.') {
                continue;
            }
            let bytes = std::fs::read(&p).unwrap();
            let text = || String::from_utf8(bytes.clone()).unwrap();
            match p.extension().and_then(|e| e.to_str()) {
                Some("json") => {
                    serde_json::from_slice::<serde_json::Value>(&bytes)
                        .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                }
                Some("jsonl") => {
                    for l in text().lines() {
                        serde_json::from_str::<serde_json::Value>(l)
                            .unwrap_or_else(|e| panic!("{}: {e}: {l}", p.display()));
                    }
                }
                Some("csv") => {
                    let mut r = csv::Reader::from_reader(bytes.as_slice());
                    for rec in r.records() {
                        rec.unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    }
                }
                Some("toml") => {
                    toml::from_str::<toml::Value>(&text())
                        .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                }
                Some("safetensors") => {
                    train::load_checkpoint(&p, &ObsMode::Paper.into())
                        .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                }
                _ => continue,
            }
            n += 1;
        }
    }
    n
}

/// `eval/<net>/metrics.json` says `episodes` episodes and `episodes.csv` has their steps.
fn check_eval(dir: &Path, episodes: u64) {
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["episodes"], episodes, "{}", dir.display());
    let mut r = csv::Reader::from_path(dir.join("episodes.csv")).unwrap();
    let col = r.headers().unwrap().iter().position(|h| h == "episode");
    let col = col.expect("an episode column");
    let mut seen = std::collections::BTreeSet::new();
    for rec in r.records() {
        seen.insert(rec.unwrap()[col].parse::<u64>().unwrap());
    }
    assert_eq!(seen, (0..episodes).collect(), "{}", dir.display());
}

fn journal_counts(out: &Path, event: &str) -> BTreeMap<String, usize> {
    let mut counts = BTreeMap::new();
    for l in std::fs::read_to_string(out.join("journal.jsonl"))
        .unwrap_or_default()
        .lines()
    {
        let e: serde_json::Value = serde_json::from_str(l).unwrap();
        if e["event"] == event {
            *counts
                .entry(e["cell"].as_str().unwrap().to_owned())
                .or_default() += 1;
        }
    }
    counts
}

#[test]
fn train_and_sweep_killed_anywhere_resume_to_complete_results() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    let dir = tempfile::tempdir().unwrap();

    let run = dir.path().join("train");
    let args = |resume: bool| {
        let mut a = train_args(&run, 1500);
        if resume {
            a.push("--resume".into());
        }
        a
    };
    let killed_train = kill_repeatedly(
        || {
            let mut c = bin();
            c.args(args(train::has_checkpoint(&run)));
            c
        },
        8,
        || checkpoints(&run),
        || check_consistent(&run),
        &mut rng,
    );
    ok(&bin()
        .args(args(train::has_checkpoint(&run)))
        .output()
        .unwrap());
    check_train_log(&run, 1500);
    check_readable(&run);

    let grid = dir.path().join("grid.toml");
    std::fs::write(&grid, SWEEP).unwrap();
    let out = dir.path().join("sweep");
    let sweep = || {
        let mut c = bin();
        c.arg("sweep").arg(&grid).args(["--jobs", "2", "--out"]);
        c.arg(&out);
        c
    };
    let events = || {
        let journal = std::fs::read_to_string(out.join("journal.jsonl")).unwrap_or_default();
        journal.lines().count() as u64 + checkpoints(&out.join("cells/rl-600-s42/train"))
    };
    let cell_train = out.join("cells/rl-600-s42/train");
    let killed_sweep =
        kill_repeatedly(sweep, 6, events, || check_consistent(&cell_train), &mut rng);
    ok(&sweep().output().unwrap());
    let cells = ["baseline-idle-s42", "rl-600-s42"];
    for c in cells {
        let cell = out.join("cells").join(c);
        assert!(cell.join("done.json").is_file(), "{c} not done");
        check_eval(&cell.join("eval/highway-fast"), 3);
    }
    check_train_log(&out.join("cells/rl-600-s42/train"), 600);
    let finished = journal_counts(&out, "finished");
    assert_eq!(finished.len(), cells.len(), "{finished:?}");
    assert!(finished.values().all(|&n| n == 1), "{finished:?}");
    let files = check_readable(&out);
    let killed = killed_train + killed_sweep;
    eprintln!("survived {killed} kills ({killed_train} of train, {killed_sweep} of the sweep); {files} files read back");
    assert!(killed >= 10, "only {killed} runs were killed while running");

    // A training log that lost rows after the fact does not pass for a finished cell: the
    // sweep resumes the training, which refuses, naming the file.
    let cell = out.join("cells/rl-600-s42");
    let csv = cell.join("train/train.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let kept = text.lines().count() - 1;
    let short: String = text.lines().take(kept).map(|l| format!("{l}\n")).collect();
    std::fs::write(&csv, short).unwrap();
    std::fs::remove_file(cell.join("done.json")).unwrap();
    let r = sweep().output().unwrap();
    assert!(!r.status.success(), "a cell with a short train.csv passed");
    let failed = std::fs::read_to_string(cell.join("failed.json")).unwrap();
    assert!(failed.contains("train.csv"), "{failed}");
}

const SWEEP: &str = r#"
[sweep]
name = "k"
train_net = "highway-fast"
eval_nets = ["highway-fast"]
episodes = 3
args = ["--checkpoint-every", "100", "--dqn", "learning_starts=50"]

[[group]]
family = "baseline"
agents = ["idle"]

[[group]]
family = "rl"
steps = [600]
"#;

#[test]
fn a_resume_keeps_every_earlier_row_and_refuses_another_setup_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("r");
    ok(&bin().args(train_args(&run, 400)).output().unwrap());
    let first = check_train_log(&run, 400);
    let config = std::fs::read(run.join("config.toml")).unwrap();

    // Another net, agent or DQN setting than the checkpoint's: refused, naming both, and the
    // run directory is untouched.
    let mut other_net = train_args(&run, 800);
    other_net[2] = "merge".into();
    let mut other_agent = train_args(&run, 800);
    other_agent
        .extend(["--agent", "shaped", "--llm", "openai:m@http://127.0.0.1:9"].map(String::from));
    let mut other_dqn = train_args(&run, 800);
    other_dqn[8] = "learning_starts=60".into();
    // Another network under the same stem: highway-fast's files with denser traffic.
    let nets = dir.path().join("nets");
    std::fs::create_dir(&nets).unwrap();
    let shipped = common::root().join("sumo_nets");
    for f in std::fs::read_dir(&shipped).unwrap() {
        let p = f.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with("highway-fast.") || name == "vtypes.add.xml" {
            std::fs::copy(&p, nets.join(&name)).unwrap();
        }
    }
    let rou = nets.join("highway-fast.rou.xml");
    let text = std::fs::read_to_string(&rou).unwrap();
    assert!(text.contains("vehsPerHour=\"2400\""), "{text}");
    std::fs::write(
        &rou,
        text.replace("vehsPerHour=\"2400\"", "vehsPerHour=\"2000\""),
    )
    .unwrap();
    let mut same_stem = train_args(&run, 800);
    same_stem[2] = nets.join("highway-fast.sumocfg").display().to_string();
    let env_toml = dir.path().join("env.toml");
    std::fs::write(&env_toml, "[reward]\nhigh_speed = 0.3\n").unwrap();
    let with = |extra: &[&str]| {
        let mut a = train_args(&run, 800);
        a.extend(extra.iter().map(ToString::to_string));
        a
    };
    let env_path = env_toml.display().to_string();
    for (args, named) in [
        (other_net, vec!["highway-fast", "merge"]),
        (other_agent, vec!["agent rl", "agent shaped"]),
        (other_dqn, vec!["dqn.learning_starts: 50 -> 60"]),
        (same_stem, vec!["train_net_sha256"]),
        (
            with(&["--env-config", &env_path]),
            vec!["env.reward.high_speed: 0.4 -> 0.3"],
        ),
        (with(&["--ego-start", "ramp"]), vec!["ego_start"]),
        (
            with(&["--train-resets", "continue"]),
            vec!["train_resets: \"seeded\" -> \"continue\""],
        ),
        (with(&["--seed", "7"]), vec!["seed: 42 -> 7"]),
    ] {
        let out = bin().args(&args).arg("--resume").output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was not refused");
        for n in named {
            assert!(err.contains(n), "{args:?}: {n:?} not in {err}");
        }
        assert_eq!(std::fs::read(run.join("config.toml")).unwrap(), config);
    }

    let meta_400 = std::fs::read(run.join("model.json")).unwrap();
    let mut resume = train_args(&run, 800);
    resume.push("--resume".into());
    ok(&bin().args(&resume).output().unwrap());
    // The first part's config is kept beside the resumed part's.
    assert_eq!(
        std::fs::read(run.join("config.part-1.toml")).unwrap(),
        config
    );
    let now = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(now.contains("steps = 800"), "{now}");
    let all = check_train_log(&run, 800);
    assert!(all.len() > first.len());
    assert_eq!(all[..first.len()], first[..], "the earlier rows changed");

    // Weights newer than their model.json (a kill between the two renames): the weights' own
    // description is used, so nothing is described as step 400 that is step 800; a resume
    // to 800 has nothing left to do and keeps every row.
    std::fs::write(run.join("model.json"), &meta_400).unwrap();
    let (_, m) = train::read_meta(&run).unwrap();
    assert_eq!(m.steps, 800);
    ok(&bin().args(&resume).output().unwrap());
    check_consistent(&run);
    let again = check_train_log(&run, 800);
    assert_eq!(again, all, "the rows changed");

    // A kill after train.csv was written but before the checkpoint: the rows past the
    // checkpoint are dropped and done again, the earlier ones kept.
    let mut longer = train_args(&run, 1200);
    longer.push("--resume".into());
    let weights_800 = std::fs::read(run.join("model.safetensors")).unwrap();
    ok(&bin().args(&longer).output().unwrap());
    std::fs::write(run.join("model.safetensors"), &weights_800).unwrap();
    std::fs::write(run.join("model.json"), &meta_400).unwrap();
    ok(&bin().args(&longer).output().unwrap());
    let again = check_train_log(&run, 1200);
    assert_eq!(again[..all.len()], all[..], "the earlier rows changed");
}

#[test]
fn a_sumo_killed_under_training_stops_it_with_a_resume_command_that_finishes_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("r");
    let mut child = bin()
        .args(train_args(&run, 1500))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !run.join("model.json").is_file() {
        assert!(child.try_wait().unwrap().is_none(), "training ended early");
        assert!(t.elapsed() < Duration::from_secs(120), "no checkpoint");
        std::thread::sleep(Duration::from_millis(10));
    }
    let sumo = sumo_llm_rl::traci::peer::children(child.id());
    assert_eq!(sumo.len(), 1, "one SUMO child: {sumo:?}");
    // SAFETY: kill(2) on the SUMO process our child started.
    unsafe {
        libc::kill(sumo[0] as i32, libc::SIGKILL);
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    let line = err
        .lines()
        .find_map(|l| l.trim().strip_prefix("Resume with: sumo-llm-rl "))
        .unwrap_or_else(|| panic!("no resume command in {err}"));
    let args: Vec<&str> = line.split_whitespace().collect();
    assert!(args.contains(&"--resume"), "{line}");
    // The printed command repeats every flag, the tests' baseline cache included.
    let again = common::bin_own_cache().args(&args).output().unwrap();
    ok(&again);
    check_train_log(&run, 1500);
}

const PLAIN_AND_SHARD: &str = r#"
[sweep]
name = "p"
train_net = "highway-fast"
eval_nets = ["highway-fast"]
episodes = 2
seeds = [1, 2]

[[group]]
family = "baseline"
agents = ["idle", "random"]
"#;

#[test]
fn a_plain_and_a_shard_sweep_of_one_directory_never_run_a_cell_twice() {
    let dir = tempfile::tempdir().unwrap();
    let grid = dir.path().join("grid.toml");
    std::fs::write(&grid, PLAIN_AND_SHARD).unwrap();
    let out: PathBuf = dir.path().join("out");
    let sweep = |extra: &[&str]| {
        let mut c = bin();
        c.arg("sweep").arg(&grid).args(extra).arg("--out").arg(&out);
        c.spawn().unwrap()
    };
    let plain = sweep(&["--jobs", "4"]);
    let shard = sweep(&["--jobs", "2", "--shard", "1/2"]);
    for c in [plain, shard] {
        ok(&c.wait_with_output().unwrap());
    }
    let started = journal_counts(&out, "started");
    assert_eq!(started.len(), 4, "{started:?}");
    assert!(
        started.values().all(|&n| n == 1),
        "a cell ran twice: {started:?}"
    );
    for c in started.keys() {
        assert!(out.join("cells").join(c).join("done.json").is_file(), "{c}");
    }
}

#[test]
fn a_busy_run_directory_and_a_removed_running_cell_are_not_taken_by_a_second_process() {
    let dir = tempfile::tempdir().unwrap();
    // A training holds its directory: an eval into it is refused, naming the holder's pid.
    let run = dir.path().join("r");
    let mut first = bin().args(train_args(&run, 100_000)).spawn().unwrap();
    let pid = first.id().to_string();
    let t = Instant::now();
    while std::fs::read_to_string(run.join(".lock")).unwrap_or_default() != pid {
        assert!(t.elapsed() < Duration::from_secs(60), "no lock taken");
        std::thread::sleep(Duration::from_millis(10));
    }
    let r = common::idle_eval(1)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    kill_group(&mut first);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{err}");
    assert!(err.contains(&format!("in use by process {pid}")), "{err}");

    // A sweep runs a cell; the cell's directory is removed, as the "Changed" advice says; a
    // second sweep of the same directory must not start the cell while the first runs it.
    let grid = dir.path().join("grid.toml");
    let one_cell = SWEEP.replace(
        "[[group]]\nfamily = \"baseline\"\nagents = [\"idle\"]\n",
        "",
    );
    std::fs::write(&grid, one_cell.replace("[600]", "[100000]")).unwrap();
    let out = dir.path().join("sweep");
    // The second as a shard, which holds its own sweep lock, as a shard run beside a plain
    // one does; only the cell's lock keeps it off the cell.
    let sweep = |shard: &[&str]| {
        let mut c = bin();
        c.arg("sweep").arg(&grid).args(shard);
        c.args(["--jobs", "1", "-q", "--out"]);
        c.arg(&out);
        c.stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        c
    };
    let mut a = sweep(&[]).spawn().unwrap();
    let cell = out.join("cells/rl-100k-s42");
    let t = Instant::now();
    while !cell.join("train").join("config.toml").is_file() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the cell did not start"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // The running cell keeps writing while the tree is removed (a file can appear in a
    // directory being emptied): retry, as a user repeating `rm -r` would.
    let t = Instant::now();
    while let Err(e) = std::fs::remove_dir_all(&cell) {
        if e.kind() == std::io::ErrorKind::NotFound {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(30), "cannot remove: {e}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut b = sweep(&["--shard", "1/1"]).spawn().unwrap();
    std::thread::sleep(Duration::from_secs(5));
    let started = journal_counts(&out, "started");
    assert!(b.try_wait().unwrap().is_none(), "the second sweep stopped");
    kill_group(&mut b);
    kill_group(&mut a);
    assert_eq!(started.get("rl-100k-s42"), Some(&1), "{started:?}");
}
