//! Scenarios brought from elsewhere (issue 32): `scenario init` and `scenario check` on the
//! shipped nets stripped of their ego files and on public SUMO scenarios (tests/data/public,
//! each with its source and licence), then the main command on them; target speeds relative to
//! the road's limit; a `.sumocfg`'s own output files redirected per simulation; an evaluation
//! episode that finds no gap anywhere recorded instead of ending the run.

use std::fs;
use std::path::{Path, PathBuf};

use crate::common;

/// Copies the files of a shipped net (`name.*` but its ego file, and the vehicle types) into
/// a fresh directory; returns it and the copied `.sumocfg`.
fn shipped_without_ego(name: &str) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let src = common::root().join("sumo_nets");
    for f in fs::read_dir(&src).unwrap() {
        let p = f.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        let own = n.starts_with(&format!("{name}.")) && !n.ends_with(".ego.toml");
        if own || n == "vtypes.add.xml" {
            fs::copy(&p, d.path().join(&n)).unwrap();
        }
    }
    let cfg = d.path().join(format!("{name}.sumocfg"));
    (d, cfg)
}

/// A copy of a public scenario's folder; returns it and its `.sumocfg` named `cfg`.
fn public(folder: &str, cfg: &str) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let src = common::root().join("tests/data/public").join(folder);
    for f in fs::read_dir(&src).unwrap() {
        let p = f.unwrap().path();
        fs::copy(&p, d.path().join(p.file_name().unwrap())).unwrap();
    }
    let path = d.path().join(cfg);
    (d, path)
}

fn toml_of(path: &Path) -> toml::Value {
    toml::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

/// Two IDLE episodes on `cfg` into `out` (no baselines), with `extra` flags.
fn idle_on(cfg: &Path, out: &Path, extra: &[&str]) {
    common::run(
        common::pinned_bin()
            .args([
                "eval",
                "--agent",
                "idle",
                "--no-baselines",
                "--episodes",
                "2",
            ])
            .args(extra)
            .arg("--net")
            .arg(cfg)
            .arg("--out")
            .arg(out),
    );
}

/// The one evaluation net's directory of a run, and its `metrics.json`.
fn the_evaluation(out: &Path) -> (PathBuf, serde_json::Value) {
    let eval = fs::read_dir(out.join("eval"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let m = serde_json::from_slice(&fs::read(eval.join("metrics.json")).unwrap()).unwrap();
    (eval, m)
}

fn init(cfg: &Path) -> std::process::Output {
    common::pinned_bin()
        .args(["scenario", "init"])
        .arg(cfg)
        .output()
        .unwrap()
}

#[test]
fn init_proposes_the_shipped_merge_file_and_keeps_an_existing_one() {
    let (d, cfg) = shipped_without_ego("merge");
    let out = init(&cfg);
    let said = common::run(common::pinned_bin().args(["scenario", "check"]).arg(&cfg));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("acceleration lane") && text.contains("m_acc_0"),
        "{text}"
    );
    assert!(said.contains("ok"), "{said}");
    let got = toml_of(&d.path().join("merge.ego.toml"));
    let want = toml_of(&common::root().join("sumo_nets/merge.ego.toml"));
    for key in ["route", "depart_lane", "depart_pos", "depart_speed"] {
        assert_eq!(got["ego"][key], want["ego"][key], "ego.{key}");
    }
    assert_eq!(got["ego"]["ramp"]["route"], want["ego"]["ramp"]["route"]);
    assert_eq!(got["episode"]["goal"], want["episode"]["goal"]);
    assert_eq!(got["merge"], want["merge"]);
    assert_eq!(got["episode"]["duration_s"], want["episode"]["duration_s"]);
    // A second init leaves the file alone and says how to replace it.
    fs::write(d.path().join("merge.ego.toml"), "# mine\n").unwrap();
    let again = init(&cfg);
    assert!(!again.status.success());
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("--force") && err.contains("merge.ego.toml"),
        "{err}"
    );
    assert_eq!(
        fs::read_to_string(d.path().join("merge.ego.toml")).unwrap(),
        "# mine\n"
    );
}

#[test]
fn check_refuses_demand_that_stops_before_the_ego_enters_and_warns_on_one_that_runs_out() {
    let (d, cfg) = shipped_without_ego("highway");
    common::run(common::pinned_bin().args(["scenario", "init"]).arg(&cfg));
    let rou = d.path().join("highway.rou.xml");
    let flows = fs::read_to_string(&rou).unwrap();
    // Departures end at 60 s, before the 150 s warm-up is over.
    fs::write(&rou, flows.replace("end=\"100000\"", "end=\"60\"")).unwrap();
    let out = common::pinned_bin()
        .args(["scenario", "check"])
        .arg(&cfg)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "{text}");
    assert!(
        text.contains("error") && text.contains("(demand)") && text.contains("60 s"),
        "{text}"
    );
    // Ending at 1000 s: every episode is fine, a continued training of 20k steps is not.
    fs::write(&rou, flows.replace("end=\"100000\"", "end=\"1000\"")).unwrap();
    let text = common::run(
        common::pinned_bin()
            .args(["scenario", "check", "--train-resets", "continue"])
            .arg(&cfg),
    );
    assert!(
        text.contains("warning") && text.contains("continued training"),
        "{text}"
    );
    let text = common::run(common::pinned_bin().args(["scenario", "check"]).arg(&cfg));
    assert!(
        !text.contains("warning:"),
        "fresh traffic every episode: {text}"
    );
}

/// `scenario init`, then the README's main command (shortened) with IDLE, random and SUMO's
/// driver beside the trained agent; what each evaluation shows must not be degenerate.
fn init_train_evaluate(folder: &str, cfg_name: &str) {
    let (d, cfg) = public(folder, cfg_name);
    common::run(common::pinned_bin().args(["scenario", "init"]).arg(&cfg));
    train_evaluate(folder, &cfg, &d.path().join("run"));
}

fn train_evaluate(folder: &str, cfg: &Path, out: &Path) {
    common::run(
        common::pinned_bin()
            .arg("--net")
            .arg(cfg)
            .args([
                "--steps",
                "200",
                "--episodes",
                "3",
                "--dqn",
                "learning_starts=50",
            ])
            .arg("--out")
            .arg(out),
    );
    let (eval, m) = the_evaluation(out);
    assert!(m["mean_length"].as_f64().unwrap() >= 5.0, "{folder}: {m}");
    assert!(
        m["mean_vehicles_nearby"].as_f64().unwrap() >= 1.0,
        "{folder}: {m}"
    );
    let mut rdr = csv::Reader::from_path(eval.join("episodes.csv")).unwrap();
    let headers = rdr.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let (ttc, nearby) = (
        [
            col("obs_ttc_left"),
            col("obs_ttc_current"),
            col("obs_ttc_right"),
        ],
        col("nearby"),
    );
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    let distinct: std::collections::BTreeSet<String> = rows
        .iter()
        .flat_map(|r| ttc.iter().map(|&i| r[i].to_owned()).collect::<Vec<_>>())
        .collect();
    assert!(
        distinct.len() > 2,
        "{folder}: the observed TTCs never change: {distinct:?}"
    );
    let alone = rows.iter().filter(|r| &r[nearby] == "0").count();
    assert!(
        alone * 10 <= rows.len(),
        "{folder}: {alone} of {} steps with no one near",
        rows.len()
    );
    let summary = fs::read_to_string(out.join("summary.md")).unwrap();
    for reference in ["IDLE", "random", "SUMO"] {
        assert!(summary.contains(reference), "{folder}: {summary}");
    }
}

#[test]
fn a_public_on_ramp_runs_from_init_to_evaluation() {
    init_train_evaluate("ramp-merge", "ramp-moderate.sumocfg");
}

#[test]
fn a_public_interchange_runs_from_init_to_evaluation() {
    init_train_evaluate("bremen-interchange", "highway-moderate.sumocfg");
}

#[test]
fn a_public_straight_road_runs_from_init_to_evaluation() {
    init_train_evaluate("straight-2lane", "straight.sumocfg");
}

#[test]
fn an_openstreetmap_extract_becomes_a_scenario_that_runs() {
    let d = tempfile::tempdir().unwrap();
    let osm = common::root().join("tests/data/public/osm-braunschweig-a391-ramp/osm.xml");
    let dir = d.path().join("a391");
    let said = common::run(
        common::pinned_bin()
            .args(["scenario", "from-osm"])
            .arg(&osm)
            .arg("--out")
            .arg(&dir),
    );
    // The A 391 is signed 80 km/h: the targets are fractions of it, not 20-30 m/s.
    assert!(said.contains("22.2 m/s") && said.contains("ok"), "{said}");
    let ego = toml_of(&dir.join("osm.ego.toml"));
    assert_eq!(ego["speeds"]["of_limit"][2].as_float(), Some(1.0), "{ego}");
    let routes = fs::read_to_string(dir.join("osm.rou.xml")).unwrap();
    assert!(
        routes.contains("<flow") && routes.contains("type=\"traffic\""),
        "{routes}"
    );
    train_evaluate("osm", &dir.join("osm.sumocfg"), &d.path().join("run"));
    // A second conversion into the same place is refused.
    let again = common::pinned_bin()
        .args(["scenario", "from-osm"])
        .arg(&osm)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!again.status.success());
}

/// An ego file on road `B` of the public straight scenario (13.89 m/s, 50 km/h).
const SLOW_ROAD: &str = "[ego]\nroute = [\"B\"]\ndepart_lane = 0\ndepart_pos = 800.0\n\
                         depart_speed = 11.0\n[episode]\nduration_s = 20.0\nwarmup_s = 120.0\n";

#[test]
fn target_speeds_follow_the_roads_limit_where_the_ego_file_says_so() {
    let (d, cfg) = public("straight-2lane", "straight.sumocfg");
    let ego = d.path().join("straight.ego.toml");
    fs::write(&ego, SLOW_ROAD).unwrap();
    let text = common::run(common::pinned_bin().args(["scenario", "check"]).arg(&cfg));
    assert!(
        text.contains("warning") && text.contains("13.9 m/s"),
        "{text}"
    );
    fs::write(
        &ego,
        format!("{SLOW_ROAD}[speeds]\nof_limit = [0.667, 0.833, 1.0]\n"),
    )
    .unwrap();
    let text = common::run(common::pinned_bin().args(["scenario", "check"]).arg(&cfg));
    assert!(!text.contains("warning:"), "{text}");
    let out = d.path().join("idle");
    idle_on(&cfg, &out, &[]);
    let (_, m) = the_evaluation(&out);
    // IDLE keeps the middle target: 0.833 of 13.89 m/s, scored half-way between the others.
    let v = m["mean_speed"].as_f64().unwrap();
    assert!((v - 0.833 * 13.89).abs() < 0.6, "{m}");
    let score = m["speed_score"].as_f64().unwrap();
    assert!((score - 0.5).abs() < 0.1, "{m}");
}

#[test]
fn a_sumocfgs_output_files_go_under_the_run_one_directory_per_simulation() {
    let (d, cfg) = shipped_without_ego("highway-fast");
    fs::copy(
        common::root().join("sumo_nets/highway-fast.ego.toml"),
        d.path().join("highway-fast.ego.toml"),
    )
    .unwrap();
    fs::write(
        d.path().join("loops.add.xml"),
        "<additional><inductionLoop id=\"loop\" lane=\"e_main_0\" pos=\"900\" \
         period=\"10\" file=\"loops.xml\"/></additional>",
    )
    .unwrap();
    let text = fs::read_to_string(&cfg)
        .unwrap()
        .replace(
            "</configuration>",
            "<output><tripinfo-output value=\"trips.xml\"/></output></configuration>",
        )
        .replace("vtypes.add.xml", "vtypes.add.xml,loops.add.xml");
    fs::write(&cfg, text).unwrap();
    let out = d.path().join("run");
    idle_on(&cfg, &out, &["--jobs", "2"]);
    for f in ["trips.xml", "loops.xml"] {
        assert!(
            !d.path().join(f).exists(),
            "{f} written beside the scenario"
        );
    }
    let dirs: Vec<PathBuf> = fs::read_dir(out.join("sumo-output"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(dirs.len() >= 2, "one directory per simulation: {dirs:?}");
    for dir in &dirs {
        let trips = fs::read_to_string(dir.join("trips.xml")).unwrap();
        assert!(
            trips.contains("<tripinfos") || trips.contains("tripinfo"),
            "{dir:?}"
        );
        let loops = fs::read_to_string(dir.join("loops.xml")).unwrap();
        assert!(loops.contains("<interval"), "{dir:?}: {loops}");
    }
}

#[test]
fn an_episode_with_no_gap_anywhere_is_recorded_and_the_run_goes_on() {
    // Lane 1 of e_main is a parked column from 100 to 700 m: no gap within 300 m of the
    // ego's start (400 m) on any seed; lane 2 is free.
    let (d, cfg) = shipped_without_ego("highway-fast");
    let mut column = String::from("<routes>\n");
    for i in 0..86 {
        let pos = 100.0 + 7.0 * f64::from(i);
        column.push_str(&format!(
            "<vehicle id=\"parked{i}\" depart=\"0\" departLane=\"1\" departPos=\"{pos}\" \
             departSpeed=\"0\"><route edges=\"e_main e_out\"/>\
             <stop lane=\"e_main_1\" endPos=\"{}\" duration=\"100000\"/></vehicle>\n",
            pos + 0.5
        ));
    }
    column.push_str("</routes>\n");
    fs::write(d.path().join("column.rou.xml"), column).unwrap();
    let text = fs::read_to_string(&cfg).unwrap().replace(
        "highway-fast.rou.xml",
        "highway-fast.rou.xml,column.rou.xml",
    );
    fs::write(&cfg, text).unwrap();
    let ego = fs::read_to_string(common::root().join("sumo_nets/highway-fast.ego.toml")).unwrap();
    fs::write(d.path().join("highway-fast.ego.toml"), ego).unwrap();
    let out = d.path().join("run");
    idle_on(&cfg, &out, &[]);
    let (_, m) = the_evaluation(&out);
    assert_eq!(m["terminations"]["no_start"], 2, "{m}");
    assert_eq!(m["episodes"], 0, "{m}");
}

#[test]
fn check_warns_where_the_demand_is_more_than_the_road_carries() {
    // The Bremen game ships 7,500 vehicles per hour onto three lanes on purpose.
    let (_d, cfg) = public("bremen-interchange", "highway.sumocfg");
    let said = common::run(common::pinned_bin().args(["scenario", "init"]).arg(&cfg));
    assert!(
        said.contains("warning:") && said.contains("per lane") && said.contains("jam"),
        "{said}"
    );
    let (_d, cfg) = public("bremen-interchange", "highway-moderate.sumocfg");
    let said = common::run(common::pinned_bin().args(["scenario", "init"]).arg(&cfg));
    assert!(!said.contains("warning:"), "{said}");
}

#[test]
fn a_training_on_demand_that_runs_out_says_so() {
    // Continued traffic from 150 s on, the flows end at 200 s: the later episodes run alone.
    let (d, cfg) = shipped_without_ego("highway");
    fs::copy(
        common::root().join("sumo_nets/highway.ego.toml"),
        d.path().join("highway.ego.toml"),
    )
    .unwrap();
    let rou = d.path().join("highway.rou.xml");
    let flows = fs::read_to_string(&rou).unwrap();
    fs::write(&rou, flows.replace("end=\"100000\"", "end=\"200\"")).unwrap();
    let out = d.path().join("run");
    let said = common::run(
        common::pinned_bin()
            .args([
                "train",
                "--steps",
                "400",
                "--train-resets",
                "continue",
                "--net",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&out),
    );
    assert!(said.contains("had the ego alone"), "{said}");
    let log = sumo_llm_rl::agent::train::read_train_csv(&out.join("train.csv")).unwrap();
    let alone = log.iter().filter(|e| e.alone == Some(true)).count();
    assert!(alone > 0 && log[0].alone == Some(false), "{log:?}");
}
