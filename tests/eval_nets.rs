//! Evaluation nets named by path (`highway-fast.sumocfg`, `../a/x.sumocfg`, an absolute path)
//! in a real sweep of short idle evaluations on SUMO: each gets one safe directory inside the
//! cell, two nets with the same file name do not share one, and `report` finds them all.

use crate::common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// A copy of the shipped nets in `dir` (the same file names as sumo_nets/).
fn copy_nets(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    for e in std::fs::read_dir(common::root().join("sumo_nets")).unwrap() {
        let p = e.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, dir.join(p.file_name().unwrap())).unwrap();
        }
    }
}

#[test]
fn eval_nets_given_as_paths_stay_in_the_cell_apart_and_reach_the_report() {
    let tmp = tempfile::tempdir().unwrap();
    let (work, a, b) = (
        tmp.path().join("work"),
        tmp.path().join("a"),
        tmp.path().join("b"),
    );
    std::fs::create_dir(&work).unwrap();
    copy_nets(&a);
    copy_nets(&b);
    let absolute = b.join("highway-fast.sumocfg").display().to_string();
    let nets = [
        "highway-fast.sumocfg",
        "../a/highway-fast.sumocfg",
        &absolute,
    ];
    let grid = work.join("grid.toml");
    std::fs::write(
        &grid,
        format!(
            "[sweep]\nname = \"nets\"\ntrain_net = \"highway-fast\"\neval_nets = {nets:?}\n\
             episodes = 1\nseeds = [42]\n\n[[group]]\nfamily = \"baseline\"\nagents = [\"idle\"]\n"
        ),
    )
    .unwrap();
    let outside: BTreeSet<PathBuf> = common::files_under(&a)
        .into_iter()
        .chain(common::files_under(&b))
        .collect();
    let out = work.join("out");
    let r = common::bin()
        .arg("sweep")
        .arg(&grid)
        .args(["--jobs", "1", "--quiet"])
        .arg("--sumo-home")
        .arg(common::pinned_home())
        .arg("--out")
        .arg(&out)
        .current_dir(&work)
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{}{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    // Nothing written beside the nets, nothing in the working directory but the sweep's.
    let after: BTreeSet<PathBuf> = common::files_under(&a)
        .into_iter()
        .chain(common::files_under(&b))
        .collect();
    assert_eq!(after, outside);
    let top: BTreeSet<PathBuf> = std::fs::read_dir(&work)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(top, BTreeSet::from([grid.clone(), out.clone()]));

    let cells: Vec<PathBuf> = std::fs::read_dir(out.join("cells"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(cells.len(), 1, "{cells:?}");
    let evals: BTreeSet<String> = std::fs::read_dir(cells[0].join("eval"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(evals.len(), 3, "{evals:?}");
    // `highway-fast.sumocfg` is the shipped net, under the name `--eval-nets highway-fast` gives.
    assert!(evals.contains("highway-fast"), "{evals:?}");
    for e in &evals {
        let dir = cells[0].join("eval").join(e);
        assert!(dir.join("metrics.json").is_file() && dir.join("episodes.csv").is_file());
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("metrics.json")).unwrap()).unwrap();
        assert_eq!(m["net"], e.as_str());
    }

    let report = tmp.path().join("report");
    let r = common::bin()
        .arg("report")
        .arg(&out)
        .arg("--out")
        .arg(&report)
        .output()
        .unwrap();
    common::ok(&r);
    let csv = std::fs::read_to_string(report.join("results.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(csv.as_bytes());
    let col = rows
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "eval_net")
        .unwrap();
    let reported: BTreeSet<String> = rows.records().map(|r| r.unwrap()[col].to_owned()).collect();
    assert_eq!(reported, evals, "{csv}");
}
