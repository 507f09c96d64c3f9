//! `--obs-mode paper` against highway-env itself: scripted scenes are built in highway-env
//! (PyPI, in the reference venv), observed through its TimeToCollision grid and the authors'
//! decoding, and the same geometry (as highway-env placed it, converted to SUMO's frame:
//! front bumpers, y up, lanes counted from the right) goes through our paper TTC. Every
//! expected value comes from highway-env.

// A test here is one table of cases or one scripted scene list, read top to bottom.
#![allow(clippy::too_many_lines)]

use crate::common;

use serde::Deserialize;
use serde_json::{json, Value};
use sumo_llm_rl::env::ttc_grid::{decode, grid_vehicles, EgoRoad};
use sumo_llm_rl::scenario::{EdgeInfo, NetInfo};
use sumo_llm_rl::sim::{EgoState, VehicleState};

#[derive(Debug, Deserialize)]
struct Placed {
    x: f64,
    y: f64,
    heading: f64,
    speed: f64,
    length: f64,
    road: [String; 2],
    lane: i32,
}

#[derive(Debug, Deserialize)]
struct PlacedEgo {
    #[serde(flatten)]
    v: Placed,
    target_speed: f64,
    lane_heading: f64,
}

#[derive(Debug, Deserialize)]
struct Road {
    from: String,
    to: String,
    lanes: u32,
}

#[derive(Debug, Deserialize)]
struct Observed {
    ego: PlacedEgo,
    others: Vec<Placed>,
    observation: [f64; 3],
    roads: Vec<Road>,
}

/// highway-env's network as a SUMO net: one edge per road (`from` + `to`), same nodes.
fn net_of(roads: &[Road]) -> NetInfo {
    let mut net = NetInfo::default();
    for r in roads {
        net.edges.insert(
            format!("{}{}", r.from, r.to),
            EdgeInfo {
                lanes: r.lanes,
                length: 1000.0,
                speed: 30.0,
                width: 4.0,
                from: r.from.clone(),
                to: r.to.clone(),
                lane_access: Vec::new(),
            },
        );
    }
    net
}

/// SUMO's heading (degrees clockwise from north, y up) of highway-env's (radians, y down).
fn sumo_angle(heading: f64) -> f64 {
    90.0 + heading.to_degrees()
}

/// A highway-env vehicle in SUMO's terms: front bumper, y flipped, lane index from the right.
fn to_sumo(p: &Placed, lanes_of: &NetInfo) -> VehicleState {
    let road = format!("{}{}", p.road[0], p.road[1]);
    let lanes = lanes_of.edges[&road].lanes as i32;
    let a = sumo_angle(p.heading).to_radians();
    VehicleState {
        id: String::new(),
        speed: p.speed,
        x: p.x + 0.5 * p.length * a.sin(),
        y: -p.y + 0.5 * p.length * a.cos(),
        angle: sumo_angle(p.heading),
        length: p.length,
        lane: lanes - 1 - p.lane,
        road,
        allowed_speed: 30.0,
    }
}

fn ours(o: &Observed) -> [f64; 3] {
    let net = net_of(&o.roads);
    let e = to_sumo(&o.ego.v, &net);
    let ego = EgoState {
        speed: e.speed,
        x: e.x,
        y: e.y,
        angle: e.angle,
        length: e.length,
        lane: e.lane,
        road: e.road.clone(),
        lane_pos: 0.0,
        lane_pos_lat: 0.0,
    };
    let others: Vec<VehicleState> = o.others.iter().map(|p| to_sumo(p, &net)).collect();
    let road = EgoRoad::of(&net, &ego);
    let vehicles = grid_vehicles(&net, &ego, &road, sumo_angle(o.ego.lane_heading), &others);
    decode(
        o.ego.target_speed,
        &vehicles,
        road.exists(&net, "passenger"),
        10.0,
        1.0,
    )
}

fn car(road: [&str; 2], lane: u32, s: f64, speed: f64) -> Value {
    json!({"road": road, "lane": lane, "s": s, "speed": speed})
}

fn truck(road: [&str; 2], lane: u32, s: f64, speed: f64) -> Value {
    json!({"road": road, "lane": lane, "s": s, "speed": speed, "length": 12.0})
}

fn highway(lanes: u32, ego_lane: u32, speed: f64, idx: u32, others: Vec<Value>) -> Value {
    json!({
        "env": "highway", "lanes": lanes,
        "ego": {"road": ["0", "1"], "lane": ego_lane, "s": 500.0, "speed": speed, "speed_index": idx},
        "others": others,
    })
}

fn merge(road: [&str; 2], lane: u32, s: f64, idx: u32, others: Vec<Value>) -> Value {
    json!({
        "env": "merge",
        "ego": {"road": road, "lane": lane, "s": s, "speed": 25.0, "speed_index": idx},
        "others": others,
    })
}

/// The scenes: highway-env lane 0 is the leftmost; the ego drives at s = 500 on highways.
fn scenes() -> Vec<Value> {
    const R: [&str; 2] = ["0", "1"];
    let mut s = Vec::new();
    for idx in 0..3 {
        // A slower leader in the ego's lane, at each speed index (20, 25, 30 m/s targets).
        s.push(highway(3, 1, 25.0, idx, vec![car(R, 1, 540.0, 15.0)]));
        // A faster follower closing from behind in the ego's lane.
        s.push(highway(3, 1, 25.0, idx, vec![car(R, 1, 460.0, 34.0)]));
        // Side lanes: a left leader, a right follower, a right leader moving away.
        s.push(highway(
            3,
            1,
            25.0,
            idx,
            vec![
                car(R, 0, 530.0, 18.0),
                car(R, 2, 470.0, 33.0),
                car(R, 2, 520.0, 40.0),
            ],
        ));
    }
    // Faster leader and slower follower: both moving away.
    s.push(highway(
        3,
        1,
        25.0,
        1,
        vec![car(R, 1, 530.0, 31.0), car(R, 1, 470.0, 20.0)],
    ));
    // Exactly the target speed is skipped; a hair slower is not.
    s.push(highway(3, 1, 27.0, 1, vec![car(R, 1, 520.0, 25.0)]));
    s.push(highway(3, 1, 27.0, 1, vec![car(R, 1, 520.0, 24.995)]));
    // The actual speed does not matter, the target does: at 20 m/s with target 30.
    s.push(highway(3, 1, 20.0, 2, vec![car(R, 1, 600.0, 22.0)]));
    // Overlapping alongside: slightly slower on the left, slightly faster on the right.
    s.push(highway(
        3,
        1,
        25.0,
        1,
        vec![car(R, 0, 502.0, 24.0), car(R, 2, 497.0, 26.0)],
    ));
    // Missing lanes: leftmost, rightmost, a one-lane road.
    s.push(highway(3, 0, 25.0, 1, vec![car(R, 1, 530.0, 20.0)]));
    s.push(highway(3, 2, 25.0, 1, vec![car(R, 1, 470.0, 32.0)]));
    s.push(highway(1, 0, 25.0, 1, vec![car(R, 0, 540.0, 10.0)]));
    // Two lanes away (4 lanes): outside the window.
    s.push(highway(4, 1, 25.0, 1, vec![car(R, 3, 520.0, 10.0)]));
    // Trucks (12 m): the margin is half the two lengths.
    s.push(highway(
        4,
        2,
        25.0,
        1,
        vec![truck(R, 2, 530.0, 20.0), truck(R, 1, 480.0, 30.0)],
    ));
    // Beyond the horizon; several in one lane (the nearest in time wins).
    s.push(highway(3, 1, 25.0, 2, vec![car(R, 1, 850.0, 0.0)]));
    s.push(highway(
        3,
        1,
        25.0,
        1,
        vec![
            car(R, 1, 600.0, 5.0),
            car(R, 1, 530.0, 22.0),
            car(R, 1, 450.0, 40.0),
        ],
    ));
    // Almost no closing speed close by (highway-env's not_zero), and whole-second TTCs.
    s.push(highway(3, 1, 25.0, 1, vec![car(R, 1, 506.0, 24.999)]));
    s.push(highway(3, 1, 25.0, 1, vec![car(R, 1, 535.0, 20.0)]));
    // A vehicle turning across (heading 0.3 rad): its speed projects on the ego's heading.
    s.push(highway(
        3,
        1,
        25.0,
        1,
        vec![json!({"road": R, "lane": 0, "s": 540.0, "speed": 30.0, "heading": 0.3})],
    ));
    // Merge: highway-env's roads a-b (2 lanes), b-c (3: lane 2 is the merge lane), c-d (2),
    // the ramp j-k and k-b (1 lane each).
    for idx in [0, 2] {
        // From the main road, the ramp's last part (another lane count) marks every lane.
        s.push(merge(
            ["a", "b"],
            1,
            180.0,
            idx,
            vec![car(["k", "b"], 0, 40.0, 15.0)],
        ));
        // The merge lane on b-c, seen from a-b: another road with another lane count.
        s.push(merge(
            ["a", "b"],
            1,
            200.0,
            idx,
            vec![car(["b", "c"], 2, 10.0, 12.0)],
        ));
    }
    // On b-c: the merge lane is the right lane of the same road.
    s.push(merge(
        ["b", "c"],
        1,
        20.0,
        1,
        vec![car(["b", "c"], 2, 40.0, 18.0)],
    ));
    // On the merge lane: no lane to the right; the main lane on its left.
    s.push(merge(
        ["b", "c"],
        2,
        20.0,
        1,
        vec![car(["b", "c"], 1, 35.0, 15.0)],
    ));
    // From b-c, c-d (2 lanes) downstream marks every lane; from a-b, c-d has the same count.
    s.push(merge(
        ["b", "c"],
        0,
        60.0,
        1,
        vec![car(["c", "d"], 0, 5.0, 10.0)],
    ));
    s.push(merge(
        ["a", "b"],
        0,
        220.0,
        2,
        vec![car(["c", "d"], 1, 2.0, 5.0)],
    ));
    // The ramp's first part (j-k) is not connected to a-b.
    s.push(merge(
        ["a", "b"],
        1,
        100.0,
        1,
        vec![car(["j", "k"], 0, 120.0, 10.0)],
    ));
    // On the ramp (one lane): the main road leads on into b-c, so it counts, everywhere.
    s.push(merge(
        ["k", "b"],
        0,
        30.0,
        1,
        vec![car(["a", "b"], 1, 200.0, 15.0)],
    ));
    s.push(merge(
        ["j", "k"],
        0,
        100.0,
        1,
        vec![car(["k", "b"], 0, 20.0, 12.0)],
    ));
    // Upstream on a-b, behind an ego on b-c, closing from behind.
    s.push(merge(
        ["b", "c"],
        1,
        10.0,
        0,
        vec![car(["a", "b"], 0, 200.0, 30.0)],
    ));
    s
}

#[test]
fn paper_ttc_equals_highway_env_in_scripted_scenes() {
    let scenes = scenes();
    assert!(scenes.len() >= 30, "{} scenes", scenes.len());
    let out = common::reference::run_script(
        "highway_env_ttc.py",
        &[],
        &serde_json::to_string(&scenes).unwrap(),
    );
    let observed: Vec<Observed> = serde_json::from_str(&out).unwrap();
    assert_eq!(observed.len(), scenes.len());
    let mut informative = 0;
    for (k, (scene, o)) in scenes.iter().zip(&observed).enumerate() {
        assert_eq!(
            ours(o),
            o.observation,
            "scene {k}: ours vs highway-env's\n{scene}"
        );
        if o.observation.iter().any(|t| *t > 1.0 && *t < 10.0) {
            informative += 1;
        }
    }
    // The scenes are not trivially empty: most put a TTC inside the horizon.
    assert!(
        informative >= 20,
        "{informative} scenes with a TTC inside the horizon"
    );
}
