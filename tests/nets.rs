//! The shipped scenarios: up-to-date builds, loadable configs, realistic traffic, and clear
//! errors for a user's broken scenario files.

use crate::common;

use std::fs;

use sumo_llm_rl::env::{Env, EnvConfig, StartKind};
use sumo_llm_rl::scenario::{self, Scenario};
use sumo_llm_rl::sim::traci::TraciSim;

#[test]
fn committed_nets_are_up_to_date() {
    let netconvert = common::pinned().netconvert();
    let dir = scenario::nets_dir(&common::root());
    let configs = scenario::netconvert_configs(&dir);
    assert_eq!(configs.len(), 3, "{configs:?}");
    let tmp = tempfile::tempdir().unwrap();
    for cfg in configs {
        let stem = cfg.file_stem().unwrap().to_string_lossy().into_owned();
        let fresh = tmp.path().join(format!("{stem}.net.xml"));
        scenario::run_netconvert(&netconvert, &cfg, Some(&fresh)).unwrap();
        let committed = fs::read_to_string(dir.join(format!("{stem}.net.xml"))).unwrap();
        let fresh = fs::read_to_string(&fresh).unwrap();
        assert!(
            scenario::strip_generated_header(&committed)
                == scenario::strip_generated_header(&fresh),
            "sumo_nets/{stem}.net.xml is stale: run `cargo run -- nets build`"
        );
    }
}

#[test]
fn shipped_scenarios_match_the_paper_setup() {
    let h = common::scenario("highway.sumocfg");
    assert_eq!(h.step_length, 0.1);
    assert_eq!(h.substeps_per_second(), 10);
    assert_eq!(h.ego.episode.duration_s, 40.0);
    assert_eq!(h.net.edges[&h.ego.ego.route[0]].lanes, 4);
    let f = common::scenario("highway-fast");
    assert_eq!(f.step_length, 0.2);
    assert_eq!(f.substeps_per_second(), 5);
    assert_eq!(f.ego.episode.duration_s, 30.0);
    assert_eq!(f.net.edges[&f.ego.ego.route[0]].lanes, 3);
    let m = common::scenario("merge");
    assert_eq!(m.step_length, 0.1);
    assert_eq!(m.net.edges[&m.ego.ego.route[0]].lanes, 2);
    assert!(m.ego.ego.ramp.is_some(), "merge offers a ramp start");
    assert!(
        m.ego.episode.goal.is_some(),
        "merge ends past the merge zone"
    );
    // Long enough for 40 s at 30 m/s from the ego's start.
    let route_len: f64 = h.ego.ego.route.iter().map(|e| h.net.edges[e].length).sum();
    assert!(
        route_len - h.ego.ego.depart_pos >= 1200.0 + 200.0,
        "{route_len}"
    );
}

fn env(name: &str, start: StartKind) -> Env {
    let s = common::scenario(name);
    let sim = TraciSim::for_scenario(common::sumo(), &s, 1, false).unwrap();
    Env::new(Box::new(sim), s, EnvConfig::default(), start).unwrap()
}

/// (vehicles within 200 m at the start, followers within 150 m behind a slow ego 20 s later)
fn vehicles_around_ego(name: &str, seed: u64) -> (usize, usize) {
    let mut env = env(name, StartKind::Main);
    env.reset(seed).unwrap();
    let sim = env.sim_mut();
    let f = sim.step().unwrap();
    let at_start = f.neighbours.len();
    let ego = f.ego.unwrap();
    let at_start = f
        .neighbours
        .iter()
        .filter(|n| (n.x - ego.x).hypot(n.y - ego.y) <= 200.0)
        .count()
        .min(at_start);
    // A slow ego is caught up by followers: flows keep feeding traffic from upstream.
    sim.set_ego_speed(15.0).unwrap();
    let mut behind = 0;
    let steps = (20.0 / sim.info().step_length).round() as usize;
    for _ in 0..steps {
        let f = sim.step().unwrap();
        if let Some(e) = &f.ego {
            behind = f
                .neighbours
                .iter()
                .filter(|n| n.x < e.x && e.x - n.x < 150.0)
                .count();
        }
    }
    (at_start, behind)
}

#[test]
fn traffic_surrounds_the_ego_and_keeps_coming() {
    for (name, min_nearby) in [("highway", 12), ("highway-fast", 6), ("merge", 2)] {
        let (nearby, behind) = vehicles_around_ego(name, 1);
        assert!(
            nearby >= min_nearby,
            "{name}: {nearby} vehicles within 200 m"
        );
        assert!(behind >= 1, "{name}: nobody caught up with a slow ego");
    }
}

#[test]
fn the_merge_ego_can_start_on_the_ramp() {
    let mut env = env("merge", StartKind::Ramp);
    let info = env.reset(2).unwrap();
    assert_eq!(info.lane, "ramp_0");
    let f = env.sim_mut().step().unwrap();
    assert_eq!(f.ego.unwrap().road, "ramp");
}

fn user_scenario(ego_toml: Option<&str>) -> (tempfile::TempDir, std::path::PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let src = scenario::nets_dir(&common::root());
    for f in fs::read_dir(&src).unwrap() {
        let p = f.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        if n.starts_with("highway-fast.") && !n.ends_with(".ego.toml") || n == "vtypes.add.xml" {
            fs::copy(&p, d.path().join(n.replace("highway-fast", "mine"))).unwrap();
        }
    }
    // The copied sumocfg still names highway-fast.* files.
    let cfg = d.path().join("mine.sumocfg");
    let text = fs::read_to_string(&cfg)
        .unwrap()
        .replace("highway-fast.", "mine.");
    fs::write(&cfg, text).unwrap();
    if let Some(t) = ego_toml {
        fs::write(d.path().join("mine.ego.toml"), t).unwrap();
    }
    (d, cfg)
}

const GOOD: &str = r#"
[ego]
route = ["e_main", "e_out"]
depart_lane = 2
depart_pos = 100.0
[episode]
duration_s = 20.0
warmup_s = 30.0
"#;

#[test]
fn a_users_own_network_works_and_its_errors_name_the_problem() {
    let (_d, cfg) = user_scenario(Some(GOOD));
    let s = Scenario::load(cfg.to_str().unwrap(), &common::root()).unwrap();
    assert_eq!(s.name, "mine");
    assert_eq!(s.ego.ego.depart_speed, 25.0, "default depart speed");

    let (_d, cfg) = user_scenario(None);
    let e = Scenario::load(cfg.to_str().unwrap(), &common::root())
        .unwrap_err()
        .to_string();
    assert!(e.contains("mine.ego.toml") && e.contains("configs"), "{e}");

    let (_d, cfg) = user_scenario(Some("[ego]\nroute = [\"e_main\"\n"));
    let e = Scenario::load(cfg.to_str().unwrap(), &common::root())
        .unwrap_err()
        .to_string();
    assert!(e.contains("mine.ego.toml"), "{e}");

    let (_d, cfg) = user_scenario(Some(&GOOD.replace("\"e_out\"", "\"e_nowhere\"")));
    let e = Scenario::load(cfg.to_str().unwrap(), &common::root())
        .unwrap_err()
        .to_string();
    assert!(e.contains("ego.route") && e.contains("e_nowhere"), "{e}");

    let (_d, cfg) = user_scenario(Some(&GOOD.replace("depart_lane = 2", "depart_lane = 3")));
    let e = Scenario::load(cfg.to_str().unwrap(), &common::root())
        .unwrap_err()
        .to_string();
    assert!(e.contains("ego.depart_lane") && e.contains("3 lane"), "{e}");

    let (_d, cfg) = user_scenario(Some(&GOOD.replace("warmup_s", "warm_up")));
    let e = Scenario::load(cfg.to_str().unwrap(), &common::root())
        .unwrap_err()
        .to_string();
    assert!(e.contains("warm_up"), "{e}");

    let e = Scenario::load("no-such-net", &common::root())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no-such-net") && e.contains("merge.sumocfg"),
        "{e}"
    );
}

/// Runs IDLE for a few steps of one episode: the ego must be inserted and drive.
fn drives(s: Scenario) {
    let sim = TraciSim::for_scenario(common::sumo(), &s, 1, false).unwrap();
    let mut env = Env::new(Box::new(sim), s, EnvConfig::default(), StartKind::Main).unwrap();
    env.reset(0).unwrap();
    for _ in 0..3 {
        let out = env.step(sumo_llm_rl::env::Action::Idle).unwrap();
        assert!(out.record.speed > 10.0, "{:?}", out.record);
    }
}

#[test]
fn a_scenario_without_an_ego_type_gets_ours_with_the_lane_model_it_needs() {
    // Our nets define their own: nothing is added.
    assert!(common::scenario("merge").ego_type.is_none());
    let (d, cfg) = user_scenario(Some(GOOD));
    let types = d.path().join("vtypes.add.xml");
    let text = fs::read_to_string(&types).unwrap();
    let start = text.find("<vType id=\"ego\"").unwrap();
    let end = start + text[start..].find("/>").unwrap() + 2;
    fs::write(&types, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let s = Scenario::load(cfg.to_str().unwrap(), &common::root()).unwrap();
    let added = fs::read_to_string(s.ego_type.as_ref().unwrap()).unwrap();
    assert!(
        added.contains("id=\"ego\"") && added.contains("\"LC2013\""),
        "{added}"
    );
    drives(s);
    // Under the sublane model (whose background types leave SUMO to choose theirs), LC2013
    // is refused by SUMO: the ego's type is SL2015.
    let text = fs::read_to_string(&types).unwrap();
    fs::write(&types, text.replace(" laneChangeModel=\"LC2013\"", "")).unwrap();
    let sumocfg = fs::read_to_string(&cfg).unwrap().replace(
        "<lanechange.duration value=\"1.0\"/>",
        "<lateral-resolution value=\"0.8\"/>",
    );
    assert!(sumocfg.contains("lateral-resolution"));
    fs::write(&cfg, sumocfg).unwrap();
    let s = Scenario::load(cfg.to_str().unwrap(), &common::root()).unwrap();
    let added = fs::read_to_string(s.ego_type.as_ref().unwrap()).unwrap();
    assert!(added.contains("\"SL2015\""), "{added}");
    drives(s);
}

/// A two-way road as netconvert builds it: `E1` (three lanes east, the rightmost a shoulder
/// only emergency vehicles may use) and `-E1` (three lanes west, busy); the ego on `E1`'s
/// middle lane. Returns the directory and the `.sumocfg`.
fn two_way_road() -> (tempfile::TempDir, std::path::PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n);
    fs::write(
        p("two.nod.xml"),
        "<nodes><node id=\"A\" x=\"0\" y=\"0\"/><node id=\"B\" x=\"2000\" y=\"0\"/></nodes>",
    )
    .unwrap();
    fs::write(
        p("two.edg.xml"),
        "<edges><edge id=\"E1\" from=\"A\" to=\"B\" numLanes=\"3\" speed=\"33\">\
         <lane index=\"0\" allow=\"emergency\"/></edge>\
         <edge id=\"-E1\" from=\"B\" to=\"A\" numLanes=\"3\" speed=\"33\"/></edges>",
    )
    .unwrap();
    let out = std::process::Command::new(common::pinned().netconvert())
        .args(["--node-files", "two.nod.xml", "--edge-files", "two.edg.xml"])
        .args(["--no-turnarounds", "true", "-o", "two.net.xml"])
        .current_dir(d.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    fs::write(
        p("two.rou.xml"),
        "<routes><route id=\"back\" edges=\"-E1\"/>\
         <flow id=\"oncoming\" route=\"back\" begin=\"0\" end=\"100000\" vehsPerHour=\"4000\" \
         departLane=\"random\" departSpeed=\"max\"/></routes>",
    )
    .unwrap();
    fs::write(
        p("two.sumocfg"),
        "<configuration><input><net-file value=\"two.net.xml\"/>\
         <route-files value=\"two.rou.xml\"/></input>\
         <time><step-length value=\"0.2\"/></time>\
         <processing><lanechange.duration value=\"1.0\"/></processing></configuration>",
    )
    .unwrap();
    fs::write(
        p("two.ego.toml"),
        "[ego]\nroute = [\"E1\"]\ndepart_lane = 1\ndepart_pos = 300.0\n\
         [episode]\nduration_s = 20.0\nwarmup_s = 80.0\n",
    )
    .unwrap();
    let cfg = p("two.sumocfg");
    (d, cfg)
}

#[test]
fn oncoming_traffic_and_a_closed_lane_are_no_traffic_and_no_lane() {
    use sumo_llm_rl::env::{Action, ObsMode};
    let (_d, cfg) = two_way_road();
    for mode in [ObsMode::Paper, ObsMode::Geometric] {
        let s = Scenario::load(cfg.to_str().unwrap(), &common::root()).unwrap();
        assert_eq!(s.ego_class, "passenger");
        let sim = TraciSim::for_scenario(common::sumo(), &s, 1, false).unwrap();
        let mut ec = EnvConfig::default();
        ec.observation.mode = mode;
        let (horizon, missing) = (ec.observation.horizon_s, ec.observation.missing_lane_ttc);
        let mut env = Env::new(Box::new(sim), s, ec, StartKind::Main).unwrap();
        let info = env.reset(0).unwrap();
        assert_eq!(
            info.observation.ttc,
            [horizon, horizon, missing],
            "{mode:?}"
        );
        // The shoulder (lane 0) is closed to the ego: no change is requested.
        let out = env.step(Action::LaneRight).unwrap();
        assert!(out.record.lc_commanded && !out.record.lc_executed);
        let mut oncoming_close = 0;
        for _ in 0..8 {
            let out = env.step(Action::Idle).unwrap();
            assert_eq!(out.record.lane, 1, "{mode:?}");
            // Only oncoming traffic on the road: nothing to collide with in any lane.
            let ttc = out.observation.ttc;
            assert_eq!(
                ttc,
                [horizon, horizon, missing],
                "{mode:?}: {:?}",
                out.record
            );
            let (ego, others) = env.surroundings().unwrap();
            oncoming_close += others
                .iter()
                .filter(|o| o.road == "-E1" && o.lane == 1 && (o.x - ego.x).abs() < 150.0)
                .count();
        }
        // The old reading took `-E1` for a road leading into `E1` and these for the ego's
        // own lane.
        assert!(oncoming_close >= 4, "{mode:?}: {oncoming_close}");
        let out = env.step(Action::LaneLeft).unwrap();
        assert!(out.record.lc_executed, "the open lane still takes a change");
    }
}
