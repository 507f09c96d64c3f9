//! Traffic variants seen in SUMO itself: the vehicles that a real SUMO inserts at another
//! demand scale, truck share, sigma and speed spread on the same seed, and the eval flags
//! that ask for them (recorded in metrics.json and config.toml, refused by name when out of
//! range).

use crate::common;

use sumo_llm_rl::traci::constants as tc;
use sumo_llm_rl::traci::launch;
use sumo_llm_rl::traffic::Traffic;

/// SUMO's vehicle variables for the driver imperfection and the speed factor.
const VAR_IMPERFECTION: u8 = 0x5d;
const VAR_SPEED_FACTOR: u8 = 0x5e;

/// One background vehicle after the warm-up: its type, sigma and speed factor.
#[derive(Debug)]
struct Vehicle {
    vtype: String,
    sigma: f64,
    speed_factor: f64,
}

/// Every vehicle on highway-fast after `t` seconds with `traffic`, SUMO seeded with 7.
fn vehicles(traffic: &Traffic, t: f64) -> Vec<Vehicle> {
    let s = common::scenario("highway-fast")
        .with_traffic(traffic)
        .unwrap();
    let mut opts = sumo_llm_rl::sim::traci::scenario_options(common::sumo(), &s, false);
    opts.seed = 7;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let (_proc, mut c) = launch(&opts).await.unwrap();
        c.simulation_step(t).await.unwrap();
        let mut out = Vec::new();
        for id in c.vehicle_ids().await.unwrap() {
            let get = tc::CMD_GET_VEHICLE_VARIABLE;
            let vtype = match c.get(get, tc::VAR_TYPE, &id, None).await.unwrap() {
                sumo_llm_rl::traci::Value::String(s) => s,
                v => panic!("type of {id}: {v:?}"),
            };
            let f = |v: sumo_llm_rl::traci::Value| v.as_f64().unwrap();
            out.push(Vehicle {
                vtype,
                sigma: f(c.get(get, VAR_IMPERFECTION, &id, None).await.unwrap()),
                speed_factor: f(c.get(get, VAR_SPEED_FACTOR, &id, None).await.unwrap()),
            });
        }
        c.close().await.unwrap();
        out
    })
}

fn with(f: impl FnOnce(&mut Traffic)) -> Traffic {
    let mut t = Traffic::default();
    f(&mut t);
    t
}

fn trucks(v: &[Vehicle]) -> usize {
    v.iter().filter(|v| v.vtype == "truck").count()
}

fn std_dev(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

#[test]
fn demand_scale_changes_how_many_vehicles_sumo_inserts() {
    let full = vehicles(&Traffic::default(), 200.0).len();
    let half = vehicles(&with(|t| t.demand_scale = 0.5), 200.0).len();
    let more = vehicles(&with(|t| t.demand_scale = 1.5), 200.0).len();
    assert!(full > 50, "{full} vehicles at 1x");
    let r = half as f64 / full as f64;
    assert!(
        (0.35..0.65).contains(&r),
        "0.5x: {half} against {full} at 1x"
    );
    assert!(
        more as f64 > 1.2 * full as f64,
        "1.5x: {more} against {full} at 1x"
    );
}

#[test]
fn truck_share_sets_the_mix() {
    let own = vehicles(&Traffic::default(), 200.0);
    let share = trucks(&own) as f64 / own.len() as f64;
    assert!((0.05..0.30).contains(&share), "the net's own 15 %: {share}");
    assert_eq!(
        trucks(&vehicles(&with(|t| t.truck_share = Some(0.0)), 200.0)),
        0
    );
    let all = vehicles(&with(|t| t.truck_share = Some(1.0)), 200.0);
    assert_eq!(trucks(&all), all.len());
    let half = vehicles(&with(|t| t.truck_share = Some(0.5)), 200.0);
    let share = trucks(&half) as f64 / half.len() as f64;
    assert!((0.35..0.65).contains(&share), "50 %: {share}");
}

#[test]
fn sigma_and_speed_spread_reach_every_background_vehicle() {
    let own = vehicles(&Traffic::default(), 120.0);
    assert!(own.iter().any(|v| v.sigma == 0.5) && own.iter().any(|v| v.sigma == 0.4));
    let v = vehicles(&with(|t| t.sigma = Some(0.1)), 120.0);
    assert!(v.iter().all(|v| (v.sigma - 0.1).abs() < 1e-9), "{v:?}");

    let cars = |v: &[Vehicle]| -> Vec<f64> {
        v.iter()
            .filter(|v| v.vtype == "car")
            .map(|v| v.speed_factor)
            .collect()
    };
    let spread = std_dev(&cars(&own));
    let none = cars(&vehicles(&with(|t| t.speed_spread = 0.0), 120.0));
    assert!(none.iter().all(|f| (f - 0.75).abs() < 1e-9), "{none:?}");
    // Halved: the types' cut-offs (0.60 ..= 0.95) barely bite; doubled they do.
    let narrow = std_dev(&cars(&vehicles(&with(|t| t.speed_spread = 0.5), 120.0)));
    let wide = std_dev(&cars(&vehicles(&with(|t| t.speed_spread = 2.0), 120.0)));
    assert!(
        spread > 0.05 && narrow < 0.65 * spread && wide > 1.1 * spread,
        "sd {narrow} at 0.5x, {spread} at 1x, {wide} at 2x"
    );
}

#[test]
fn eval_flags_are_recorded_and_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    common::ok(
        &common::idle_eval(2)
            .args(["--demand-scale", "1.5", "--truck-share", "0.3"])
            .args(["--sigma", "0.2", "--speed-spread", "0.5", "--no-baselines"])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap(),
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("eval/highway-fast/metrics.json")).unwrap())
            .unwrap();
    let t = &m["traffic"];
    assert_eq!(
        (t["demand_scale"].as_f64(), t["truck_share"].as_f64()),
        (Some(1.5), Some(0.3))
    );
    assert_eq!(
        (t["sigma"].as_f64(), t["speed_spread"].as_f64()),
        (Some(0.2), Some(0.5))
    );
    let cfg: toml::Table = std::fs::read_to_string(out.join("config.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let t = &cfg["env"]["traffic"];
    assert_eq!(t["demand_scale"].as_float(), Some(1.5));
    assert_eq!(t["truck_share"].as_float(), Some(0.3));

    for (flag, value) in [
        ("--demand-scale", "0"),
        ("--demand-scale", "5"),
        ("--truck-share", "1.1"),
        ("--sigma", "-0.5"),
        ("--speed-spread", "nan"),
    ] {
        let o = common::idle_eval(1)
            .args([flag, value])
            .arg("--out")
            .arg(dir.path().join("refused"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(flag),
            "{flag} {value}: {err}"
        );
    }
}

/// The `seed` column of an eval's episodes.csv, one value per episode.
fn episode_seeds(dir: &std::path::Path) -> Vec<u64> {
    let mut r = csv::Reader::from_path(dir.join("eval/merge/episodes.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let (e, s) = (
        h.iter().position(|c| c == "episode").unwrap(),
        h.iter().position(|c| c == "seed").unwrap(),
    );
    let mut seeds: Vec<(u64, u64)> = r
        .records()
        .map(|row| {
            let row = row.unwrap();
            (row[e].parse().unwrap(), row[s].parse().unwrap())
        })
        .collect();
    seeds.dedup();
    seeds.into_iter().map(|(_, s)| s).collect()
}

#[test]
fn an_episode_without_a_gap_runs_on_a_substitute_seed_for_every_agent() {
    // All cars at one desired speed on merge: on seed 2 the platoons leave the ego no gap.
    let dir = tempfile::tempdir().unwrap();
    let mut seeds = Vec::new();
    for agent in ["idle", "random"] {
        let out = dir.path().join(agent);
        common::ok(
            &common::pinned_bin()
                .args([
                    "eval",
                    "--agent",
                    agent,
                    "--net",
                    "merge",
                    "--episodes",
                    "5",
                ])
                .args(["--speed-spread", "0", "--no-baselines", "--out"])
                .arg(&out)
                .output()
                .unwrap(),
        );
        seeds.push(episode_seeds(&out));
    }
    assert_eq!(seeds[0], seeds[1], "IDLE and random drove other episodes");
    let stride = sumo_llm_rl::eval::NO_GAP_STRIDE;
    for (i, s) in seeds[0].iter().enumerate() {
        assert_eq!(s % stride, i as u64, "episode {i} ran seed {s}");
    }
    assert!(seeds[0].iter().any(|s| *s >= stride), "{:?}", seeds[0]);
}

#[test]
fn a_training_whose_seed_leaves_no_gap_starts_on_the_substitute_seed() {
    // The same traffic as above: seed 2 leaves the ego no gap, and a training's first reset
    // used to stop on it with "could not insert the ego".
    let dir = tempfile::tempdir().unwrap();
    let out = common::pinned_bin()
        .args([
            "train", "--net", "merge", "--seed", "2", "--steps", "60", "-q",
        ])
        .args(["--speed-spread", "0", "--out"])
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    common::ok(&out);
    assert_eq!(common::model_json(&dir.path().join("run"))["steps"], 60);
}
