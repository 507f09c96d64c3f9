//! DQN on candle, in the spirit of CleanRL's DQN: every hyperparameter is in [`DqnConfig`],
//! and [`Dqn`] is the whole agent behind the few calls a training loop makes: act (through
//! [`Dqn::act_while_learning`]), [`Dqn::record`] a transition, [`Dqn::learn_if_due`],
//! [`Dqn::finish_training`], and save or load the weights. Defaults are the paper's, SB3's
//! DQN defaults where the paper is silent.
//!
//! The parts, one file each: `config` (settings, their bounds, the exploration schedule),
//! `network` (the Q-network MLP), `replay` (the replay buffer), `adam` (the fused optimiser),
//! `learner` (the gradient step), `actor` (epsilon-greedy acting) and `overlap` (a training
//! phase on a second thread while the environments step).
//!
//! Determinism: network initialisation, exploration and replay sampling each draw from their
//! own ChaCha8 stream seeded from `seed`, and candle runs on one CPU thread (see
//! [`init_threads`]); the same seed and environment give the same weights.

mod actor;
mod adam;
mod config;
mod learner;
mod network;
mod nstep;
mod overlap;
mod replay;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub use actor::Actor;
pub use config::{
    epsilon, memory_limit, DqnConfig, MAX_HIDDEN_LAYERS, MAX_HIDDEN_WIDTH, MAX_N_STEPS,
    MAX_STEP_COUNT, TRANSITION_BYTES,
};
pub use network::{argmax, QNetwork};
pub use nstep::{NStep, Step, Stored};
pub use overlap::Phase;

use adam::Adam;
use learner::Learner;
use replay::{Batch, ReplayBuffer};

/// The widest observation (the paper's speed and three TTCs, then the lanes' kinematics where
/// observed; `DqnConfig::obs_dim` counts how many a network takes), and the meta-actions.
pub const OBS_DIM: usize = crate::env::observation::MAX_FEATURES;
pub const N_ACTIONS: usize = 5;

/// The paper's four values as a network input (zero-padded to [`OBS_DIM`]).
pub fn padded(paper: [f32; 4]) -> [f32; OBS_DIM] {
    let mut x = [0.0; OBS_DIM];
    x[..4].copy_from_slice(&paper);
    x
}

#[derive(Debug, thiserror::Error)]
pub enum DqnError {
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("checkpoint {path}: {detail}")]
    Checkpoint { path: PathBuf, detail: String },
    #[error("a gradient step needs at least one transition in the replay buffer")]
    EmptyBuffer,
    #[error("DQN setting `{field}` = {value}: expected {expected}")]
    Config {
        field: &'static str,
        value: String,
        expected: String,
    },
    /// A reward or observation that is not a finite number reached a minibatch: training on
    /// it would turn every weight into NaN, so the step is refused instead.
    #[error("a non-finite {what} ({value}) reached the replay buffer; refusing to train on it")]
    NonFinite { what: &'static str, value: f32 },
    #[error("the learner thread panicked")]
    LearnerPanicked,
}

pub type Result<T> = std::result::Result<T, DqnError>;

/// Pins candle's CPU thread pool. Its parallel matmul spins on a barrier; with as many
/// threads as this machine's 2 cores, and SUMO on one of them, it stalls. One thread is also
/// what makes training bit-for-bit deterministic. `RAYON_NUM_THREADS` set by the user wins.
pub fn init_threads() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY-free in edition 2021: called at start-up before any thread exists.
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
}

/// The agent: online and target networks, optimiser, replay buffer, random streams, and the
/// counters that say where training is.
#[derive(Debug)]
pub struct Dqn {
    cfg: DqnConfig,
    q: QNetwork,
    target: QNetwork,
    opt: Adam,
    buffer: ReplayBuffer,
    /// Each environment's steps whose n-step return is still open (none with `n_steps` 1).
    nstep: NStep,
    /// What `nstep` released for the buffer, reused between calls.
    released: Vec<Stored>,
    explore_rng: ChaCha8Rng,
    sample_rng: ChaCha8Rng,
    batch: Batch,
    device: Device,
    /// Environment steps (transitions) taken so far; survives checkpoints.
    steps: u64,
    /// Gradient steps taken so far; survives checkpoints.
    gradient_steps: u64,
    /// Hard target updates done by this process (not saved; for checks against SB3).
    target_updates: u64,
    /// With `overlap`: the gradient steps of the training phase that fell due and runs
    /// alongside the next stretch of environment steps ...
    pending_gradient_steps: u32,
    /// ... and the copy of `q` that acts meanwhile (made on the first such phase).
    acting_copy: Option<QNetwork>,
    /// When set, vector training records its counters here (for checks against SB3).
    trace: Option<Trace>,
}

/// The counters Stable-Baselines3 exposes, as vector training ([`crate::agent::train::train_vec`])
/// went through them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Per vector step: the step count before it and the exploration rate it acted with.
    pub steps: Vec<(u64, f64)>,
    /// At the start of every stretch of steps (SB3: of every rollout) and at the end:
    /// the step count, gradient steps and target updates so far.
    pub phases: Vec<(u64, u64, u64)>,
}

impl Dqn {
    pub fn new(cfg: DqnConfig) -> Result<Self> {
        cfg.validate()?;
        let device = Device::Cpu;
        let mut sizes = vec![cfg.obs_dim];
        sizes.extend(&cfg.hidden);
        sizes.push(N_ACTIONS);
        let mut init = ChaCha8Rng::seed_from_u64(cfg.seed);
        let q = QNetwork::new(&sizes, &mut init, &device)?;
        let target = QNetwork::new(&sizes, &mut init, &device)?;
        target.copy_from(&q)?;
        let opt = Adam::new(q.vars(), cfg.learning_rate, cfg.adam_eps);
        Ok(Dqn {
            buffer: ReplayBuffer::new(cfg.buffer_size, cfg.obs_dim),
            nstep: NStep::new(cfg.n_steps as usize, cfg.gamma),
            released: Vec::new(),
            explore_rng: ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(1)),
            sample_rng: ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(2)),
            batch: Batch::default(),
            q,
            target,
            opt,
            device,
            steps: 0,
            gradient_steps: 0,
            target_updates: 0,
            pending_gradient_steps: 0,
            acting_copy: None,
            trace: None,
            cfg,
        })
    }

    /// Continues a checkpointed run: its step and gradient-step counts, and the exploration
    /// and sampling streams re-seeded for that step (the replay buffer is not part of a
    /// checkpoint, as in SB3).
    pub fn resume_at(&mut self, steps: u64, gradient_steps: u64) {
        self.steps = steps;
        self.gradient_steps = gradient_steps;
        let k = self.steps.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        self.explore_rng = ChaCha8Rng::seed_from_u64(self.cfg.seed.wrapping_add(1) ^ k);
        self.sample_rng = ChaCha8Rng::seed_from_u64(self.cfg.seed.wrapping_add(2) ^ k);
    }

    pub fn cfg(&self) -> &DqnConfig {
        &self.cfg
    }

    /// Environment steps (transitions) taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Gradient steps taken so far.
    pub fn gradient_steps(&self) -> u64 {
        self.gradient_steps
    }

    /// Transitions in the replay buffer.
    pub fn replay_len(&self) -> usize {
        self.buffer.len()
    }

    /// The exploration rate at the current step of `total`.
    pub fn epsilon(&self, total: u64) -> f64 {
        epsilon(&self.cfg, self.steps, total)
    }

    /// The online network (the one that acts greedily after training).
    pub fn q(&self) -> &QNetwork {
        &self.q
    }

    /// The target network.
    pub fn target(&self) -> &QNetwork {
        &self.target
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Stores environment `env`'s step in the replay buffer: at once with `n_steps` 1, or
    /// once its n-step return is known (at the latest when its episode ends).
    pub fn record(&mut self, env: usize, step: Step) {
        self.nstep.push(env, step, &mut self.released);
        for t in self.released.drain(..) {
            self.buffer.push(&t);
        }
    }

    /// One gradient step on a sampled minibatch, outside any schedule (benchmarks, tests);
    /// returns the loss.
    pub fn train_step(&mut self) -> Result<f32> {
        self.split(false).0.step()
    }

    /// SB3's after-step bookkeeping for the environment steps since `from` (none of which
    /// trained), on a vector of `n_envs` environments (1: a single one) with SB3's `n_envs`
    /// meaning: each vector step adds `n_envs` to the step count (transitions), `train_freq`
    /// counts vector steps, and the target update falls due every
    /// `max(target_update_interval / n_envs, 1)` vector steps (DQN's `_on_step`). First the
    /// hard target update if one fell due, then the training phase if this step is a training
    /// step: run now, returning its mean loss, or with `overlap` left pending for
    /// [`Dqn::act_while_learning`] to run alongside the next steps.
    pub fn learn_if_due(&mut self, from: u64, n_envs: u64) -> Result<Option<f32>> {
        let n = n_envs.max(1);
        let (v_from, v) = (from / n, self.steps / n);
        let tui = (self.cfg.target_update_interval / n).max(1);
        // Nothing trained since `from`: several updates due in the stretch are one copy.
        let due = v / tui - v_from / tui;
        if due > 0 {
            self.target.copy_from(&self.q)?;
            self.target_updates += due;
        }
        if !(self.steps > self.cfg.learning_starts
            && v.is_multiple_of(self.cfg.train_freq.max(1))
            && !self.buffer.is_empty())
        {
            return Ok(None);
        }
        let n = self.cfg.gradient_steps;
        if self.cfg.overlap {
            self.pending_gradient_steps = n;
            return Ok(None);
        }
        Ok(Some(self.split(false).0.train(n)?))
    }

    /// Records SB3's counters from now on (see [`Trace`]).
    pub fn start_trace(&mut self) {
        self.trace = Some(Trace::default());
    }

    /// The counters recorded since [`Dqn::start_trace`], ending the recording.
    pub fn take_trace(&mut self) -> Option<Trace> {
        self.trace.take()
    }

    /// The learner and the actor, borrowed apart so that a training phase can run while the
    /// actor acts; `phase_alongside`: the actor acts with the copy of `q` made before that
    /// phase (see [`DqnConfig::overlap`]), else with `q` itself.
    fn split(&mut self, phase_alongside: bool) -> (Learner<'_>, Actor<'_>) {
        let acting = match (&self.acting_copy, phase_alongside) {
            (Some(copy), true) => copy,
            _ => &self.q,
        };
        let learner = Learner {
            q: &self.q,
            target: &self.target,
            opt: &mut self.opt,
            buffer: &self.buffer,
            rng: &mut self.sample_rng,
            batch: &mut self.batch,
            cfg: &self.cfg,
            device: &self.device,
            gradient_steps: &mut self.gradient_steps,
        };
        let actor = Actor {
            q: acting,
            rng: &mut self.explore_rng,
            cfg: &self.cfg,
            device: &self.device,
            steps: &mut self.steps,
            trace: self.trace.as_mut().map(|t| &mut t.steps),
        };
        (learner, actor)
    }

    /// Writes the online and target networks to `path` (safetensors), atomically.
    pub fn save_weights(&self, path: &Path) -> Result<()> {
        self.save_weights_with(path, None)
    }

    /// [`Dqn::save_weights`] with `meta` (bytes) stored in the same file as the U8 tensor
    /// [`META_TENSOR`], so that weights and their description are one file, renamed at once.
    pub fn save_weights_with(&self, path: &Path, meta: Option<&[u8]>) -> Result<()> {
        let mut all: HashMap<String, Tensor> = HashMap::new();
        all.extend(self.q.named("q"));
        all.extend(self.target.named("target"));
        if let Some(m) = meta {
            all.insert(
                META_TENSOR.to_owned(),
                Tensor::from_slice(m, m.len(), &self.device)?,
            );
        }
        crate::fsutil::replace_with(path, |tmp| {
            candle_core::safetensors::save(&all, tmp).map_err(std::io::Error::other)
        })
        .map_err(|e| DqnError::Checkpoint {
            path: path.to_path_buf(),
            detail: format!("cannot write the checkpoint: {e}"),
        })
    }

    /// Loads weights saved by [`Dqn::save_weights`]; shapes must match this configuration.
    pub fn load_weights(&mut self, path: &Path) -> Result<()> {
        let t = candle_core::safetensors::load(path, &self.device).map_err(|e| {
            DqnError::Checkpoint {
                path: path.to_path_buf(),
                detail: format!("not a readable safetensors file: {e}"),
            }
        })?;
        self.load_tensors(&t, path)
    }

    /// Sets the online network (`q.<layer>.weight|bias`) and, where present, the target
    /// network (`target.<layer>...`, else a copy of the online one) from named tensors;
    /// `path` names their file in errors.
    pub fn load_tensors(&mut self, t: &HashMap<String, Tensor>, path: &Path) -> Result<()> {
        self.q.load_named("q", t, path)?;
        if t.contains_key("target.0.weight") {
            self.target.load_named("target", t, path)?;
        } else {
            self.target.copy_from(&self.q)?;
        }
        Ok(())
    }
}

/// The tensor of a checkpoint's weights file that holds its metadata (`model.json`'s JSON).
pub const META_TENSOR: &str = "checkpoint.meta";

/// A trained DQN as an evaluation policy: greedy in its online network.
pub struct DqnPolicy {
    q: QNetwork,
    device: Device,
}

impl DqnPolicy {
    pub fn from_dqn(dqn: Dqn) -> Self {
        DqnPolicy {
            q: dqn.q,
            device: dqn.device,
        }
    }
}

impl super::Policy for DqnPolicy {
    fn name(&self) -> &'static str {
        "rl"
    }

    fn act(
        &mut self,
        obs: &crate::env::Observation,
    ) -> std::result::Result<crate::env::Action, super::AgentError> {
        use crate::env::Action;
        // A forward pass over our own tensors cannot fail on valid shapes; IDLE if it did.
        let a = self.q.greedy(&obs.features(), &self.device).unwrap_or(1);
        Ok(Action::from_index(a).unwrap_or(Action::Idle))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn initialisation_is_seeded() {
        let a = Dqn::new(DqnConfig::default()).unwrap();
        let b = Dqn::new(DqnConfig::default()).unwrap();
        let c = Dqn::new(DqnConfig {
            seed: 7,
            ..DqnConfig::default()
        })
        .unwrap();
        let o = [25.0, 10.0, 3.0, 1.0];
        let qa = a.q.q_values(&o, &a.device).unwrap();
        assert_eq!(qa, b.q.q_values(&o, &b.device).unwrap());
        assert_ne!(qa, c.q.q_values(&o, &c.device).unwrap());
        assert_eq!(qa, a.target.q_values(&o, &a.device).unwrap());
        assert_eq!(qa.len(), N_ACTIONS);
    }

    #[test]
    fn a_non_finite_reward_never_reaches_the_weights() {
        let cfg = DqnConfig {
            hidden: vec![8],
            batch_size: 4,
            ..DqnConfig::default()
        };
        let mut dqn = Dqn::new(cfg).unwrap();
        let step = Step {
            obs: padded([1.0; 4]),
            action: 0,
            reward: f32::NAN,
            next: padded([1.0; 4]),
            terminated: false,
            truncated: false,
        };
        dqn.record(0, step);
        let before = dqn.q.q_values(&[1.0; 4], &dqn.device).unwrap();
        let e = dqn.train_step().unwrap_err();
        assert!(
            matches!(e, DqnError::NonFinite { what: "reward", .. }),
            "{e}"
        );
        assert_eq!(dqn.q.q_values(&[1.0; 4], &dqn.device).unwrap(), before);
    }
}
