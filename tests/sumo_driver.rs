//! SUMO's own driver as the reference agent (`--agent sumo`): the same insertion and episodes
//! as IDLE, SUMO's models in charge, complete records of what it did, and a kept baseline.

use crate::common;

use sumo_llm_rl::agent::{IdlePolicy, Policy, SumoDriver};
use sumo_llm_rl::env::{Action, Driver};
use sumo_llm_rl::eval;

#[test]
fn sumo_drives_the_episodes_idle_drives_and_its_records_say_what_it_did() {
    let s = common::scenario("merge");
    let mut env = common::traci_env(&s, 0);
    let mut logs = Vec::new();
    for policy in [
        &mut IdlePolicy as &mut dyn Policy,
        &mut SumoDriver as &mut dyn Policy,
    ] {
        let mut eps = Vec::new();
        for seed in 0..4 {
            eps.push(eval::run_episode(&mut env, policy, seed, seed).unwrap());
        }
        assert_eq!(env.driver(), policy.driver());
        logs.push(eps);
    }
    let (idle, sumo) = (&logs[0], &logs[1]);
    let mut non_idle = 0;
    let mut top: f64 = 0.0;
    for (i, s) in idle.iter().zip(sumo) {
        // The same seed, the same insertion (the first observed speed and the ego's true
        // speed at the start), different driving.
        assert_eq!(i.seed, s.seed);
        assert_eq!(i.initial_speed, s.initial_speed);
        assert_eq!(i.initial_obs_speed, s.initial_obs_speed);
        assert!(
            s.termination.is_success(),
            "SUMO's driver: {:?}",
            s.termination
        );
        for (k, r) in s.steps.iter().enumerate() {
            let a = Action::from_index(r.action.into()).unwrap();
            assert_eq!(r.lc_commanded, a.is_lane_change(), "step {k}");
            assert_eq!(r.lc_executed, a.is_lane_change(), "step {k}");
            non_idle += usize::from(a != Action::Idle);
            let before = if k == 0 {
                s.initial_speed
            } else {
                s.steps[k - 1].speed
            };
            if a == Action::Faster {
                assert!(
                    r.speed > before + 1.0,
                    "step {k}: {} -> {}",
                    before,
                    r.speed
                );
            }
            if a == Action::Slower {
                assert!(
                    r.speed < before - 1.0,
                    "step {k}: {} -> {}",
                    before,
                    r.speed
                );
            }
        }
        // IDLE holds 25 m/s at most; SUMO's driver aims at the road's limit (speedFactor 1).
        top = s.steps.iter().map(|r| r.speed).fold(top, f64::max);
        assert!(i
            .steps
            .iter()
            .all(|r| r.action == 1 && r.speed <= 25.0 + 1e-6));
    }
    assert!(
        top > 26.0,
        "SUMO's driver never passed IDLE's 25 m/s ({top})"
    );
    assert!(non_idle > 0, "no record says SUMO changed speed or lane");
    // An agent's episode after SUMO's is the agent's again.
    let mut idle_again = IdlePolicy;
    let again = eval::run_episode(&mut env, &mut idle_again, 0, 0).unwrap();
    assert_eq!(env.driver(), Driver::Agent);
    assert_eq!(
        again.steps.iter().map(|r| r.speed).collect::<Vec<_>>(),
        idle[0].steps.iter().map(|r| r.speed).collect::<Vec<_>>()
    );
}

#[test]
fn sumo_is_a_baseline_kept_once_and_an_agent_of_eval() {
    let d = tempfile::tempdir().unwrap();
    let out = common::pinned_bin()
        .args([
            "eval",
            "--agent",
            "sumo",
            "--net",
            "highway-fast",
            "--episodes",
            "2",
        ])
        .arg("--out")
        .arg(d.path().join("sumo"))
        .output()
        .unwrap();
    common::ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| highway-fast | sumo | 2 |"), "{stdout}");
    let m: serde_json::Value = serde_json::from_slice(
        &std::fs::read(d.path().join("sumo/eval/highway-fast/metrics.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(m["agent"], "sumo");
    assert_eq!(m["success_rate"], 1.0);
}
