//! The driving environment on real SUMO: TTC in scripted scenes, the meta-actions, collisions,
//! merge failures, determinism, and the TraCI backend's frames against plain getters.

mod common;

use std::fs;
use std::path::PathBuf;

use sumo_llm_rl::env::reward::{self, RewardInput};
use sumo_llm_rl::env::{Action, Env, EnvConfig, ObsMode, StartKind, StepRecord, Termination};
use sumo_llm_rl::scenario::Scenario;
use sumo_llm_rl::sim::{VehicleInsert, VehicleState, EGO_ID};

/// An empty 3-lane road (the highway-fast network, no traffic) for scripted scenes.
fn scene(depart_lane: u32) -> (tempfile::TempDir, Scenario) {
    let d = tempfile::tempdir().unwrap();
    let nets = common::root().join("sumo_nets");
    let cfg = format!(
        r#"<configuration>
    <input>
        <net-file value="{}"/>
        <additional-files value="{}"/>
    </input>
    <time><step-length value="0.2"/></time>
    <processing><lanechange.duration value="1.0"/></processing>
</configuration>"#,
        nets.join("highway-fast.net.xml").display(),
        nets.join("vtypes.add.xml").display()
    );
    fs::write(d.path().join("scene.sumocfg"), cfg).unwrap();
    fs::write(
        d.path().join("scene.ego.toml"),
        format!(
            "[ego]\nroute = [\"e_main\", \"e_out\"]\ndepart_lane = {depart_lane}\ndepart_pos = 400.0\n\
             [episode]\nduration_s = 30.0\nwarmup_s = 0.0\n"
        ),
    )
    .unwrap();
    let s = Scenario::load(
        d.path().join("scene.sumocfg").to_str().unwrap(),
        &common::root(),
    )
    .unwrap();
    (d, s)
}

/// The environment on the backend under test (`SUMO_LLM_RL_BACKEND`, default traci).
fn env_on(s: Scenario, cfg: EnvConfig, start: StartKind) -> Env {
    let sim = sumo_llm_rl::sim::start(common::backend(), common::sumo(), &s, 1, false).unwrap();
    Env::new(sim, s, cfg, start).unwrap()
}

fn exact() -> EnvConfig {
    let mut c = EnvConfig::default();
    c.observation.mode = ObsMode::Exact;
    c
}

/// Places a vehicle `dx` metres ahead of the ego's front (negative: behind) on SUMO lane
/// `lane`, driving at exactly `speed`.
fn place(env: &mut Env, id: &str, lane: u32, dx: f64, speed: f64) {
    let sim = env.sim_mut();
    let ego = sim.vehicle_state(EGO_ID).unwrap().unwrap();
    sim.add_vehicle(&VehicleInsert {
        id: id.into(),
        vtype: "car".into(),
        route: vec!["e_main".into(), "e_out".into()],
        lane,
        // The road runs along +x from x = 400 at e_main's start.
        pos: ego.x - 400.0 + dx,
        speed,
    })
    .unwrap();
}

fn hold(env: &mut Env, id: &str, speed: f64) {
    env.sim_mut().hold_speed(id, speed).unwrap();
}

/// Bumper-to-bumper TTC of the ego with `o` by hand, from plain getters.
fn ttc_by_hand(ego: &VehicleState, o: &VehicleState) -> f64 {
    if o.x > ego.x {
        (o.x - o.length - ego.x) / (ego.speed - o.speed)
    } else {
        (ego.x - ego.length - o.x) / (o.speed - ego.speed)
    }
}

fn state(env: &mut Env, id: &str) -> VehicleState {
    env.sim_mut().vehicle_state(id).unwrap().unwrap()
}

#[test]
fn geometric_ttc_for_leader_side_leader_side_follower_exact_and_quantised() {
    // One scene for both modes (libsumo runs one scenario per process).
    let (_d, scene1) = scene(1);
    for mode in [ObsMode::Exact, ObsMode::Geometric] {
        let s = scene1.clone();
        let mut cfg = EnvConfig::default();
        cfg.observation.mode = mode;
        let mut env = env_on(s, cfg, StartKind::Main);
        env.reset(0).unwrap();
        place(&mut env, "lead", 1, 80.0, 15.0);
        place(&mut env, "left_lead", 2, 40.0, 20.0);
        place(&mut env, "right_follow", 0, -30.0, 33.0);
        // One simulation step inserts them; then they hold their speeds.
        env.sim_mut().step().unwrap();
        for (id, v) in [("lead", 15.0), ("left_lead", 20.0), ("right_follow", 33.0)] {
            hold(&mut env, id, v);
        }
        let out = env.step(Action::Idle).unwrap();
        let ego = state(&mut env, EGO_ID);
        let r = &out.record;
        let expect = [
            ttc_by_hand(&ego, &state(&mut env, "left_lead")),
            ttc_by_hand(&ego, &state(&mut env, "lead")),
            ttc_by_hand(&ego, &state(&mut env, "right_follow")),
        ];
        let got = [r.ttc_left, r.ttc_current, r.ttc_right];
        for k in 0..3 {
            assert!(
                (got[k] - expect[k]).abs() < 1e-6,
                "{mode:?} lane {k}: {got:?} vs {expect:?}"
            );
            assert!(
                expect[k] > 0.5 && expect[k] < 9.0,
                "scene gives a TTC inside the horizon"
            );
        }
        let obs = [r.obs_ttc_left, r.obs_ttc_current, r.obs_ttc_right];
        match mode {
            ObsMode::Exact => {
                assert_eq!(obs, got);
                assert_eq!(r.obs_speed, r.speed);
            }
            ObsMode::Geometric => {
                assert_eq!(obs, expect.map(|t| t.floor() + 1.0));
                assert_eq!(r.obs_speed, r.speed.round());
            }
            ObsMode::Paper => unreachable!(),
        }
    }
}

/// highway-env's grid from plain getters: the target speed against the centre distance and
/// the centre distance -/+ half the two lengths; the first whole second + 1.
fn grid_by_hand(ego: &VehicleState, target: f64, o: &VehicleState) -> f64 {
    let centre = |v: &VehicleState| v.x - v.length / 2.0;
    let d = centre(o) - centre(ego);
    let m = f64::midpoint(o.length, ego.length);
    let t = [d, d - m, d + m]
        .iter()
        .map(|p| p / (target - o.speed))
        .filter(|t| *t >= 0.0)
        .fold(f64::INFINITY, f64::min);
    if t < 10.0 {
        t.floor() + 1.0
    } else {
        10.0
    }
}

#[test]
fn paper_ttc_sees_a_follower_in_the_ego_lane_at_the_target_speed() {
    let (_d, s) = scene(1);
    let mut env = env_on(s, EnvConfig::default(), StartKind::Main);
    env.reset(0).unwrap();
    // A follower closing from behind in the ego's own lane (geometric TTC ignores it), and a
    // slower leader on the left.
    place(&mut env, "follow", 1, -35.0, 25.0);
    place(&mut env, "left_lead", 2, 50.0, 21.0);
    env.sim_mut().step().unwrap();
    hold(&mut env, "follow", 40.0);
    hold(&mut env, "left_lead", 21.0);
    // FASTER: the target becomes 30 m/s while the actual speed is still on its way there.
    let r = env.step(Action::Faster).unwrap().record;
    assert_eq!(r.target_speed, 30.0);
    assert_eq!(r.done, None, "{r:?}");
    for id in ["follow", "left_lead"] {
        assert!(
            env.sim_mut().vehicle_state(id).unwrap().is_some(),
            "{id} is gone"
        );
    }
    let ego = state(&mut env, EGO_ID);
    let expect = [
        grid_by_hand(&ego, 30.0, &state(&mut env, "left_lead")),
        grid_by_hand(&ego, 30.0, &state(&mut env, "follow")),
        10.0,
    ];
    assert!(expect[0] < 10.0 && expect[1] < 10.0, "{expect:?}");
    assert_eq!([r.obs_ttc_left, r.obs_ttc_current, r.obs_ttc_right], expect);
    assert_eq!(
        r.ttc_current, 10.0,
        "the geometric TTC ignores the follower"
    );
}

#[test]
fn ttc_horizon_cap_and_missing_lane() {
    // Leftmost lane: there is no lane to the left.
    let (_d, s) = scene(2);
    let mut env = env_on(s, exact(), StartKind::Main);
    env.reset(0).unwrap();
    // Closing at 1 m/s from 300 m: far beyond the 10 s horizon.
    place(&mut env, "far", 2, 300.0, 24.0);
    env.sim_mut().step().unwrap();
    hold(&mut env, "far", 24.0);
    let r = env.step(Action::Idle).unwrap().record;
    assert_eq!(r.ttc_left, 1.0, "missing lane reads as 1 s");
    assert_eq!(r.ttc_current, 10.0, "capped at the horizon");
    assert_eq!(r.ttc_right, 10.0, "empty lane");
    assert_eq!([r.obs_ttc_left, r.obs_ttc_current], [1.0, 10.0]);
}

#[test]
fn meta_actions_move_lanes_and_speed_targets() {
    let (_d, s) = scene(1);
    let mut env = env_on(s, exact(), StartKind::Main);
    let info = env.reset(0).unwrap();
    assert_eq!(
        info.inserted_pos, 400.0,
        "an empty road takes the configured spot"
    );
    let r = env.step(Action::Idle).unwrap().record;
    assert_eq!((r.lane, r.target_speed), (1, 25.0));
    assert!((r.speed - 25.0).abs() < 1e-9);
    // LANE_LEFT is SUMO index + 1.
    let r = env.step(Action::LaneLeft).unwrap().record;
    assert!(r.lc_commanded && r.lc_executed);
    assert_eq!(r.lane, 2);
    // At the leftmost lane it is a no-op: commanded, not executed.
    let r = env.step(Action::LaneLeft).unwrap().record;
    assert!(r.lc_commanded && !r.lc_executed);
    assert_eq!(r.lane, 2);
    let r = env.step(Action::LaneRight).unwrap().record;
    assert_eq!(r.lane, 1);
    // FASTER reaches 30 m/s within the ego's acceleration (5 m/s²) in one step.
    let r = env.step(Action::Faster).unwrap().record;
    assert_eq!(r.target_speed, 30.0);
    assert!((r.speed - 30.0).abs() < 1e-9, "{}", r.speed);
    let r = env.step(Action::Faster).unwrap().record;
    assert_eq!(r.target_speed, 30.0, "clipped at the top");
    let r = env.step(Action::Slower).unwrap().record;
    assert_eq!(r.target_speed, 25.0);
    let r = env.step(Action::Slower).unwrap().record;
    assert_eq!(r.target_speed, 20.0);
    assert!((r.speed - 20.0).abs() < 1e-9);
    let r = env.step(Action::Idle).unwrap().record;
    assert_eq!((r.lane, r.target_speed), (1, 20.0));
    assert!(r.done.is_none());
}

#[test]
fn rear_ending_a_stopped_vehicle_is_a_collision_with_the_collision_reward() {
    let (_d, s) = scene(1);
    let cfg = exact();
    let mut env = env_on(s, cfg.clone(), StartKind::Main);
    env.reset(0).unwrap();
    env.step(Action::Faster).unwrap();
    place(&mut env, "stopped", 1, 120.0, 0.0);
    env.sim_mut().step().unwrap();
    hold(&mut env, "stopped", 0.0);
    let mut last: Option<StepRecord> = None;
    for _ in 0..10 {
        let out = env.step(Action::Idle).unwrap();
        let done = out.done;
        last = Some(out.record);
        if done.is_some() {
            break;
        }
    }
    let r = last.unwrap();
    assert_eq!(r.done, Some(Termination::Collision));
    assert!(r.collision);
    assert_eq!(r.collision_kind.as_deref(), Some("collision"));
    let expect = reward::highway(
        &cfg.reward,
        &RewardInput {
            crashed: true,
            right_lane: reward::right_lane_fraction(1, 3, 0),
            forward_speed: r.speed,
            speed_index_fraction: 1.0,
            lane_change: false,
            merging_speed: 0.0,
        },
    );
    assert!(
        (r.reward - expect).abs() < 1e-12,
        "{} vs {expect}",
        r.reward
    );
    assert!(r.reward < 0.5, "a collision costs");
    assert!(env.step(Action::Idle).is_err(), "the episode is over");
    // Training goes on from here: a continued reset puts the ego back (SUMO 1.15 still
    // reports the collided ego in that step and removes it in the next).
    let again = env.reset_continue().unwrap();
    assert!(again.seed.is_none());
    let out = env.step(Action::Idle).unwrap();
    assert!(out.record.speed > 0.0, "{:?}", out.record);
}

#[test]
fn cutting_into_a_vehicle_alongside_is_not_hidden_by_the_lane_change() {
    let (_d, s) = scene(1);
    let mut env = env_on(s, exact(), StartKind::Main);
    env.reset(0).unwrap();
    place(&mut env, "alongside", 2, 2.0, 25.0);
    env.sim_mut().step().unwrap();
    hold(&mut env, "alongside", 25.0);
    let out = env.step(Action::LaneLeft).unwrap();
    assert_eq!(out.done, Some(Termination::Collision), "{:?}", out.record);
}

#[test]
fn a_merge_ego_that_never_leaves_the_ramp_fails() {
    let s = common::scenario("merge");
    let mut env = env_on(s, EnvConfig::default(), StartKind::Ramp);
    env.reset(3).unwrap();
    let mut done = None;
    let mut steps = 0;
    while done.is_none() {
        // Never LANE_LEFT: it cannot leave the ramp and the acceleration lane.
        done = env.step(Action::Idle).unwrap().done;
        steps += 1;
    }
    assert_eq!(done, Some(Termination::MergeFailed), "after {steps} steps");
    assert!(!Termination::MergeFailed.is_success());
}

#[test]
fn the_merge_ego_on_the_main_road_reaches_the_goal() {
    let s = common::scenario("merge");
    let mut env = env_on(s, EnvConfig::default(), StartKind::Main);
    env.reset(4).unwrap();
    env.step(Action::LaneLeft).unwrap();
    let mut last = None;
    for _ in 0..40 {
        let out = env.step(Action::Idle).unwrap();
        last = Some(out.record);
        if out.done.is_some() {
            break;
        }
    }
    let r = last.unwrap();
    // Either it passed the merge zone (success) or hit someone; never a time limit in 30 s
    // at 25 m/s over 486 m.
    assert!(
        matches!(r.done, Some(Termination::RouteEnd | Termination::Collision)),
        "{r:?}"
    );
    assert!(r.reward >= 0.0 && r.reward <= 1.0, "{}", r.reward);
}

fn run(env: &mut Env, seed: u64, actions: &[Action]) -> Vec<StepRecord> {
    env.reset(seed).unwrap();
    let mut out = Vec::new();
    for a in actions.iter().cycle().take(40) {
        let o = env.step(*a).unwrap();
        // The episode counter of the environment differs between runs by design.
        out.push(StepRecord {
            episode: 0,
            ..o.record
        });
        if o.done.is_some() {
            break;
        }
    }
    out
}

#[test]
fn same_seed_same_records_different_seed_different_traffic() {
    let actions = [
        Action::Idle,
        Action::Faster,
        Action::LaneLeft,
        Action::Idle,
        Action::Slower,
    ];
    let s = common::scenario("highway-fast");
    let mut env = env_on(s.clone(), EnvConfig::default(), StartKind::Main);
    let a = run(&mut env, 5, &actions);
    let _ = run(&mut env, 6, &actions);
    // Same process, the seed's state loaded again.
    let b = run(&mut env, 5, &actions);
    assert_eq!(a, b);
    // A fresh SUMO gives the same too. (libsumo: one at a time per process, and a later
    // simulation in the same process is not fresh: SUMO's vehicle numbering, which picks
    // per-vehicle random streams, survives reloads; tests/libsumo.rs compares fresh processes.)
    drop(env);
    let mut env2 = env_on(s, EnvConfig::default(), StartKind::Main);
    let c = run(&mut env2, 5, &actions);
    if common::backend() == sumo_llm_rl::sim::Backend::Traci {
        assert_eq!(a, c);
    }
    let d = run(&mut env2, 6, &actions);
    assert_ne!(
        a.iter().map(|r| r.nearby).collect::<Vec<_>>(),
        d.iter().map(|r| r.nearby).collect::<Vec<_>>()
    );
}

#[test]
fn continued_resets_keep_the_traffic_and_reinsert_the_ego() {
    let s = common::scenario("highway-fast");
    let mut env = env_on(s, EnvConfig::default(), StartKind::Main);
    let first = env.reset(1).unwrap();
    for _ in 0..3 {
        env.step(Action::Idle).unwrap();
    }
    let second = env.reset_continue().unwrap();
    assert!(second.seed.is_none());
    assert!(
        second.time > first.time + 2.9,
        "{} vs {}",
        second.time,
        first.time
    );
    let r = env.step(Action::Idle).unwrap().record;
    assert!(
        (r.x - (400.0 + second.inserted_pos) - 25.0).abs() < 10.0,
        "{r:?}"
    );
}

#[test]
fn backend_frames_equal_plain_getters() {
    let s = common::scenario("highway");
    let mut env = env_on(s, EnvConfig::default(), StartKind::Main);
    env.reset(2).unwrap();
    let sim = env.sim_mut();
    for _ in 0..10 {
        let f = sim.step().unwrap();
        let ego = f.ego.clone().unwrap();
        let g = sim.vehicle_state(EGO_ID).unwrap().unwrap();
        assert_eq!(
            (ego.x, ego.y, ego.speed, ego.lane),
            (g.x, g.y, g.speed, g.lane)
        );
        assert!(!f.neighbours.is_empty());
        for n in f.neighbours.iter().take(5) {
            assert_eq!(Some(n.clone()), sim.vehicle_state(&n.id).unwrap());
        }
    }
}

#[test]
fn env_config_from_configs_dir_and_bad_files() {
    // The paper's file is the defaults; ours differs only in what training optimises and in
    // what a missing lane reads.
    let p: PathBuf = common::root().join("configs/paper/env.toml");
    assert_eq!(EnvConfig::load(&p).unwrap(), EnvConfig::default());
    let mut ours = EnvConfig::load(&common::root().join("configs/env.toml")).unwrap();
    assert_eq!(ours.training.normalize, Some(false));
    assert_eq!(ours.observation.missing_lane_ttc, 0.0);
    ours.observation.missing_lane_ttc = EnvConfig::default().observation.missing_lane_ttc;
    assert_eq!(
        EnvConfig {
            training: EnvConfig::default().training,
            ..ours
        },
        EnvConfig::default()
    );
    let d = tempfile::tempdir().unwrap();
    let bad = d.path().join("bad.toml");
    fs::write(&bad, "[actions]\ntarget_speeds = []\n").unwrap();
    let e = EnvConfig::load(&bad).unwrap_err().to_string();
    assert!(
        e.contains("bad.toml") && e.contains("actions.target_speeds"),
        "{e}"
    );
}

#[test]
fn removing_the_watched_ego_keeps_sumo_alive() {
    // SUMO 1.28 quits on the step after a vehicle with a context subscription is removed over
    // TraCI; the backend drops the subscriptions first.
    let s = common::scenario("highway-fast");
    let mut env = env_on(s, EnvConfig::default(), StartKind::Main);
    env.reset(0).unwrap();
    let sim = env.sim_mut();
    sim.remove_vehicle(EGO_ID).unwrap();
    for _ in 0..3 {
        let f = sim.step().unwrap();
        assert!(f.ego.is_none());
    }
    // And a later episode starts normally.
    let info = env.reset_continue().unwrap();
    assert!(info.inserted_pos > 0.0);
    env.step(Action::Idle).unwrap();
}

#[test]
fn per_metre_weighs_the_training_reward_by_distance_where_a_goal_ends_the_episode() {
    per_metre_weighs_on("merge", true);
}

#[test]
fn per_metre_leaves_the_training_reward_alone_where_no_goal_ends_the_episode() {
    // Its own test: libsumo runs one scenario per process (.ci/run runs one test per process).
    per_metre_weighs_on("highway-fast", false);
}

fn per_metre_weighs_on(net: &str, goal: bool) {
    let mut cfg = EnvConfig::default();
    cfg.training.per_metre = Some(true);
    {
        let mut env = env_on(common::scenario(net), cfg.clone(), StartKind::Main);
        env.reset(4).unwrap();
        let mut weighed = 0;
        for _ in 0..6 {
            // Slowing from 25 m/s: metres per step other than the reference's 25.
            let out = env.step(Action::Slower).unwrap();
            // The evaluation reward is untouched; training's is it times metres / 25.
            let want = if goal && !out.record.collision {
                out.reward * out.record.speed / 25.0
            } else {
                out.reward
            };
            assert!((out.train_reward - want).abs() < 1e-12, "{net}: {out:?}");
            weighed += usize::from(out.train_reward != out.reward);
            if out.done.is_some() {
                break;
            }
        }
        assert_eq!(weighed > 0, goal, "{net}");
    }
}
