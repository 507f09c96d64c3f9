//! Our TraCI client against real SUMO processes (the pinned 1.28 by default; any other via
//! `SUMO_UNDER_TEST`, e.g. Debian's 1.15 in CI).

mod common;

use std::time::{Duration, Instant};

use sumo_llm_rl::traci::constants as tc;
use sumo_llm_rl::traci::launcher::process_exists;
use sumo_llm_rl::traci::{
    launch, Filter, LaunchOptions, SubscriptionResponse, TraciError, Value, VehicleSpec,
};

fn opts(net: &str) -> LaunchOptions {
    let s = common::scenario(net);
    let mut o = sumo_llm_rl::sim::traci::launch_options(common::sumo(), &s.sumocfg, false);
    o.io_timeout = Duration::from_secs(20);
    o
}

fn probe(route: &str, lane: u32, pos: f64, speed: f64) -> VehicleSpec {
    VehicleSpec {
        route: route.into(),
        vtype: "ego".into(),
        depart: "now".into(),
        depart_lane: lane.to_string(),
        depart_pos: pos.to_string(),
        depart_speed: speed.to_string(),
    }
}

#[tokio::test]
async fn handshake_reports_a_supported_api_version() {
    let (proc, client) = launch(&opts("highway-fast")).await.unwrap();
    let v = client.version().clone();
    assert!(v.api >= tc::MIN_API_VERSION, "{v:?}");
    assert!(
        v.sumo.contains(&common::sumo().version),
        "handshake says {:?}, binary says {}",
        v.sumo,
        common::sumo().version
    );
    client.close().await.unwrap();
    proc.shutdown(Duration::from_secs(5));
}

#[tokio::test]
async fn time_advances_by_the_step_length() {
    let (_proc, mut c) = launch(&opts("highway-fast")).await.unwrap();
    let dt = c.delta_t().await.unwrap();
    assert!(
        (dt - 0.2).abs() < 1e-12,
        "highway-fast steps 0.2 s, SUMO says {dt}"
    );
    assert_eq!(c.time().await.unwrap(), 0.0);
    for k in 1..=5 {
        c.simulation_step(0.0).await.unwrap();
        let t = c.time().await.unwrap();
        assert!((t - f64::from(k) * dt).abs() < 1e-9, "step {k}: t = {t}");
    }
    c.simulation_step(10.0).await.unwrap();
    assert!((c.time().await.unwrap() - 10.0).abs() < 1e-9);
    // A target in the past does nothing.
    c.simulation_step(5.0).await.unwrap();
    assert!((c.time().await.unwrap() - 10.0).abs() < 1e-9);
}

#[tokio::test]
async fn added_vehicle_reports_the_speed_and_lane_sumo_gives_it() {
    let (_proc, mut c) = launch(&opts("highway-fast")).await.unwrap();
    c.route_add("probe_route", &["e_main".into(), "e_out".into()])
        .await
        .unwrap();
    assert!(c
        .route_ids()
        .await
        .unwrap()
        .contains(&"probe_route".to_string()));
    c.vehicle_add("probe", &probe("probe_route", 2, 300.0, 20.0))
        .await
        .unwrap();
    c.simulation_step(0.0).await.unwrap();
    assert!(c
        .departed_ids()
        .await
        .unwrap()
        .contains(&"probe".to_string()));
    assert_eq!(c.vehicle_lane_index("probe").await.unwrap(), 2);
    assert_eq!(c.vehicle_lane_id("probe").await.unwrap(), "e_main_2");
    assert_eq!(c.vehicle_road_id("probe").await.unwrap(), "e_main");
    assert!((c.vehicle_speed("probe").await.unwrap() - 20.0).abs() < 1e-9);
    assert!((c.vehicle_lane_position("probe").await.unwrap() - 300.0).abs() < 1e-9);
    assert!((c.vehicle_length("probe").await.unwrap() - 5.0).abs() < 1e-9);
    assert_eq!(c.edge_lane_count("e_main").await.unwrap(), 3);
    assert!(c.lane_length("e_main_0").await.unwrap() > 1000.0);
    assert!(c.lane_max_speed("e_main_0").await.unwrap() > 30.0);
    assert!(c
        .vehicle_ids()
        .await
        .unwrap()
        .contains(&"probe".to_string()));

    // Setters act: a set speed is held, a lane change happens, moveTo moves.
    c.vehicle_set_speed_mode("probe", 0).await.unwrap();
    c.vehicle_set_lane_change_mode("probe", 0).await.unwrap();
    c.vehicle_set_speed("probe", 15.0).await.unwrap();
    c.vehicle_change_lane("probe", 1, 1.0).await.unwrap();
    c.vehicle_set_color("probe", (255, 0, 0, 255))
        .await
        .unwrap();
    for _ in 0..10 {
        c.simulation_step(0.0).await.unwrap();
    }
    assert!((c.vehicle_speed("probe").await.unwrap() - 15.0).abs() < 1e-9);
    assert_eq!(c.vehicle_lane_index("probe").await.unwrap(), 1);
    c.vehicle_slow_down("probe", 10.0, 1.0).await.unwrap();
    c.vehicle_move_to("probe", "e_main_0", 900.0).await.unwrap();
    c.simulation_step(0.0).await.unwrap();
    assert_eq!(c.vehicle_lane_index("probe").await.unwrap(), 0);
    let p = c.vehicle_lane_position("probe").await.unwrap();
    assert!((900.0..905.0).contains(&p), "after moveTo: {p}");
    let (x, _y) = c.vehicle_position("probe").await.unwrap();
    assert!(x > 900.0, "{x}");
    // SUMO derives the heading from the last movement, which moveTo made sideways; after a
    // few normal steps the vehicle heads east along the road again.
    for _ in 0..5 {
        c.simulation_step(0.0).await.unwrap();
    }
    let a = c.vehicle_angle("probe").await.unwrap();
    assert!((a - 90.0).abs() < 0.1, "angle {a}");
    assert_eq!(c.vehicle_lane_index("probe").await.unwrap(), 0);
    c.vehicle_remove("probe").await.unwrap();
    c.simulation_step(0.0).await.unwrap();
    assert!(!c
        .vehicle_ids()
        .await
        .unwrap()
        .contains(&"probe".to_string()));
}

#[tokio::test]
async fn unknown_vehicle_returns_sumos_own_error() {
    let (_proc, mut c) = launch(&opts("highway-fast")).await.unwrap();
    let e = c.vehicle_speed("no-such-vehicle").await.unwrap_err();
    match &e {
        TraciError::Sumo { message, .. } => {
            assert!(
                message.contains("no-such-vehicle") && message.contains("not known"),
                "{message}"
            );
        }
        other => panic!("expected SUMO's error, got {other:?}"),
    }
    // The connection stays usable after a command error.
    c.simulation_step(0.0).await.unwrap();
}

#[tokio::test]
async fn leader_neighbours_and_batches() {
    let (_proc, mut c) = launch(&opts("highway-fast")).await.unwrap();
    c.route_add("r", &["e_main".into(), "e_out".into()])
        .await
        .unwrap();
    c.vehicle_add("front", &probe("r", 1, 400.0, 10.0))
        .await
        .unwrap();
    c.vehicle_add("back", &probe("r", 1, 350.0, 10.0))
        .await
        .unwrap();
    c.vehicle_add("side", &probe("r", 2, 380.0, 10.0))
        .await
        .unwrap();
    c.simulation_step(0.0).await.unwrap();
    let (id, gap) = c.vehicle_leader("back", 100.0).await.unwrap().unwrap();
    assert_eq!(id, "front");
    // gap = 400 - 350 - length(5) - minGap
    assert!(gap > 40.0 && gap < 45.0, "{gap}");
    assert_eq!(c.vehicle_leader("front", 100.0).await.unwrap(), None);
    // mode 0b011: right side? no: bit0 = right, bit1 = leaders. Left leaders of "back":
    let left_leaders = c.vehicle_neighbors("back", 0b010).await.unwrap();
    assert_eq!(left_leaders.len(), 1, "{left_leaders:?}");
    assert_eq!(left_leaders[0].0, "side");

    // Several requests in one message come back in order.
    use sumo_llm_rl::traci::protocol::{self, Reply};
    let replies = c
        .batch(&[
            protocol::get(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_SPEED, "front", None),
            protocol::get(
                tc::CMD_GET_VEHICLE_VARIABLE,
                tc::VAR_LANE_INDEX,
                "side",
                None,
            ),
            protocol::get(tc::CMD_GET_SIM_VARIABLE, tc::VAR_TIME, "", None),
        ])
        .await
        .unwrap();
    assert_eq!(replies.len(), 3);
    assert_eq!(replies[1], Reply::Value(Value::Int(2)));
    assert!(matches!(replies[2], Reply::Value(Value::Double(t)) if t > 0.0));
}

const EGO_ID: &str = "ego";

fn var(vars: &[sumo_llm_rl::traci::VarResult], id: u8) -> &Value {
    vars.iter()
        .find(|v| v.var == id)
        .and_then(|v| v.value.as_ref().ok())
        .unwrap_or_else(|| panic!("variable 0x{id:02x} missing in {vars:?}"))
}

#[tokio::test]
async fn subscription_results_equal_plain_getters() {
    let (_proc, mut c) = common::client_with_ego(common::sumo(), "highway-fast", 7).await;
    let vars = [
        tc::VAR_SPEED,
        tc::VAR_LANE_INDEX,
        tc::VAR_ROAD_ID,
        tc::VAR_LANEPOSITION,
        tc::VAR_POSITION,
        tc::VAR_ANGLE,
        tc::VAR_LEADER,
    ];
    c.subscribe_vehicle(EGO_ID, &vars, &[(tc::VAR_LEADER, Value::Double(200.0))])
        .await
        .unwrap();
    c.subscribe_vehicle_context(EGO_ID, 200.0, &[tc::VAR_SPEED, tc::VAR_LANEPOSITION], &[])
        .await
        .unwrap();
    let mut neighbours_seen = 0;
    for _ in 0..20 {
        let subs = c.simulation_step(0.0).await.unwrap();
        let ego = subs
            .iter()
            .find_map(|s| match s {
                SubscriptionResponse::Variable { object, vars, .. } if object == EGO_ID => {
                    Some(vars.clone())
                }
                _ => None,
            })
            .expect("ego results");
        assert_eq!(
            var(&ego, tc::VAR_SPEED).as_f64().unwrap(),
            c.vehicle_speed(EGO_ID).await.unwrap()
        );
        assert_eq!(
            var(&ego, tc::VAR_LANE_INDEX).as_i32().unwrap(),
            c.vehicle_lane_index(EGO_ID).await.unwrap()
        );
        assert_eq!(
            var(&ego, tc::VAR_ROAD_ID).as_str().unwrap(),
            c.vehicle_road_id(EGO_ID).await.unwrap()
        );
        assert_eq!(
            var(&ego, tc::VAR_LANEPOSITION).as_f64().unwrap(),
            c.vehicle_lane_position(EGO_ID).await.unwrap()
        );
        let (x, y) = c.vehicle_position(EGO_ID).await.unwrap();
        assert_eq!(var(&ego, tc::VAR_POSITION), &Value::Position2D { x, y });
        assert_eq!(
            var(&ego, tc::VAR_ANGLE).as_f64().unwrap(),
            c.vehicle_angle(EGO_ID).await.unwrap()
        );
        let leader =
            sumo_llm_rl::traci::client::parse_leader(var(&ego, tc::VAR_LEADER), EGO_ID).unwrap();
        assert_eq!(leader, c.vehicle_leader(EGO_ID, 200.0).await.unwrap());
        for s in &subs {
            if let SubscriptionResponse::Context { objects, .. } = s {
                for (id, vars) in objects {
                    assert_eq!(
                        var(vars, tc::VAR_SPEED).as_f64().unwrap(),
                        c.vehicle_speed(id).await.unwrap()
                    );
                    assert_eq!(
                        var(vars, tc::VAR_LANEPOSITION).as_f64().unwrap(),
                        c.vehicle_lane_position(id).await.unwrap()
                    );
                    neighbours_seen += 1;
                }
            }
        }
    }
    assert!(neighbours_seen > 20, "the warmed-up road has neighbours");
}

#[tokio::test]
async fn context_filters_narrow_to_leaders_and_followers() {
    let (_proc, mut c) = common::client_with_ego(common::sumo(), "highway", 3).await;
    let all = c
        .subscribe_vehicle_context(EGO_ID, 200.0, &[tc::VAR_LANE_INDEX], &[])
        .await
        .unwrap();
    let n_all = match all {
        Some(SubscriptionResponse::Context { objects, .. }) => objects.len(),
        other => panic!("{other:?}"),
    };
    // Re-subscribing replaces the subscription; with filters only the nearest leader and
    // follower on the ego's lane and its two neighbours remain (at most 6 + the ego).
    c.subscribe_vehicle_context(
        EGO_ID,
        200.0,
        &[tc::VAR_LANE_INDEX],
        &[Filter::Lanes(vec![-1, 0, 1]), Filter::LeadFollow],
    )
    .await
    .unwrap();
    let subs = c.simulation_step(0.0).await.unwrap();
    let filtered = subs
        .iter()
        .find_map(|s| match s {
            SubscriptionResponse::Context { objects, .. } => Some(objects.clone()),
            _ => None,
        })
        .expect("context results");
    assert!(n_all > 7, "dense highway: {n_all} vehicles within 200 m");
    assert!(
        filtered.iter().filter(|(id, _)| id != EGO_ID).count() <= 6,
        "{filtered:?}"
    );
    assert!(!filtered.is_empty());
}

#[tokio::test]
async fn save_and_load_state_restore_time_and_vehicles() {
    // SUMO writes states with 2 decimals unless told otherwise; the environment no longer
    // uses states, so the launcher does not ask for more.
    let mut o = opts("highway-fast");
    o.extra_args = vec!["--save-state.precision".into(), "17".into()];
    let (_proc, mut c) = launch(&o).await.unwrap();
    c.simulation_step(30.0).await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("state.xml");
    let file = file.to_str().unwrap();
    c.save_state(file).await.unwrap();
    let ids_then = c.vehicle_ids().await.unwrap();
    let first = ids_then[0].clone();
    let pos_then = c.vehicle_lane_position(&first).await.unwrap();
    c.simulation_step(40.0).await.unwrap();
    c.load_state(file).await.unwrap();
    assert!((c.time().await.unwrap() - 30.0).abs() < 1e-9);
    assert_eq!(c.vehicle_ids().await.unwrap(), ids_then);
    assert_eq!(c.vehicle_lane_position(&first).await.unwrap(), pos_then);
    assert!(c.min_expected_vehicles().await.unwrap() > 0);
    let _ = c.arrived_ids().await.unwrap();
    let _ = c.teleport_starting_ids().await.unwrap();
}

#[tokio::test]
async fn collisions_are_reported_with_their_kind() {
    let (_proc, mut c) = {
        let mut o = opts("highway-fast");
        o.collision_action = "warn".into();
        launch(&o).await.unwrap()
    };
    c.route_add("r", &["e_main".into(), "e_out".into()])
        .await
        .unwrap();
    // Inserted one after the other: SUMO refuses to insert a fast vehicle that could not
    // stop behind a standing one.
    c.vehicle_add("fast", &probe("r", 0, 400.0, 30.0))
        .await
        .unwrap();
    c.simulation_step(0.0).await.unwrap();
    c.vehicle_set_speed_mode("fast", 0).await.unwrap();
    c.vehicle_set_lane_change_mode("fast", 0).await.unwrap();
    c.vehicle_set_speed("fast", 30.0).await.unwrap();
    c.vehicle_add("stopped", &probe("r", 0, 560.0, 0.0))
        .await
        .unwrap();
    c.simulation_step(0.0).await.unwrap();
    assert!(c
        .vehicle_ids()
        .await
        .unwrap()
        .contains(&"stopped".to_string()));
    c.vehicle_set_speed("stopped", 0.0).await.unwrap();
    let mut found = Vec::new();
    for _ in 0..50 {
        c.simulation_step(0.0).await.unwrap();
        let cols = c.collisions().await.unwrap();
        if !cols.is_empty() {
            assert!(c
                .colliding_ids()
                .await
                .unwrap()
                .contains(&"fast".to_string()));
            found = cols;
            break;
        }
    }
    let col = found.first().expect("a rear-end collision within 10 s");
    assert_eq!(col.collider, "fast");
    assert_eq!(col.victim, "stopped");
    assert_eq!(
        col.kind, "collision",
        "SUMO calls a rear-end a plain collision"
    );
    assert_eq!(col.lane, "e_main_0");
}

#[tokio::test]
async fn a_sumo_that_dies_mid_run_gives_an_error_not_a_hang() {
    let (mut proc, mut c) = launch(&opts("highway-fast")).await.unwrap();
    c.simulation_step(0.0).await.unwrap();
    proc.kill();
    let t = Instant::now();
    let e = c.simulation_step(0.0).await.unwrap_err();
    assert!(
        matches!(e, TraciError::Closed | TraciError::Io { .. }),
        "{e:?}"
    );
    assert!(
        t.elapsed() < Duration::from_secs(15),
        "took {:?}",
        t.elapsed()
    );
}

#[tokio::test]
async fn no_orphan_sumo_after_the_client_is_dropped() {
    let (proc, client) = launch(&opts("highway-fast")).await.unwrap();
    let pid = proc.pid();
    assert!(process_exists(pid));
    drop(client);
    drop(proc);
    assert!(!process_exists(pid), "sumo {pid} outlived its owner");

    // Also when the owner panics.
    let pid = std::sync::Arc::new(std::sync::Mutex::new(0u32));
    let pid2 = pid.clone();
    let o = opts("highway-fast");
    let r = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let (proc, _c) = rt.block_on(launch(&o)).unwrap();
        *pid2.lock().unwrap() = proc.pid();
        panic!("owner panics with sumo running");
    })
    .join();
    assert!(r.is_err());
    let pid = *pid.lock().unwrap();
    assert!(pid > 0);
    assert!(
        !process_exists(pid),
        "sumo {pid} outlived a panicking owner"
    );
}

#[tokio::test]
async fn parallel_launches_get_distinct_ports() {
    let o = opts("highway-fast");
    let launches: Vec<_> = (0..4).map(|_| launch(&o)).collect();
    let mut ports = Vec::new();
    let mut keep = Vec::new();
    for l in launches {
        let (p, mut c) = l.await.unwrap();
        c.simulation_step(0.0).await.unwrap();
        ports.push(p.port());
        keep.push((p, c));
    }
    ports.sort_unstable();
    ports.dedup();
    assert_eq!(ports.len(), 4);
}

#[tokio::test]
async fn startup_errors_carry_sumos_output() {
    let mut o = opts("highway-fast");
    o.config = common::root()
        .join("sumo_nets")
        .join("does-not-exist.sumocfg");
    let e = launch(&o).await.unwrap_err().to_string();
    assert!(e.contains("does-not-exist"), "{e}");
}
