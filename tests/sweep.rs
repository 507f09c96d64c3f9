//! Sweeps on real SUMO: a sweep killed mid-cell (SIGKILL) and restarted finishes every cell
//! exactly once without touching finished results; failing cells are reported without
//! stopping the others; the grid files in configs/ expand as documented. The smoke grid with
//! the test LLM and the Slurm round trip are opt-in (`SUMO_LLM_RL_SLURM_TEST=1`, see
//! tests/slurm.rs), as they take minutes.

use crate::common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use sumo_llm_rl::sweep::grid::SweepFile;

fn write_grid(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("grid.toml");
    std::fs::write(&p, body).unwrap();
    p
}

const GRID: &str = r#"
[sweep]
name = "t"
train_net = "highway-fast"
eval_nets = ["highway-fast"]
episodes = 2
args = ["--checkpoint-every", "100", "--dqn", "learning_starts=50"]

[[group]]
family = "baseline"
agents = ["idle", "random"]

[[group]]
family = "rl"
steps = [700]
"#;

fn sweep_cmd(grid: &Path, out: &Path) -> std::process::Command {
    let mut c = common::bin();
    c.arg("sweep")
        .arg(grid)
        .args(["--jobs", "1", "--quiet"])
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .arg("--out")
        .arg(out);
    c
}

/// Every file under `dir` with its bytes and modification time.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, (Vec<u8>, SystemTime)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let m = std::fs::metadata(&p).unwrap().modified().unwrap();
                out.insert(p.clone(), (std::fs::read(&p).unwrap(), m));
            }
        }
    }
    out
}

fn journal(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("journal.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn a_killed_sweep_resumes_and_finishes_every_cell_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let grid = write_grid(dir.path(), GRID);
    let out = dir.path().join("out");
    let mut child = sweep_cmd(&grid, &out).spawn().unwrap();
    // Cells run in name order with one job: both baselines, then the training. Kill the
    // sweep once the training has written its first checkpoint, mid-cell.
    let ckpt = out.join("cells/rl-700-s42/train/model.json");
    let t = Instant::now();
    while !ckpt.is_file() {
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "no checkpoint appeared"
        );
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended early");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.join("cells/rl-700-s42/done.json").is_file());
    let finished: Vec<PathBuf> = ["baseline-idle-s42", "baseline-random-s42"]
        .iter()
        .map(|c| out.join("cells").join(c))
        .collect();
    for f in &finished {
        assert!(f.join("done.json").is_file(), "{}", f.display());
    }
    let before: Vec<_> = finished.iter().map(|f| snapshot(f)).collect();
    // The killed sweep's children died with it: nothing writes into the cell any more.
    std::thread::sleep(Duration::from_millis(500));
    let cell_before = snapshot(&out.join("cells/rl-700-s42"));
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(
        cell_before,
        snapshot(&out.join("cells/rl-700-s42")),
        "an orphan kept running"
    );

    let r = sweep_cmd(&grid, &out).output().unwrap();
    common::ok(&r);
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(
        stdout.contains("1 finished now, 2 finished before, 0 failed"),
        "{stdout}"
    );
    for (f, b) in finished.iter().zip(&before) {
        assert_eq!(&snapshot(f), b, "{} changed", f.display());
    }
    let rl = out.join("cells/rl-700-s42");
    assert!(rl.join("done.json").is_file());
    assert!(rl.join("eval/highway-fast/metrics.json").is_file());
    let log = std::fs::read_to_string(rl.join("log.txt")).unwrap();
    assert!(
        log.contains("--resume"),
        "the training continued from its checkpoint:\n{log}"
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rl.join("train/model.json")).unwrap()).unwrap();
    assert_eq!(meta["steps"], 700);
    let mut finishes: BTreeMap<String, usize> = BTreeMap::new();
    for e in journal(&out) {
        if e["event"] == "finished" {
            *finishes
                .entry(e["cell"].as_str().unwrap().to_owned())
                .or_default() += 1;
        }
    }
    assert_eq!(finishes.len(), 3, "{finishes:?}");
    assert!(finishes.values().all(|&n| n == 1), "{finishes:?}");

    // Once more: nothing to do, nothing rewritten.
    let all = snapshot(&out.join("cells"));
    let r = sweep_cmd(&grid, &out).output().unwrap();
    assert!(r.status.success());
    assert_eq!(all, snapshot(&out.join("cells")));
}

#[test]
fn a_failing_cell_is_reported_and_the_others_finish() {
    let dir = tempfile::tempdir().unwrap();
    // The llm cell points at nobody: it fails at start; the baseline still runs.
    let grid = write_grid(
        dir.path(),
        r#"
[sweep]
name = "f"
train_net = "highway-fast"
eval_nets = ["highway-fast"]
episodes = 1

[[group]]
family = "baseline"
agents = ["idle"]

[[group]]
family = "llm"
llms = ["openai:m@http://127.0.0.1:9"]
"#,
    );
    let out = dir.path().join("out");
    let r = sweep_cmd(&grid, &out).output().unwrap();
    assert!(!r.status.success());
    let stdout = String::from_utf8_lossy(&r.stdout);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stdout.contains("FAILED llm-m-s42") && stdout.contains("log.txt"),
        "{stdout}"
    );
    assert!(stderr.contains("1 of 2 cells failed"), "{stderr}");
    assert!(out.join("cells/baseline-idle-s42/done.json").is_file());
    let failed: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("cells/llm-m-s42/failed.json")).unwrap())
            .unwrap();
    assert!(
        failed["detail"].as_str().unwrap().contains("127.0.0.1:9"),
        "{failed}"
    );
}

#[test]
fn a_second_sweep_on_the_same_directory_is_refused_and_changed_cells_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let grid = write_grid(dir.path(), GRID);
    let out = dir.path().join("out");
    let mut first = sweep_cmd(&grid, &out).spawn().unwrap();
    let t = Instant::now();
    while !out.join("journal.jsonl").is_file() {
        assert!(t.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(20));
    }
    let r = sweep_cmd(&grid, &out).output().unwrap();
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(!r.status.success());
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("another sweep is running"), "{e}");

    // The same names with other settings would mix results: refused, naming the cell.
    let changed = write_grid(dir.path(), &GRID.replace("episodes = 2", "episodes = 3"));
    let r = sweep_cmd(&changed, &out).output().unwrap();
    assert!(!r.status.success());
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        e.contains("cell.json") && e.contains("baseline-idle-s42"),
        "{e}"
    );
}

#[test]
fn the_default_seeds_grid_trains_on_every_net() {
    let root = common::root();
    // Our default over seeds: the three references, and five seeds trained on each net and
    // evaluated there, each cell named for the net it trains on.
    let p = root.join("configs/default-seeds.toml");
    let cells = SweepFile::load(&p).unwrap().cells(&p).unwrap();
    assert_eq!(cells.len(), 3 + 3 * 5);
    for net in ["highway", "highway-fast", "merge"] {
        let on: Vec<_> = cells
            .iter()
            .filter(|c| c.train_net.as_deref() == Some(net))
            .collect();
        assert_eq!(on.len(), 5, "{net}");
        for c in on {
            assert_eq!(c.eval_nets, [net], "{}", c.name);
            assert!(c.name.starts_with(&format!("rl-{net}-20k-s")), "{}", c.name);
        }
    }
}

#[test]
fn the_shipped_grids_expand_as_documented() {
    let root = common::root();
    let p = root.join("configs/paper.toml");
    let f = SweepFile::load(&p).unwrap();
    let cells = f.cells(&p).unwrap();
    // RL 2 steps + LLM 2 models + hybrid 2 models x 3 schemes x 2 steps.
    assert_eq!(cells.len(), 2 + 2 + 12);
    let by_family = |fam: &str| {
        cells
            .iter()
            .filter(|c| serde_json::to_value(c.family).unwrap() == fam)
            .count()
    };
    assert_eq!(
        (by_family("rl"), by_family("llm"), by_family("hybrid")),
        (2, 2, 12)
    );
    for c in &cells {
        assert_eq!(c.eval_nets, ["highway", "highway-fast", "merge"]);
        assert_eq!(c.episodes, 100);
        assert_eq!(c.seed, 42);
        // Every cell of the paper's grid has the paper's numbers for every net, and runs the
        // paper's protocol (no scoring lag, the authors' reading, highway-env's TTC).
        assert_eq!(c.paper.len(), 3, "{}", c.name);
        assert!(
            c.args.windows(2).any(|w| w == ["--profile", "paper"]),
            "{}",
            c.name
        );
    }
    let rl20 = cells.iter().find(|c| c.name == "rl-20k-s42").unwrap();
    assert_eq!(rl20.paper["highway"].sr, 63.0);
    let h = cells
        .iter()
        .find(|c| c.name == "hybrid-gemma3-12b-averaged-20k-s42")
        .unwrap();
    assert_eq!(h.paper["highway"].sr, 100.0);
    assert_eq!(h.train_net.as_deref(), Some("highway-fast"));

    // RL-only over seeds: 2 budgets x 5 seeds, the paper profile, the paper's numbers.
    let p = root.join("configs/rl-seeds.toml");
    let cells = SweepFile::load(&p).unwrap().cells(&p).unwrap();
    assert_eq!(cells.len(), 10);
    let mut seeds: Vec<u64> = cells.iter().map(|c| c.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds, [42, 43, 44, 45, 46]);
    for c in &cells {
        assert!(
            c.args.windows(2).any(|w| w == ["--profile", "paper"]),
            "{}",
            c.name
        );
        assert_eq!(c.paper.len(), 3, "{}", c.name);
    }

    let p = root.join("configs/smoke.toml");
    let cells = SweepFile::load(&p).unwrap().cells(&p).unwrap();
    assert_eq!(cells.len(), 7);

    // Traffic: IDLE, random, SUMO's driver, our 5 seeds and the authors' 16 models, each at
    // 3 demands on 3 nets.
    let p = root.join("configs/traffic.toml");
    let cells = SweepFile::load(&p).unwrap().cells(&p).unwrap();
    assert_eq!(cells.len(), 3 + 5 + 16);
    assert_eq!(cells.iter().filter(|c| c.model.is_some()).count(), 21);
    for c in &cells {
        assert!(!c.trains(), "{}", c.name);
        let dirs: Vec<String> = c.evals().into_iter().map(|e| e.2).collect();
        assert_eq!(dirs.len(), 9, "{}", c.name);
        assert!(dirs.contains(&"merge@1.5x".to_string()), "{dirs:?}");
    }

    // Dry run and Slurm emission from the binary.
    let r = common::bin()
        .args(["sweep", "configs/paper.toml", "--dry-run", "--shard", "2/3"])
        .current_dir(&root)
        .output()
        .unwrap();
    common::ok(&r);
    let s = String::from_utf8_lossy(&r.stdout);
    assert!(s.contains("5 of 16 cells"), "{s}");
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("job.sbatch");
    let r = common::bin()
        .args(["sweep", "configs/smoke.toml", "--shards", "2"])
        .arg("--emit-slurm")
        .arg(&script)
        .arg("--out")
        .arg(dir.path().join("out"))
        .current_dir(&root)
        .output()
        .unwrap();
    common::ok(&r);
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(
        text.contains("#SBATCH --array=1-2") && text.contains("--shard $K/2"),
        "{text}"
    );
}

#[test]
fn a_traffic_axis_evaluates_every_level_and_the_report_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let grid = write_grid(
        dir.path(),
        &format!(
            "{GRID}\n[[traffic]]\nname = \"half\"\ndemand_scale = 0.5\n\n\
             [[traffic]]\nname = \"1.5x\"\ndemand_scale = 1.5\n"
        ),
    );
    let out = dir.path().join("out");
    common::ok(&sweep_cmd(&grid, &out).output().unwrap());
    for cell in ["baseline-idle-s42", "rl-700-s42"] {
        for (level, scale) in [("half", 0.5), ("1.5x", 1.5)] {
            let m = out.join(format!(
                "cells/{cell}/eval/highway-fast@{level}/metrics.json"
            ));
            let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&m).unwrap()).unwrap();
            assert_eq!(
                v["traffic"]["demand_scale"].as_f64(),
                Some(scale),
                "{}",
                m.display()
            );
        }
    }
    let rep = dir.path().join("report");
    common::ok(
        &common::bin()
            .arg("report")
            .arg(&out)
            .arg("--out")
            .arg(&rep)
            .output()
            .unwrap(),
    );
    let md = std::fs::read_to_string(rep.join("traffic.md")).unwrap();
    for want in [
        "SR 0.5x",
        "SR 1.5x",
        "| IDLE |",
        "| RL (ours) |",
        "by SR at 1.5x",
        "random",
    ] {
        assert!(md.contains(want), "{want:?} not in traffic.md:\n{md}");
    }
    assert!(
        std::fs::metadata(rep.join("fig_traffic.png"))
            .unwrap()
            .len()
            > 10_000
    );
    // The levels are columns of the ordinary tables too.
    let tables = std::fs::read_to_string(rep.join("tables.md")).unwrap();
    assert!(tables.contains("Highway-fast@half"), "{tables}");
}
