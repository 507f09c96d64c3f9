//! The DQN without SUMO: it learns a tiny deterministic MDP, its checkpoints round-trip, and a
//! resumed run continues the step count.

use indicatif::ProgressBar;
use sumo_llm_rl::agent::dqn::{padded, Dqn, DqnConfig, Step, OBS_DIM};
use sumo_llm_rl::agent::train::{
    self, load_checkpoint, save_checkpoint, CheckpointMeta, CheckpointPlan, RlEnv, RlStep,
};
use sumo_llm_rl::env::ObsMode;

/// A corridor of 5 cells: FASTER (3) moves right, SLOWER (4) left, the rest stay. Reaching the
/// last cell pays 1 and ends the episode; 30 steps is the time limit. Optimal: always FASTER.
struct Corridor {
    pos: usize,
    t: u32,
}

const CELLS: usize = 5;

impl Corridor {
    fn obs(&self) -> [f32; OBS_DIM] {
        // One-hot of the first four cells (the goal cell ends the episode).
        let mut o = [0.0; OBS_DIM];
        if self.pos < OBS_DIM {
            o[self.pos] = 1.0;
        }
        o
    }
}

impl RlEnv for Corridor {
    fn reset(&mut self) -> train::Result<[f32; OBS_DIM]> {
        self.pos = 0;
        self.t = 0;
        Ok(self.obs())
    }

    fn step(&mut self, action: usize) -> train::Result<RlStep> {
        self.t += 1;
        match action {
            3 => self.pos = (self.pos + 1).min(CELLS - 1),
            4 => self.pos = self.pos.saturating_sub(1),
            _ => {}
        }
        let goal = self.pos == CELLS - 1;
        Ok(RlStep {
            obs: self.obs(),
            reward: if goal { 1.0 } else { 0.0 },
            terminated: goal,
            truncated: !goal && self.t >= 30,
            termination: None,
            env_reward: if goal { 1.0 } else { 0.0 },
            nearby: 0,
        })
    }
}

fn cfg() -> DqnConfig {
    DqnConfig {
        learning_starts: 200,
        target_update_interval: 200,
        exploration_fraction: 0.3,
        learning_rate: 1e-3,
        ..DqnConfig::default()
    }
}

#[test]
fn dqn_finds_the_optimal_policy_of_a_tiny_mdp() {
    sumo_llm_rl::agent::dqn::init_threads();
    let mut dqn = Dqn::new(cfg()).unwrap();
    let mut env = Corridor { pos: 0, t: 0 };
    let log = train::train(&mut dqn, &mut env, 4_000, None, &ProgressBar::hidden()).unwrap();
    assert_eq!(log.steps, 4_000);
    for p in 0..CELLS - 1 {
        let e = Corridor { pos: p, t: 0 };
        let a = dqn.q().greedy(&e.obs(), dqn.device()).unwrap();
        assert_eq!(
            a,
            3,
            "cell {p}: Q = {:?}",
            dqn.q().q_values(&e.obs(), dqn.device()).unwrap()
        );
    }
    // The greedy policy walks straight to the goal: 4 steps.
    let mut e = Corridor { pos: 0, t: 0 };
    let mut o = e.reset().unwrap();
    let mut steps = 0;
    loop {
        let s = e.step(dqn.q().greedy(&o, dqn.device()).unwrap()).unwrap();
        steps += 1;
        o = s.obs;
        if s.terminated || s.truncated {
            assert!(s.terminated, "reached the goal");
            break;
        }
    }
    assert_eq!(steps, 4);
    assert!(log.episodes.len() > 100);
}

/// Records the actions it is given; every step is the same, so only the agent decides.
struct Recorder {
    actions: Vec<usize>,
}

impl RlEnv for Recorder {
    fn reset(&mut self) -> train::Result<[f32; OBS_DIM]> {
        Ok(padded([25.0, 10.0, 5.0, 1.0]))
    }

    fn step(&mut self, action: usize) -> train::Result<RlStep> {
        self.actions.push(action);
        Ok(RlStep {
            obs: padded([25.0, 10.0, 5.0, 1.0]),
            reward: if action == 2 { 1.0 } else { 0.0 },
            terminated: false,
            truncated: self.actions.len().is_multiple_of(30),
            termination: None,
            env_reward: 0.0,
            nearby: 0,
        })
    }
}

/// SB3's `_sample_action`: until `learning_starts` the actions are uniform and the network is
/// never asked; from then on they are epsilon-greedy (here: greedy, epsilon 0).
#[test]
fn the_first_learning_starts_actions_are_uniform_and_ignore_the_network() {
    const WARM: usize = 5_000;
    let c = DqnConfig {
        learning_starts: WARM as u64,
        exploration_fraction: 0.0,
        exploration_initial_eps: 0.0,
        exploration_final_eps: 0.0,
        ..DqnConfig::default()
    };
    let run = |network_seed: u64| {
        let mut dqn = Dqn::new(c.clone()).unwrap();
        // Another network (another initialisation) with the same exploration stream.
        let other = Dqn::new(DqnConfig {
            seed: network_seed,
            ..c.clone()
        })
        .unwrap();
        dqn.q().copy_from(other.q()).unwrap();
        let greedy = dqn
            .q()
            .greedy(&[25.0, 10.0, 5.0, 1.0], dqn.device())
            .unwrap();
        let mut env = Recorder { actions: vec![] };
        train::train(
            &mut dqn,
            &mut env,
            WARM as u64 + 50,
            None,
            &ProgressBar::hidden(),
        )
        .unwrap();
        (env.actions, greedy)
    };
    let (a, greedy_a) = run(1);
    let (b, greedy_b) = run(2);
    assert_ne!(greedy_a, greedy_b, "the two networks disagree");
    assert_eq!(a[..WARM], b[..WARM], "warm-up actions ignore the network");
    // Uniform over the 5 actions: each count within 5 standard deviations of WARM / 5.
    let expect = WARM as f64 / 5.0;
    let sd = (WARM as f64 * 0.2 * 0.8).sqrt();
    for k in 0..5 {
        let n = a[..WARM].iter().filter(|x| **x == k).count() as f64;
        assert!((n - expect).abs() < 5.0 * sd, "action {k}: {n} of {WARM}");
    }
    // No long runs of one action (a network's greedy choice would give one).
    assert!(a[..WARM].windows(20).all(|w| w.iter().any(|x| *x != w[0])));
    // After the warm-up, epsilon 0: the network decides, and learning from the warm-up's
    // transitions it settles on the paying action (2).
    assert!(
        a[a.len() - 20..].iter().all(|x| *x == 2),
        "{:?}",
        &a[WARM..]
    );
}

#[test]
fn training_is_deterministic() {
    let run = || {
        let mut dqn = Dqn::new(cfg()).unwrap();
        let mut env = Corridor { pos: 0, t: 0 };
        train::train(&mut dqn, &mut env, 1_500, None, &ProgressBar::hidden()).unwrap();
        dqn.q()
            .q_values(&[0.0, 1.0, 0.0, 0.0], dqn.device())
            .unwrap()
    };
    assert_eq!(run(), run());
}

fn meta(steps: u64) -> CheckpointMeta {
    CheckpointMeta {
        steps,
        total_steps: 3_000,
        ..CheckpointMeta::new(cfg(), ObsMode::Paper, "corridor".into())
    }
}

#[test]
fn checkpoints_round_trip_and_resume_continues_the_count() {
    let d = tempfile::tempdir().unwrap();
    let mut dqn = Dqn::new(cfg()).unwrap();
    let mut env = Corridor { pos: 0, t: 0 };
    let mut plan = CheckpointPlan {
        dir: d.path().to_path_buf(),
        every: 500,
        meta: meta(0),
        train_csv: false,
        earlier: Vec::new(),
    };
    train::train(
        &mut dqn,
        &mut env,
        1_200,
        Some(&mut plan),
        &ProgressBar::hidden(),
    )
    .unwrap();
    let probe = [0.0, 0.0, 1.0, 0.0];
    let q = dqn.q().q_values(&probe, dqn.device()).unwrap();
    let (back, m) = load_checkpoint(d.path(), &ObsMode::Paper.into()).unwrap();
    assert_eq!(m.steps, 1_200);
    assert!(m.episodes > 0);
    assert_eq!(
        back.q().q_values(&probe, back.device()).unwrap(),
        q,
        "identical Q-values"
    );
    assert_eq!(
        back.target().q_values(&probe, back.device()).unwrap(),
        dqn.target().q_values(&probe, dqn.device()).unwrap()
    );
    // Resume: continues from 1200 to 2000.
    let mut resumed = back;
    let mut plan = CheckpointPlan {
        dir: d.path().to_path_buf(),
        every: 500,
        meta: m,
        train_csv: false,
        earlier: Vec::new(),
    };
    let log = train::train(
        &mut resumed,
        &mut env,
        2_000,
        Some(&mut plan),
        &ProgressBar::hidden(),
    )
    .unwrap();
    assert_eq!(log.steps, 2_000);
    assert_eq!(
        load_checkpoint(d.path(), &ObsMode::Paper.into())
            .unwrap()
            .1
            .steps,
        2_000
    );
}

#[test]
fn corrupt_and_mismatched_checkpoints_are_clear_errors() {
    let d = tempfile::tempdir().unwrap();
    let dqn = Dqn::new(cfg()).unwrap();
    save_checkpoint(d.path(), &dqn, &meta(10)).unwrap();
    let e = load_checkpoint(d.path(), &ObsMode::Exact.into())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("model.json") && e.contains("observation mode"),
        "{e}"
    );
    // A four-value model under an observation of sixteen, and the other way round.
    let wide = sumo_llm_rl::env::config::ObservationConfig {
        kinematics: true,
        ..ObsMode::Paper.into()
    };
    let e = load_checkpoint(d.path(), &wide).unwrap_err().to_string();
    assert!(e.contains("takes 4") && e.contains("kinematics"), "{e}");
    let w = tempfile::tempdir().unwrap();
    let wide_dqn = Dqn::new(DqnConfig {
        obs_dim: 16,
        ..cfg()
    })
    .unwrap();
    let mut wide_meta = meta(10);
    wide_meta.config.obs_dim = 16;
    save_checkpoint(w.path(), &wide_dqn, &wide_meta).unwrap();
    assert_eq!(load_checkpoint(w.path(), &wide).unwrap().0.steps(), 10);
    let e = load_checkpoint(w.path(), &ObsMode::Paper.into())
        .unwrap_err()
        .to_string();
    assert!(e.contains("takes 16"), "{e}");

    std::fs::write(d.path().join("model.safetensors"), b"not a tensor file").unwrap();
    let e = load_checkpoint(d.path(), &ObsMode::Paper.into())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("model.safetensors") && e.contains("safetensors"),
        "{e}"
    );

    // Weights of another architecture.
    let other = Dqn::new(DqnConfig {
        hidden: vec![8],
        ..cfg()
    })
    .unwrap();
    other
        .save_weights(&d.path().join("model.safetensors"))
        .unwrap();
    let e = load_checkpoint(d.path(), &ObsMode::Paper.into())
        .unwrap_err()
        .to_string();
    assert!(e.contains("q.0.weight") || e.contains("missing"), "{e}");

    std::fs::write(d.path().join("model.json"), b"{\"format\": 9}").unwrap();
    let e = load_checkpoint(d.path(), &ObsMode::Paper.into())
        .unwrap_err()
        .to_string();
    assert!(e.contains("model.json"), "{e}");
    let e = load_checkpoint(&d.path().join("nowhere"), &ObsMode::Paper.into())
        .unwrap_err()
        .to_string();
    assert!(e.contains("model.json"), "{e}");
}

/// `overlap`: each training phase runs on a second thread while the next `train_freq`
/// steps are taken with the weights from before it.
#[test]
fn overlapped_training_is_deterministic_learns_and_takes_as_many_gradient_steps() {
    let run = |overlap: bool, steps: u64, learning_starts: u64| {
        let mut dqn = Dqn::new(DqnConfig {
            overlap,
            learning_starts,
            ..cfg()
        })
        .unwrap();
        let mut env = Corridor { pos: 0, t: 0 };
        let log = train::train(&mut dqn, &mut env, steps, None, &ProgressBar::hidden()).unwrap();
        let q: Vec<Vec<f32>> = (0..CELLS - 1)
            .map(|p| {
                let e = Corridor { pos: p, t: 0 };
                dqn.q().q_values(&e.obs(), dqn.device()).unwrap()
            })
            .collect();
        (q, dqn.gradient_steps(), log.episodes.len())
    };
    let (a, grads_a, _) = run(true, 4_000, 200);
    let (b, grads_b, _) = run(true, 4_000, 200);
    assert_eq!(a, b, "the learner thread's timing must not matter");
    assert_eq!(grads_a, grads_b);
    let (s, grads_s, _) = run(false, 4_000, 200);
    // SB3's count: 4 gradient steps every 4 steps after learning_starts.
    assert_eq!(grads_s, (4_000 - 200) / 4 * 4);
    assert_eq!(grads_a, grads_s);
    assert_ne!(a, s, "acting one phase behind is a different run");
    for (p, q) in a.iter().enumerate() {
        assert_eq!(sumo_llm_rl::agent::dqn::argmax(q), 3, "cell {p}: Q = {q:?}");
    }
    // Without gradient steps the lag changes nothing: the same run either way.
    assert_eq!(run(true, 600, 1_000), run(false, 600, 1_000));
}

/// The DQN's public surface, driven by a loop written out here as CleanRL's `dqn.py` reads
/// (act until the next training step, store, learn if due), trains to the same bytes as
/// `train::train`, sequentially and overlapped: the training loop uses nothing else.
#[test]
fn a_loop_over_the_public_surface_trains_the_same_weights_as_train() {
    let weights = |dqn: &Dqn, name: &str| {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join(name);
        dqn.save_weights(&p).unwrap();
        std::fs::read(p).unwrap()
    };
    for overlap in [false, true] {
        let c = DqnConfig { overlap, ..cfg() };
        let total = 1_500;
        let mut by_train = Dqn::new(c.clone()).unwrap();
        let mut env = Corridor { pos: 0, t: 0 };
        train::train(&mut by_train, &mut env, total, None, &ProgressBar::hidden()).unwrap();

        let mut dqn = Dqn::new(c.clone()).unwrap();
        let mut env = Corridor { pos: 0, t: 0 };
        let mut obs = None;
        let mut staged = Vec::new();
        while dqn.steps() < total {
            let from = dqn.steps();
            let end = ((from / c.train_freq + 1) * c.train_freq).min(total);
            let ((), _phase) = dqn
                .act_while_learning(|actor| {
                    while actor.steps() < end {
                        let o = obs.unwrap_or_else(|| env.reset().unwrap());
                        let a = actor.act(&o, total).unwrap();
                        let s = env.step(a).unwrap();
                        obs = (!(s.terminated || s.truncated)).then_some(s.obs);
                        staged.push(Step {
                            obs: o,
                            action: a,
                            reward: s.reward as f32,
                            next: s.obs,
                            terminated: s.terminated,
                            truncated: s.truncated,
                        });
                        actor.count_steps(1);
                    }
                })
                .unwrap();
            for step in staged.drain(..) {
                dqn.record(0, step);
            }
            dqn.learn_if_due(from, 1).unwrap();
        }
        dqn.finish_training().unwrap();
        assert_eq!(dqn.gradient_steps(), by_train.gradient_steps());
        assert_eq!(
            weights(&dqn, "hand.safetensors"),
            weights(&by_train, "train.safetensors"),
            "overlap {overlap}"
        );
    }
}

/// A shaper that holds every transition until the loop's barrier (as an LLM shaper does while
/// its scores are on their way), optionally failing there at one step, and reads the
/// checkpoint on disk as soon as training has gone past `peek_after`.
struct Holding {
    held: Vec<train::Transition>,
    fail_at: Option<u64>,
    peek_after: u64,
    dir: std::path::PathBuf,
    peeked: Option<CheckpointMeta>,
}

impl train::Shaper for Holding {
    fn push(
        &mut self,
        t: train::Transition,
        _ready: &mut Vec<train::Transition>,
    ) -> train::Result<()> {
        if self.peeked.is_none() && t.end_step > self.peek_after {
            self.peeked = Some(train::read_meta(&self.dir)?.1);
        }
        self.held.push(t);
        Ok(())
    }

    fn flush(&mut self, ready: &mut Vec<train::Transition>) -> train::Result<()> {
        for t in self.held.drain(..) {
            if Some(t.end_step) == self.fail_at {
                return Err(train::TrainError::Other("the scorer failed".into()));
            }
            ready.push(t);
        }
        Ok(())
    }
}

fn holding_run(
    fail_at: Option<u64>,
) -> (tempfile::TempDir, Holding, train::Result<train::TrainLog>) {
    let d = tempfile::tempdir().unwrap();
    let mut plan = CheckpointPlan {
        dir: d.path().to_path_buf(),
        every: 300,
        meta: meta(0),
        train_csv: true,
        earlier: Vec::new(),
    };
    let mut shaper = Holding {
        held: Vec::new(),
        fail_at,
        peek_after: 304,
        dir: d.path().to_path_buf(),
        peeked: None,
    };
    let mut dqn = Dqn::new(cfg()).unwrap();
    let mut env = Corridor { pos: 0, t: 0 };
    let bar = ProgressBar::hidden();
    let r = train::train_shaped(
        &mut dqn,
        &mut env,
        Some(&mut shaper),
        600,
        Some(&mut plan),
        &bar,
    );
    (d, shaper, r)
}

#[test]
fn a_checkpoint_holds_the_rows_of_every_episode_that_ended_before_it() {
    let (_d, shaper, r) = holding_run(None);
    r.unwrap();
    let m = shaper.peeked.expect("the checkpoint at step 300 was read");
    assert_eq!(m.steps, 300);
    assert!(m.episodes > 5, "{m:?}");
    assert_eq!(
        m.logged_episodes,
        Some(m.episodes),
        "rows missing from the checkpoint"
    );
}

#[test]
fn a_failed_flush_keeps_the_rows_already_released() {
    // The failure at step 598 is in the last stretch: every episode that ended before it is
    // in the checkpoint the stop saves.
    let (d, _shaper, r) = holding_run(Some(598));
    let e = r.unwrap_err();
    assert!(e.to_string().contains("the scorer failed"), "{e}");
    let (_, meta) = train::read_meta(d.path()).unwrap();
    let rows = train::read_train_csv(&d.path().join(train::TRAIN_CSV)).unwrap();
    assert_eq!(meta.logged_episodes, Some(rows.len() as u64));
    let last = rows.last().unwrap();
    // Episodes end at least every 30 steps (the time limit).
    assert!(last.end_step > 598 - 30 && last.end_step < 598, "{last:?}");
}
