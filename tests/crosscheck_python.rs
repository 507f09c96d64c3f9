//! Cross-check with SUMO's official Python client: for the same net and seed, the ego's and
//! its neighbours' speeds and positions over 200 steps read by our client equal those read by
//! `traci` (Python, from the provisioned `.venv`) to 1e-9.

use crate::common;

use std::collections::BTreeMap;
use std::process::Command;

use sumo_llm_rl::sim::traci::launch_options;
use sumo_llm_rl::traci::constants as tc;
use sumo_llm_rl::traci::{SubscriptionResponse, Value};

const STEPS: usize = 200;
const EGO_ID: &str = "ego";
const RANGE: f64 = 100.0;

#[derive(Debug, PartialEq, serde::Deserialize)]
struct Row {
    time: f64,
    ego: [f64; 3],
    others: BTreeMap<String, [f64; 3]>,
}

fn python_rows(net: &str, seed: u64) -> Vec<Row> {
    let sumo = common::pinned();
    let s = common::scenario(net);
    let python = sumo
        .python
        .clone()
        .expect("the pinned SUMO comes with a venv python");
    let mut opts = launch_options(sumo, &s.sumocfg, false);
    opts.seed = seed;
    let mut args = vec![sumo.sumo().display().to_string()];
    args.extend(opts.args());
    let start = s.ego.ego.main_start();
    let job = serde_json::json!({
        "sumo_args": args,
        "warmup": s.ego.episode.warmup_s,
        "route": start.route,
        "lane": start.depart_lane,
        "pos": start.depart_pos,
        "speed": start.depart_speed,
        "steps": STEPS,
        "range": RANGE,
    });
    let script = common::root().join("tests/python/traci_reference.py");
    let mut cmd = Command::new(python);
    cmd.arg(script).arg(job.to_string());
    if let Some(home) = &sumo.home {
        cmd.env("SUMO_HOME", home);
    }
    let out = cmd.output().expect("python runs");
    assert!(
        out.status.success(),
        "python traci failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).expect("json row"))
        .collect()
}

async fn rust_rows(net: &str, seed: u64) -> Vec<Row> {
    let (_proc, mut c) = common::client_with_ego(common::pinned(), net, seed).await;
    c.subscribe_vehicle_context(EGO_ID, RANGE, &[tc::VAR_SPEED, tc::VAR_POSITION], &[])
        .await
        .unwrap();
    let mut rows = Vec::new();
    for _ in 0..STEPS {
        let subs = c.simulation_step(0.0).await.unwrap();
        if !c.vehicle_ids().await.unwrap().iter().any(|v| v == EGO_ID) {
            break;
        }
        let mut others = BTreeMap::new();
        for sub in &subs {
            if let SubscriptionResponse::Context { objects, .. } = sub {
                for (id, vars) in objects {
                    if id == EGO_ID {
                        continue;
                    }
                    let speed = vars[0].value.as_ref().unwrap().as_f64().unwrap();
                    let Ok(Value::Position2D { x, y }) = vars[1].value else {
                        panic!("{vars:?}")
                    };
                    others.insert(id.clone(), [speed, x, y]);
                }
            }
        }
        let (x, y) = c.vehicle_position(EGO_ID).await.unwrap();
        rows.push(Row {
            time: c.time().await.unwrap(),
            ego: [c.vehicle_speed(EGO_ID).await.unwrap(), x, y],
            others,
        });
    }
    rows
}

fn compare(net: &str, py: &[Row], rs: &[Row]) {
    assert_eq!(py.len(), rs.len(), "{net}: step counts differ");
    assert!(py.len() >= 100, "{net}: only {} steps", py.len());
    let mut neighbours = 0;
    for (p, r) in py.iter().zip(rs) {
        assert!(
            (p.time - r.time).abs() < 1e-9,
            "{net}: time {} vs {}",
            p.time,
            r.time
        );
        for k in 0..3 {
            assert!(
                (p.ego[k] - r.ego[k]).abs() < 1e-9,
                "{net} t={}: ego {:?} vs {:?}",
                p.time,
                p.ego,
                r.ego
            );
        }
        let pk: Vec<_> = p.others.keys().collect();
        let rk: Vec<_> = r.others.keys().collect();
        assert_eq!(pk, rk, "{net} t={}: neighbour sets differ", p.time);
        for (id, pv) in &p.others {
            let rv = &r.others[id];
            for k in 0..3 {
                assert!(
                    (pv[k] - rv[k]).abs() < 1e-9,
                    "{net} t={} {id}: {pv:?} vs {rv:?}",
                    p.time
                );
            }
        }
        neighbours += p.others.len();
    }
    assert!(neighbours > 0, "{net}: the ego had no neighbours at all");
}

#[tokio::test]
async fn our_client_reads_what_the_python_client_reads() {
    for (net, seed) in [("highway", 11), ("merge", 5)] {
        let py = python_rows(net, seed);
        let rs = rust_rows(net, seed).await;
        compare(net, &py, &rs);
    }
}
