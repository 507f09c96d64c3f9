//! `import-sb3`: models made by real Stable-Baselines3 (PyPI, in the reference venv) become
//! our checkpoints with the same Q-values (to 1e-5) and greedy actions on 100 observations;
//! architectures our DQN is not are clear errors; an imported model evaluates on SUMO. And
//! vector training (`--envs N`) keeps SB3's `n_envs` counters, against SB3's own DQN; n-step
//! returns are those of SB3's `NStepReplayBuffer`.

use crate::common;

use std::collections::HashMap;
use std::path::Path;

use indicatif::ProgressBar;
use serde::Deserialize;
use sumo_llm_rl::agent::dqn::{padded, Dqn, DqnConfig, NStep, Step, OBS_DIM};
use sumo_llm_rl::agent::train::{self, load_checkpoint, RlStep, RlVecEnv, RlVecStep};
use sumo_llm_rl::env::ObsMode;

#[derive(Deserialize)]
struct Reference {
    q: Vec<Vec<f32>>,
    actions: Vec<usize>,
}

#[derive(Deserialize)]
struct Made {
    observations: Vec<[f32; 4]>,
    models: HashMap<String, Reference>,
}

fn import(zip: &Path, out: &Path) -> std::process::Output {
    common::bin()
        .arg("import-sb3")
        .arg(zip)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn sb3_models_import_with_their_q_values_and_bad_ones_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let made = common::reference::run_script("sb3_models.py", &[dir.path().to_str().unwrap()], "");
    let made: Made = serde_json::from_str(&made).unwrap();
    assert_eq!(made.observations.len(), 100);
    for name in ["paper", "small"] {
        let out = dir.path().join(format!("{name}-ours"));
        let o = import(&dir.path().join(format!("{name}.zip")), &out);
        common::ok(&o);
        let (dqn, meta) = load_checkpoint(&out, &ObsMode::Paper.into()).unwrap();
        assert_eq!(meta.steps, 400, "SB3's num_timesteps");
        let reference = &made.models[name];
        let mut worst = 0f32;
        for (k, obs) in made.observations.iter().enumerate() {
            let ours = dqn.q().q_values(obs, dqn.device()).unwrap();
            for (a, b) in ours.iter().zip(&reference.q[k]) {
                worst = worst.max((a - b).abs());
            }
            assert_eq!(
                dqn.q().greedy(obs, dqn.device()).unwrap(),
                reference.actions[k],
                "{name}: greedy action of observation {k}"
            );
        }
        assert!(worst < 1e-5, "{name}: Q-values differ by {worst}");
        // The target network came along (it differs from the online one after training).
        let o = [25.0, 3.0, 4.0, 5.0];
        assert_ne!(
            dqn.q().q_values(&o, dqn.device()).unwrap(),
            dqn.target().q_values(&o, dqn.device()).unwrap(),
            "{name}: the target network is SB3's, not a copy"
        );
    }
    for (zip, needle) in [
        ("wrong_obs.zip", "observation_space"),
        ("wrong_actions.zip", "action_space"),
        ("tanh.zip", "activation_fn"),
    ] {
        let o = import(&dir.path().join(zip), &dir.path().join("bad"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{zip} was accepted");
        assert!(err.contains(zip) && err.contains(needle), "{zip}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Not a zip at all, a zip without a model, a truncated model.
    let junk = dir.path().join("junk.zip");
    std::fs::write(&junk, b"not a zip").unwrap();
    let truncated = dir.path().join("truncated.zip");
    let bytes = std::fs::read(dir.path().join("paper.zip")).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    for (zip, needle) in [(&junk, "not a zip"), (&truncated, "truncated.zip")] {
        let o = import(zip, &dir.path().join("bad"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(needle), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Sim-to-sim: the imported highway-env-style policy drives on SUMO.
    let paper_ours = dir.path().join("paper-ours");
    let m = common::eval_model(&paper_ours, "highway-fast", 2, &dir.path().join("eval"));
    assert_eq!(m["episodes"], 2);
}

/// `tests/python/sb3_counters.py`'s environments: environment `i`'s `k`-th episode lasts
/// `length(i, k)` steps, every third one cut by its time limit.
struct Fixed {
    k: Vec<u64>,
    t: Vec<u32>,
}

fn length(i: usize, k: u64) -> u32 {
    5 + ((3 * k + 2 * i as u64) % 7) as u32
}

impl Fixed {
    fn obs(&self, i: usize) -> [f32; OBS_DIM] {
        padded([i as f32, self.k[i] as f32, self.t[i] as f32, 1.0])
    }
}

impl RlVecEnv for Fixed {
    fn num_envs(&self) -> usize {
        self.k.len()
    }

    fn reset(&mut self) -> train::Result<Vec<[f32; OBS_DIM]>> {
        Ok((0..self.k.len()).map(|i| self.obs(i)).collect())
    }

    fn step(&mut self, actions: &[usize]) -> train::Result<Vec<RlVecStep>> {
        let mut out = Vec::new();
        for (i, &a) in actions.iter().enumerate() {
            self.t[i] += 1;
            let end = self.t[i] >= length(i, self.k[i]);
            let cut = end && self.k[i] % 3 == 2;
            let last = self.obs(i);
            if end {
                self.k[i] += 1;
                self.t[i] = 0;
            }
            let reward = if a == 2 { 1.0 } else { 0.0 };
            out.push(RlVecStep {
                step: RlStep {
                    obs: last,
                    reward,
                    terminated: end && !cut,
                    truncated: cut,
                    termination: None,
                    env_reward: reward,
                    nearby: 0,
                },
                next_obs: self.obs(i),
            });
        }
        Ok(out)
    }
}

#[derive(Deserialize)]
struct Counters {
    steps: Vec<(u64, f64)>,
    phases: Vec<(u64, u64, u64)>,
    episodes: Vec<(u64, u32)>,
    buffer: usize,
}

/// `--envs N` means SB3's `n_envs`, checked against SB3's own DQN on a DummyVecEnv of 1, 2
/// and 3 environments: per vector step the step count (one transition per environment) and
/// the exploration rate; at every rollout the gradient steps (`train_freq` in vector steps)
/// and hard target updates (every `target_update_interval // n_envs` vector steps: 10, 5, 3);
/// every finished episode's step count and length, in finishing order; the transitions kept.
#[test]
fn vector_training_counts_steps_updates_and_episodes_as_sb3_does() {
    let cfg = DqnConfig {
        hidden: vec![8],
        learning_rate: 1e-3,
        buffer_size: 1000,
        learning_starts: 20,
        batch_size: 8,
        gamma: 0.98,
        train_freq: 4,
        gradient_steps: 4,
        target_update_interval: 10,
        exploration_fraction: 0.3,
        exploration_initial_eps: 1.0,
        exploration_final_eps: 0.05,
        ..DqnConfig::default()
    };
    let total = 168; // whole rollouts for 1, 2 and 3 environments, as SB3 runs them
    let spec = serde_json::json!({
        "n_envs": [1, 2, 3],
        "total": total,
        "dqn": {
            "learning_rate": cfg.learning_rate, "buffer_size": cfg.buffer_size,
            "learning_starts": cfg.learning_starts, "batch_size": cfg.batch_size,
            "gamma": cfg.gamma, "train_freq": cfg.train_freq,
            "gradient_steps": cfg.gradient_steps,
            "target_update_interval": cfg.target_update_interval,
            "exploration_fraction": cfg.exploration_fraction,
            "exploration_initial_eps": cfg.exploration_initial_eps,
            "exploration_final_eps": cfg.exploration_final_eps,
            "policy_kwargs": {"net_arch": cfg.hidden},
        },
    });
    let out = common::reference::run_script("sb3_counters.py", &[&spec.to_string()], "");
    let sb3: HashMap<String, Counters> = serde_json::from_str(&out).unwrap();
    for n in [1usize, 2, 3] {
        let theirs = &sb3[&n.to_string()];
        let mut dqn = Dqn::new(cfg.clone()).unwrap();
        dqn.start_trace();
        let mut env = Fixed {
            k: vec![0; n],
            t: vec![0; n],
        };
        let log =
            train::train_vec(&mut dqn, &mut env, total, None, &ProgressBar::hidden()).unwrap();
        let trace = dqn.take_trace().unwrap();
        assert_eq!(
            trace.phases, theirs.phases,
            "{n} envs: (steps, gradient steps, target updates) per rollout"
        );
        assert_eq!(
            trace.steps.len(),
            theirs.steps.len(),
            "{n} envs: vector steps"
        );
        for (k, (ours, sb3)) in trace.steps.iter().zip(&theirs.steps).enumerate() {
            assert_eq!(ours.0, sb3.0, "{n} envs: steps before vector step {k}");
            // SB3 sets its exploration rate after the first step (0.0 until then); that
            // step acts uniformly anyway, in the warm-up.
            if k > 0 {
                assert!(
                    (ours.1 - sb3.1).abs() < 1e-9,
                    "{n} envs, vector step {k}: epsilon {} against SB3's {}",
                    ours.1,
                    sb3.1
                );
            }
        }
        let episodes: Vec<(u64, u32)> = log
            .episodes
            .iter()
            .map(|e| (e.end_step, e.length))
            .collect();
        assert_eq!(
            episodes, theirs.episodes,
            "{n} envs: (step count, length) of each episode"
        );
        assert!(log
            .episodes
            .iter()
            .enumerate()
            .all(|(i, e)| e.episode == i as u64));
        assert_eq!(
            dqn.replay_len(),
            theirs.buffer,
            "{n} envs: transitions stored"
        );
        assert_eq!(log.steps, total);
    }
}

#[derive(Deserialize)]
struct NStepSample {
    reward: f32,
    discount: f32,
    done: bool,
    next: [f32; 4],
}

/// Episodes that end by collision and by time limit, of lengths around n.
fn nstep_steps() -> Vec<Step> {
    let ends = [
        (2, true),
        (7, false),
        (8, true),
        (15, false),
        (19, true),
        (27, true),
    ];
    let mut steps = Vec::new();
    for i in 0..28u16 {
        let f = f32::from(i);
        let end = ends.iter().find(|(at, _)| *at == i);
        steps.push(Step {
            obs: padded([f, 1.0, 2.0, 3.0]),
            action: usize::from(i % 5),
            reward: (f * 0.37).sin() - 0.2,
            next: padded([f + 0.5, 1.5, 2.5, 3.5]),
            terminated: end.is_some_and(|e| e.1),
            truncated: end.is_some_and(|e| !e.1),
        });
    }
    steps
}

#[test]
fn n_step_returns_are_sb3s_n_step_replay_buffer() {
    let steps = nstep_steps();
    let gamma = 0.98;
    for n in [1usize, 3, 5] {
        let json = |s: &Step| {
            serde_json::json!({"obs": s.obs[..4], "action": s.action, "reward": s.reward,
                "next": s.next[..4], "terminated": s.terminated, "truncated": s.truncated})
        };
        let spec = serde_json::json!({"n": n, "gamma": gamma,
            "steps": steps.iter().map(json).collect::<Vec<_>>()});
        let out = common::reference::run_script("sb3_nstep.py", &[], &spec.to_string());
        let want: Vec<NStepSample> = serde_json::from_str(&out).unwrap();
        let mut ours = NStep::new(n, gamma);
        let mut got = Vec::new();
        for s in &steps {
            ours.push(0, *s, &mut got);
        }
        assert_eq!(got.len(), want.len(), "n {n}");
        let mut shortened = 0;
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(g.obs, steps[i].obs, "n {n}, step {i}: out of order");
            assert!(
                (g.reward - w.reward).abs() < 1e-5,
                "n {n}, step {i}: {} vs {}",
                g.reward,
                w.reward
            );
            assert!((g.discount - w.discount).abs() < 1e-6, "n {n}, step {i}");
            assert_eq!(
                (g.terminal, &g.next[..4]),
                (w.done, &w.next[..]),
                "n {n}, step {i}"
            );
            shortened += usize::from(n > 1 && w.discount > 0.98f32.powi(n as i32) + 1e-6);
        }
        assert!(
            n == 1 || shortened > 3,
            "n {n}: no window met an episode's end"
        );
    }
}

/// Fails on environment 0's transition of vector step `at` (the rest pass through).
struct FailsAt {
    at: u64,
}

impl train::Shaper for FailsAt {
    fn push(
        &mut self,
        t: train::Transition,
        ready: &mut Vec<train::Transition>,
    ) -> train::Result<()> {
        if t.env == 0 && t.end_step == 3 * self.at {
            return Err(train::TrainError::Other("the scorer failed".into()));
        }
        ready.push(t);
        Ok(())
    }

    fn flush(&mut self, _ready: &mut Vec<train::Transition>) -> train::Result<()> {
        Ok(())
    }
}

/// Episodes environment `i` of [`Fixed`] has ended after `steps` of its steps.
fn ended_after(i: usize, steps: u64) -> u64 {
    let (mut k, mut t) = (0, 0);
    while t + u64::from(length(i, k)) <= steps {
        t += u64::from(length(i, k));
        k += 1;
    }
    k
}

#[test]
fn a_shaper_failing_on_one_environment_still_counts_the_others_episodes() {
    // A vector step where environment 2 ends an episode; the shaper fails on environment 0's.
    let at = (20..100)
        .find(|&v| ended_after(2, v) > ended_after(2, v - 1))
        .unwrap();
    let d = tempfile::tempdir().unwrap();
    let cfg = DqnConfig {
        hidden: vec![8],
        ..DqnConfig::default()
    };
    let mut plan = train::CheckpointPlan {
        dir: d.path().to_path_buf(),
        every: 0,
        meta: train::CheckpointMeta {
            total_steps: 300,
            envs: Some(3),
            ..train::CheckpointMeta::new(cfg.clone(), ObsMode::Paper, "fixed".into())
        },
        train_csv: true,
        earlier: Vec::new(),
    };
    let mut dqn = Dqn::new(cfg).unwrap();
    let mut env = Fixed {
        k: vec![0; 3],
        t: vec![0; 3],
    };
    let mut shaper = FailsAt { at };
    let bar = ProgressBar::hidden();
    let e = train::train_vec_shaped(
        &mut dqn,
        &mut env,
        Some(&mut shaper),
        300,
        Some(&mut plan),
        &bar,
    )
    .unwrap_err();
    assert!(e.to_string().contains("the scorer failed"), "{e}");
    let (_, meta) = train::read_meta(d.path()).unwrap();
    assert_eq!(meta.steps, 3 * at);
    let ended: u64 = (0..3).map(|i| ended_after(i, at)).sum();
    assert_eq!(
        meta.episodes, ended,
        "vector step {at}: episodes the checkpoint counts"
    );
}
