//! DQN on candle, in the spirit of CleanRL's single-file DQN: every hyperparameter is in
//! [`DqnConfig`], and the whole algorithm (Q-network, target network, replay buffer,
//! epsilon-greedy exploration, Huber TD loss, Adam, gradient clipping, hard target updates)
//! is in this file. Defaults are the paper's, SB3's DQN defaults where the paper is silent.
//!
//! Determinism: network initialisation, exploration and replay sampling each draw from their
//! own ChaCha8 stream seeded from `seed`, and candle runs on one CPU thread (see
//! [`init_threads`]); the same seed and environment give the same weights.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use std::cell::RefCell;

use candle_core::{CpuStorage, DType, Device, Layout, Storage, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Observation size (speed + three TTCs) and number of meta-actions.
pub const OBS_DIM: usize = 4;
pub const N_ACTIONS: usize = 5;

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
}

pub type Result<T> = std::result::Result<T, DqnError>;

/// Every hyperparameter of the agent. The paper's values, SB3's DQN defaults elsewhere.
///
/// [`DqnConfig::validate`] bounds every field before anything is allocated:
/// - `hidden`: at most [`MAX_HIDDEN_LAYERS`] layers, each of 1 ..= [`MAX_HIDDEN_WIDTH`] units,
///   and the parameters of the networks and optimiser together must fit in memory;
/// - `buffer_size` >= 1, and `buffer_size` x [`TRANSITION_BYTES`] must fit in memory (the ring
///   is allocated up front; memory = this machine's physical memory, see [`memory_limit`]);
/// - `batch_size` in 1 ..= `buffer_size`; `train_freq`, `gradient_steps`,
///   `target_update_interval` >= 1;
/// - `learning_rate` in (0, 1]; `gamma` and the three exploration values in [0, 1];
///   `huber_delta` and `adam_eps` finite and > 0; `max_grad_norm` > 0 (inf: no clipping).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// Hidden layer sizes of the Q-network MLP (ReLU).
    pub hidden: Vec<usize>,
    pub learning_rate: f64,
    pub buffer_size: usize,
    /// Environment steps before the first gradient step.
    pub learning_starts: u64,
    pub batch_size: usize,
    pub gamma: f64,
    /// Environment steps between training phases ...
    pub train_freq: u64,
    /// ... and gradient steps in each.
    pub gradient_steps: u32,
    /// Environment steps between hard target-network updates.
    pub target_update_interval: u64,
    /// Share of training over which epsilon decays linearly.
    pub exploration_fraction: f64,
    pub exploration_initial_eps: f64,
    pub exploration_final_eps: f64,
    /// Gradient clipping by global norm.
    pub max_grad_norm: f64,
    /// Huber loss threshold (SB3's smooth L1: 1).
    pub huber_delta: f64,
    pub adam_eps: f64,
    pub seed: u64,
    /// Run each training phase's gradient steps on a second thread while the next
    /// `train_freq` environment steps are simulated, acting with the weights from before
    /// that phase (a policy lag of one phase). Deterministic, but not SB3's order, so off by
    /// default.
    pub overlap: bool,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            hidden: vec![256, 256],
            learning_rate: 1e-4,
            buffer_size: 50_000,
            learning_starts: 1_000,
            batch_size: 64,
            gamma: 0.98,
            train_freq: 4,
            gradient_steps: 4,
            target_update_interval: 1_000,
            exploration_fraction: 0.1,
            exploration_initial_eps: 1.0,
            exploration_final_eps: 0.05,
            max_grad_norm: 10.0,
            huber_delta: 1.0,
            adam_eps: 1e-8,
            seed: 42,
            overlap: false,
        }
    }
}

/// Bytes one transition takes in the replay buffer: two observations, the action, the reward
/// and the done flag.
pub const TRANSITION_BYTES: u64 = (2 * OBS_DIM as u64 + 3) * 4;
/// Deeper plain ReLU MLPs do not train without normalisation; the paper uses two layers.
pub const MAX_HIDDEN_LAYERS: usize = 32;
/// Far wider than any DQN on a 4-value observation needs; keeps a product of two widths in
/// range of every integer type used for shapes.
pub const MAX_HIDDEN_WIDTH: usize = 1 << 20;
/// f32 copies of every parameter alive during training: online, target, acting copy,
/// gradient, Adam's two moments.
const PARAMETER_COPIES: u64 = 6;

/// The memory a configuration may ask for: this machine's physical memory (16 GiB where it
/// cannot be read). Above it, allocating the replay buffer aborts the process or swaps it
/// to a halt; refusing the configuration with the number is kinder.
pub fn memory_limit() -> u64 {
    // SAFETY: sysconf only reads system constants.
    let (pages, page) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    match (u64::try_from(pages), u64::try_from(page)) {
        (Ok(n), Ok(p)) if n > 0 && p > 0 => n.saturating_mul(p),
        _ => 16 << 30,
    }
}

impl DqnConfig {
    /// Checks every field against the limits documented on [`DqnConfig`]; the error names
    /// the field, its value and what is accepted.
    pub fn validate(&self) -> Result<()> {
        let bad = |field, value: String, expected: String| {
            Err(DqnError::Config {
                field,
                value,
                expected,
            })
        };
        self.validate_sizes()?;
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        for (field, x) in [
            ("gamma", self.gamma),
            ("exploration_fraction", self.exploration_fraction),
            ("exploration_initial_eps", self.exploration_initial_eps),
            ("exploration_final_eps", self.exploration_final_eps),
        ] {
            if !unit(x) {
                return bad(field, x.to_string(), "a number in [0, 1]".into());
            }
        }
        if !(self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            let v = self.learning_rate.to_string();
            return bad("learning_rate", v, "a number in (0, 1]".into());
        }
        for (field, x) in [
            ("huber_delta", self.huber_delta),
            ("adam_eps", self.adam_eps),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return bad(field, x.to_string(), "a finite number > 0".into());
            }
        }
        if self.max_grad_norm.is_nan() || self.max_grad_norm <= 0.0 {
            let v = self.max_grad_norm.to_string();
            return bad("max_grad_norm", v, "a number > 0 (inf: no clipping)".into());
        }
        for (field, n) in [
            ("train_freq", self.train_freq),
            ("gradient_steps", u64::from(self.gradient_steps)),
            ("target_update_interval", self.target_update_interval),
        ] {
            if n == 0 {
                return bad(field, "0".into(), "an integer >= 1".into());
            }
        }
        Ok(())
    }

    /// The fields that size allocations: the network, the replay buffer, the minibatch.
    fn validate_sizes(&self) -> Result<()> {
        let bad = |field, value: String, expected: String| {
            Err(DqnError::Config {
                field,
                value,
                expected,
            })
        };
        let limit = memory_limit();
        if self.hidden.len() > MAX_HIDDEN_LAYERS {
            let v = format!("{} layers", self.hidden.len());
            return bad("hidden", v, format!("at most {MAX_HIDDEN_LAYERS} layers"));
        }
        if let Some(w) = self
            .hidden
            .iter()
            .find(|w| !(1..=MAX_HIDDEN_WIDTH).contains(*w))
        {
            let e = format!("layer widths in 1 ..= {MAX_HIDDEN_WIDTH}");
            return bad("hidden", format!("{:?} (width {w})", self.hidden), e);
        }
        let net_bytes = self.parameters() * 4 * PARAMETER_COPIES;
        if net_bytes > limit {
            let v = format!("{:?} ({net_bytes} bytes of parameters)", self.hidden);
            return bad(
                "hidden",
                v,
                format!("a network within {limit} bytes of memory"),
            );
        }
        if self.buffer_size == 0 {
            return bad("buffer_size", "0".into(), "an integer >= 1".into());
        }
        let bytes = (self.buffer_size as u64).saturating_mul(TRANSITION_BYTES);
        if bytes > limit {
            let v = format!(
                "{} ({bytes} bytes at {TRANSITION_BYTES} per transition)",
                self.buffer_size
            );
            return bad(
                "buffer_size",
                v,
                format!("a buffer within this machine's {limit} bytes of memory"),
            );
        }
        if !(1..=self.buffer_size).contains(&self.batch_size) {
            let v = self.batch_size.to_string();
            return bad(
                "batch_size",
                v,
                format!("an integer in 1 ..= buffer_size ({})", self.buffer_size),
            );
        }
        Ok(())
    }

    /// Weights and biases of the Q-network (widths already bounded, so no overflow).
    fn parameters(&self) -> u64 {
        let mut sizes = vec![OBS_DIM as u64];
        sizes.extend(self.hidden.iter().map(|&w| w as u64));
        sizes.push(N_ACTIONS as u64);
        sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }
}

/// Pins candle's CPU thread pool. Its parallel matmul spins on a barrier; with as many
/// threads as this machine's 2 cores, and SUMO on one of them, it stalls. One thread is also
/// what makes training bit-for-bit deterministic. `RAYON_NUM_THREADS` set by the user wins.
pub fn init_threads() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY-free in edition 2021: called at start-up before any thread exists.
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
}

/// SB3's linear schedule: from `start` to `end` over the first `fraction` of training.
pub fn epsilon(cfg: &DqnConfig, step: u64, total: u64) -> f64 {
    let progress = if total == 0 {
        1.0
    } else {
        step as f64 / total as f64
    };
    if cfg.exploration_fraction <= 0.0 || progress >= cfg.exploration_fraction {
        return cfg.exploration_final_eps;
    }
    cfg.exploration_initial_eps
        + (cfg.exploration_final_eps - cfg.exploration_initial_eps) * progress
            / cfg.exploration_fraction
}

/// An MLP whose parameters are candle `Var`s, initialised like PyTorch's `nn.Linear`
/// (uniform in ±1/sqrt(fan_in)) from a seeded generator.
#[derive(Debug)]
pub struct QNetwork {
    layers: Vec<(Var, Var)>,
}

impl QNetwork {
    pub fn new(sizes: &[usize], rng: &mut ChaCha8Rng, device: &Device) -> Result<Self> {
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        for w in sizes.windows(2) {
            let (fan_in, fan_out) = (w[0], w[1]);
            let bound = 1.0 / (fan_in as f32).sqrt();
            let mut draw = |n: usize| -> Vec<f32> {
                (0..n).map(|_| rng.random_range(-bound..bound)).collect()
            };
            let weight = Tensor::from_vec(draw(fan_in * fan_out), (fan_out, fan_in), device)?;
            let bias = Tensor::from_vec(draw(fan_out), fan_out, device)?;
            layers.push((Var::from_tensor(&weight)?, Var::from_tensor(&bias)?));
        }
        Ok(QNetwork { layers })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            h = h
                .matmul(&w.as_tensor().t()?)?
                .broadcast_add(b.as_tensor())?;
            if i < last {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    pub fn vars(&self) -> Vec<Var> {
        self.layers
            .iter()
            .flat_map(|(w, b)| [w.clone(), b.clone()])
            .collect()
    }

    /// A network of the same shape (zeros), to copy into.
    pub fn like(other: &QNetwork, device: &Device) -> Result<QNetwork> {
        let mut layers = Vec::with_capacity(other.layers.len());
        for (w, b) in &other.layers {
            layers.push((
                Var::zeros(w.shape(), DType::F32, device)?,
                Var::zeros(b.shape(), DType::F32, device)?,
            ));
        }
        Ok(QNetwork { layers })
    }

    /// Copies `other`'s parameters into this network (hard target update).
    pub fn copy_from(&self, other: &QNetwork) -> Result<()> {
        for ((w, b), (ow, ob)) in self.layers.iter().zip(&other.layers) {
            w.set(ow.as_tensor())?;
            b.set(ob.as_tensor())?;
        }
        Ok(())
    }

    fn named(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut v = Vec::new();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            v.push((format!("{prefix}.{i}.weight"), w.as_tensor().clone()));
            v.push((format!("{prefix}.{i}.bias"), b.as_tensor().clone()));
        }
        v
    }

    fn load_named(&self, prefix: &str, t: &HashMap<String, Tensor>, path: &Path) -> Result<()> {
        for (i, (w, b)) in self.layers.iter().enumerate() {
            for (name, var) in [
                (format!("{prefix}.{i}.weight"), w),
                (format!("{prefix}.{i}.bias"), b),
            ] {
                let src = t.get(&name).ok_or_else(|| DqnError::Checkpoint {
                    path: path.to_path_buf(),
                    detail: format!("tensor {name} is missing"),
                })?;
                if src.dims() != var.dims() || src.dtype() != DType::F32 {
                    return Err(DqnError::Checkpoint {
                        path: path.to_path_buf(),
                        detail: format!(
                            "tensor {name} is {:?} {:?}, the network needs {:?} f32",
                            src.dtype(),
                            src.dims(),
                            var.dims()
                        ),
                    });
                }
                var.set(src)?;
            }
        }
        Ok(())
    }

    /// The greedy action for one observation.
    pub fn greedy(&self, obs: &[f32; OBS_DIM], device: &Device) -> Result<usize> {
        let x = Tensor::from_slice(obs, (1, OBS_DIM), device)?;
        let q = self.forward(&x)?.squeeze(0)?.to_vec1::<f32>()?;
        Ok(argmax(&q))
    }

    pub fn q_values(&self, obs: &[f32; OBS_DIM], device: &Device) -> Result<Vec<f32>> {
        let x = Tensor::from_slice(obs, (1, OBS_DIM), device)?;
        Ok(self.forward(&x)?.squeeze(0)?.to_vec1::<f32>()?)
    }
}

/// Index of the largest value; the first one on ties (like `torch.argmax`).
pub fn argmax(q: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in q.iter().enumerate() {
        if *v > q[best] {
            best = i;
        }
    }
    best
}

/// The f32 values of a contiguous CPU tensor, without a copy.
fn with_cpu_slice<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    let (storage, layout) = t.storage_and_layout();
    let Storage::Cpu(cpu) = &*storage else {
        return Err(candle_core::Error::Msg("DQN tensors live on the CPU".into()).into());
    };
    let all = cpu.as_slice::<f32>()?;
    let n = layout.shape().elem_count();
    match layout.contiguous_offsets() {
        Some((start, end)) if end - start == n => Ok(f(&all[start..end])),
        _ => Err(candle_core::Error::Msg("a non-contiguous gradient".into()).into()),
    }
}

/// Adam as torch (and so SB3) implements it, no weight decay, in one pass per parameter that
/// updates the weights in place with the gradient-clipping factor folded in. candle-nn's
/// AdamW spends a dozen allocating tensor operations per parameter on the same arithmetic,
/// which cost more than the matrix products of the whole step.
#[derive(Debug)]
struct Adam {
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    t: i32,
    params: Vec<AdamParam>,
}

#[derive(Debug)]
struct AdamParam {
    var: Var,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    fn new(vars: Vec<Var>, lr: f64, eps: f64) -> Adam {
        let params = vars
            .into_iter()
            .map(|var| {
                let n = var.elem_count();
                AdamParam {
                    var,
                    m: vec![0.0; n],
                    v: vec![0.0; n],
                }
            })
            .collect();
        Adam {
            lr: lr as f32,
            beta1: 0.9,
            beta2: 0.999,
            eps: eps as f32,
            t: 0,
            params,
        }
    }

    /// One update with the gradients scaled by `grad_scale` (clipping).
    fn step(&mut self, grads: &candle_core::backprop::GradStore, grad_scale: f32) -> Result<()> {
        self.t += 1;
        let c = AdamStep {
            lr: self.lr,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            scale_m: 1.0 / (1.0 - self.beta1.powi(self.t)),
            scale_v: 1.0 / (1.0 - self.beta2.powi(self.t)),
            grad_scale,
        };
        for p in &mut self.params {
            let Some(g) = grads.get(p.var.as_tensor()) else {
                continue;
            };
            let (var, m, v) = (&p.var, &mut p.m, &mut p.v);
            with_cpu_slice(g, |grad| {
                let update = |theta: &mut [f32]| c.apply(theta, grad, m, v);
                var.as_tensor().inplace_op1(&InPlace(RefCell::new(update)))
            })??;
        }
        Ok(())
    }
}

/// The coefficients of one Adam step.
#[derive(Clone, Copy)]
struct AdamStep {
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    scale_m: f32,
    scale_v: f32,
    grad_scale: f32,
}

impl AdamStep {
    fn apply(
        &self,
        theta: &mut [f32],
        grad: &[f32],
        m: &mut [f32],
        v: &mut [f32],
    ) -> candle_core::Result<()> {
        if grad.len() != theta.len() || m.len() != theta.len() || v.len() != theta.len() {
            candle_core::bail!("adam: parameter, gradient and moments differ in size");
        }
        let (b1, b2) = (self.beta1, self.beta2);
        for (((w, g), m), v) in theta.iter_mut().zip(grad).zip(m).zip(v) {
            let g = g * self.grad_scale;
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            let m_hat = *m * self.scale_m;
            let v_hat = *v * self.scale_v;
            *w -= self.lr * m_hat / (v_hat.sqrt() + self.eps);
        }
        Ok(())
    }
}

/// A closure over a contiguous f32 CPU tensor's values, run in place (candle calls custom
/// ops through `&self`, hence the cell).
struct InPlace<F>(RefCell<F>);

impl<F> candle_core::InplaceOp1 for InPlace<F>
where
    F: FnMut(&mut [f32]) -> candle_core::Result<()>,
{
    fn name(&self) -> &'static str {
        "in-place"
    }

    fn cpu_fwd(&self, s: &mut CpuStorage, l: &Layout) -> candle_core::Result<()> {
        let CpuStorage::F32(values) = s else {
            candle_core::bail!("in-place: f32 only");
        };
        let Some((start, end)) = l.contiguous_offsets() else {
            candle_core::bail!("in-place: non-contiguous tensor");
        };
        (self.0.borrow_mut())(&mut values[start..end])
    }
}

/// A fixed-size ring of transitions in flat arrays: pushing allocates nothing.
#[derive(Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    obs: Vec<[f32; OBS_DIM]>,
    next_obs: Vec<[f32; OBS_DIM]>,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    /// 1.0 where the episode terminated (no bootstrapping); time limits are not terminal.
    dones: Vec<f32>,
    pos: usize,
}

/// A sampled minibatch, laid out for tensors.
#[derive(Debug, Default)]
pub struct Batch {
    pub obs: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub actions: Vec<u32>,
    pub rewards: Vec<f32>,
    pub dones: Vec<f32>,
}

impl ReplayBuffer {
    pub fn new(capacity: usize) -> Self {
        ReplayBuffer {
            capacity: capacity.max(1),
            obs: Vec::with_capacity(capacity),
            next_obs: Vec::with_capacity(capacity),
            actions: Vec::with_capacity(capacity),
            rewards: Vec::with_capacity(capacity),
            dones: Vec::with_capacity(capacity),
            pos: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.obs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }

    pub fn push(
        &mut self,
        obs: [f32; OBS_DIM],
        action: usize,
        reward: f32,
        next: [f32; OBS_DIM],
        terminal: bool,
    ) {
        let d = if terminal { 1.0 } else { 0.0 };
        if self.obs.len() < self.capacity {
            self.obs.push(obs);
            self.next_obs.push(next);
            self.actions.push(action as u32);
            self.rewards.push(reward);
            self.dones.push(d);
        } else {
            let i = self.pos;
            self.obs[i] = obs;
            self.next_obs[i] = next;
            self.actions[i] = action as u32;
            self.rewards[i] = reward;
            self.dones[i] = d;
        }
        self.pos = (self.pos + 1) % self.capacity;
    }

    /// `n` transitions drawn uniformly with replacement (as SB3), into `out`.
    pub fn sample_into(&self, n: usize, rng: &mut ChaCha8Rng, out: &mut Batch) {
        out.obs.clear();
        out.next_obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.dones.clear();
        if self.is_empty() {
            return;
        }
        for _ in 0..n {
            let i = rng.random_range(0..self.len());
            out.obs.extend_from_slice(&self.obs[i]);
            out.next_obs.extend_from_slice(&self.next_obs[i]);
            out.actions.push(self.actions[i]);
            out.rewards.push(self.rewards[i]);
            out.dones.push(self.dones[i]);
        }
    }
}

/// The learner: online and target networks, optimiser, replay buffer, random streams.
#[derive(Debug)]
pub struct Dqn {
    pub cfg: DqnConfig,
    pub q: QNetwork,
    pub target: QNetwork,
    opt: Adam,
    pub buffer: ReplayBuffer,
    explore_rng: ChaCha8Rng,
    sample_rng: ChaCha8Rng,
    batch: Batch,
    pub device: Device,
    /// Environment steps taken so far (survives checkpoints).
    pub steps: u64,
    pub gradient_steps_done: u64,
    /// With `overlap`: the acting copy of `q`, and the gradient steps of the phase that is
    /// due to run alongside the next environment steps.
    actor: Option<QNetwork>,
    pub owed: u32,
    /// Hard target updates done by this process (not saved; for checks against SB3).
    pub target_updates: u64,
    /// When set, vector training records its counters here (for checks against SB3).
    pub trace: Option<Trace>,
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

/// What a training phase reads and writes, borrowed apart from [`Actor`] so the two can run
/// on two threads.
pub struct Learner<'a> {
    q: &'a QNetwork,
    target: &'a QNetwork,
    opt: &'a mut Adam,
    buffer: &'a ReplayBuffer,
    rng: &'a mut ChaCha8Rng,
    batch: &'a mut Batch,
    cfg: &'a DqnConfig,
    device: &'a Device,
    gradient_steps_done: &'a mut u64,
}

impl Learner<'_> {
    /// `n` gradient steps; the mean loss.
    pub fn train(&mut self, n: u32) -> Result<f32> {
        let mut sum = 0.0;
        for _ in 0..n {
            sum += self.step()?;
        }
        Ok(sum / n.max(1) as f32)
    }

    /// One gradient step on a sampled minibatch; returns the loss.
    fn step(&mut self) -> Result<f32> {
        let (cfg, d) = (self.cfg, self.device);
        let n = cfg.batch_size;
        if self.buffer.is_empty() {
            return Err(DqnError::EmptyBuffer);
        }
        self.buffer.sample_into(n, self.rng, self.batch);
        let b = &*self.batch;
        check_finite(b)?;
        let obs = Tensor::from_slice(&b.obs, (n, OBS_DIM), d)?;
        let next = Tensor::from_slice(&b.next_obs, (n, OBS_DIM), d)?;
        let actions = Tensor::from_slice(&b.actions, (n, 1), d)?;
        let rewards = Tensor::from_slice(&b.rewards, n, d)?;
        let dones = Tensor::from_slice(&b.dones, n, d)?;
        // y = r + gamma (1 - done) max_a' Q_target(s', a')
        let next_q = self.target.forward(&next)?.max(1)?.detach();
        let not_done = (1.0 - dones)?;
        let y = (rewards + (next_q * not_done)?.affine(cfg.gamma, 0.0)?)?;
        let q_sa = self.q.forward(&obs)?.gather(&actions, 1)?.squeeze(1)?;
        let loss = candle_nn::loss::huber(&q_sa, &y, cfg.huber_delta)?;
        let grads = loss.backward()?;
        // Clip by global norm, as torch's clip_grad_norm_.
        let mut sq = 0f32;
        for p in &self.opt.params {
            if let Some(g) = grads.get(p.var.as_tensor()) {
                sq += with_cpu_slice(g, |g| g.iter().map(|x| x * x).sum::<f32>())?;
            }
        }
        let norm = sq.sqrt();
        let max = cfg.max_grad_norm as f32;
        let scale = if norm > max { max / (norm + 1e-6) } else { 1.0 };
        self.opt.step(&grads, scale)?;
        *self.gradient_steps_done += 1;
        Ok(loss.to_scalar::<f32>()?)
    }
}

/// Refuses a minibatch holding a reward or observation that is not finite, before it can
/// reach the loss and, through Adam, every weight.
fn check_finite(b: &Batch) -> Result<()> {
    let bad = |what, xs: &[f32]| {
        xs.iter()
            .copied()
            .find(|x| !x.is_finite())
            .map(|value| DqnError::NonFinite { what, value })
    };
    match bad("reward", &b.rewards)
        .or_else(|| bad("observation", &b.obs))
        .or_else(|| bad("observation", &b.next_obs))
    {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// What acting reads and writes: the acting network, the exploration stream, the step count.
pub struct Actor<'a> {
    q: &'a QNetwork,
    rng: &'a mut ChaCha8Rng,
    cfg: &'a DqnConfig,
    device: &'a Device,
    pub steps: &'a mut u64,
}

impl Actor<'_> {
    /// SB3's `_sample_action`: uniformly random actions while fewer than `learning_starts`
    /// steps were taken (the network is not asked), then epsilon-greedy at the current step
    /// of `total`.
    pub fn act(&mut self, obs: &[f32; OBS_DIM], total: u64) -> Result<usize> {
        if *self.steps < self.cfg.learning_starts {
            return Ok(self.rng.random_range(0..N_ACTIONS));
        }
        let eps = epsilon(self.cfg, *self.steps, total);
        if self.rng.random::<f64>() < eps {
            Ok(self.rng.random_range(0..N_ACTIONS))
        } else {
            self.q.greedy(obs, self.device)
        }
    }

    /// [`Actor::act`] for one step of a vector of environments, SB3's way (`_sample_action`
    /// and DQN's `predict`): uniform actions while fewer than `learning_starts` transitions
    /// were taken, then one draw against epsilon for the whole step, which explores in every
    /// environment or in none. Greedy actions are taken one observation at a time, so an
    /// environment's action does not depend on how many others there are. With one
    /// environment this is [`Actor::act`], draw for draw. Returns the exploration rate of
    /// the step (SB3's `exploration_rate`, also during the warm-up, where it is not used).
    pub fn act_vec(
        &mut self,
        obs: &[[f32; OBS_DIM]],
        total: u64,
        out: &mut Vec<usize>,
    ) -> Result<f64> {
        out.clear();
        let eps = epsilon(self.cfg, *self.steps, total);
        let uniform = *self.steps < self.cfg.learning_starts || self.rng.random::<f64>() < eps;
        for o in obs {
            out.push(if uniform {
                self.rng.random_range(0..N_ACTIONS)
            } else {
                self.q.greedy(o, self.device)?
            });
        }
        Ok(eps)
    }
}

impl Dqn {
    pub fn new(cfg: DqnConfig) -> Result<Self> {
        cfg.validate()?;
        let device = Device::Cpu;
        let mut sizes = vec![OBS_DIM];
        sizes.extend(&cfg.hidden);
        sizes.push(N_ACTIONS);
        let mut init = ChaCha8Rng::seed_from_u64(cfg.seed);
        let q = QNetwork::new(&sizes, &mut init, &device)?;
        let target = QNetwork::new(&sizes, &mut init, &device)?;
        target.copy_from(&q)?;
        let opt = Adam::new(q.vars(), cfg.learning_rate, cfg.adam_eps);
        Ok(Dqn {
            buffer: ReplayBuffer::new(cfg.buffer_size),
            explore_rng: ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(1)),
            sample_rng: ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(2)),
            batch: Batch::default(),
            q,
            target,
            opt,
            device,
            steps: 0,
            gradient_steps_done: 0,
            actor: None,
            owed: 0,
            target_updates: 0,
            trace: None,
            cfg,
        })
    }

    /// Re-seeds the exploration and sampling streams for a run resumed at `self.steps`
    /// (the replay buffer is not part of a checkpoint, as in SB3).
    pub fn resume_streams(&mut self) {
        let k = self.steps.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        self.explore_rng = ChaCha8Rng::seed_from_u64(self.cfg.seed.wrapping_add(1) ^ k);
        self.sample_rng = ChaCha8Rng::seed_from_u64(self.cfg.seed.wrapping_add(2) ^ k);
    }

    /// Epsilon-greedy action at training step `step` of `total`.
    pub fn act(&mut self, obs: &[f32; OBS_DIM], total: u64) -> Result<usize> {
        self.split().1.act(obs, total)
    }

    /// One gradient step on a sampled minibatch; returns the loss.
    pub fn train_step(&mut self) -> Result<f32> {
        self.split().0.step()
    }

    /// The learner and the actor, borrowed apart (see [`DqnConfig::overlap`]). Without
    /// overlap the actor acts with `q` itself.
    pub fn split(&mut self) -> (Learner<'_>, Actor<'_>) {
        let learner = Learner {
            q: &self.q,
            target: &self.target,
            opt: &mut self.opt,
            buffer: &self.buffer,
            rng: &mut self.sample_rng,
            batch: &mut self.batch,
            cfg: &self.cfg,
            device: &self.device,
            gradient_steps_done: &mut self.gradient_steps_done,
        };
        let actor = Actor {
            q: self.actor.as_ref().unwrap_or(&self.q),
            rng: &mut self.explore_rng,
            cfg: &self.cfg,
            device: &self.device,
            steps: &mut self.steps,
        };
        (learner, actor)
    }

    /// With `overlap`, gives the actor the learner's current weights (at the start of
    /// training and after each phase has been joined); without, nothing to do.
    pub fn sync_actor(&mut self) -> Result<()> {
        if !self.cfg.overlap {
            return Ok(());
        }
        match &self.actor {
            Some(a) => a.copy_from(&self.q)?,
            None => {
                let copy = QNetwork::like(&self.q, &self.device)?;
                copy.copy_from(&self.q)?;
                self.actor = Some(copy);
            }
        }
        Ok(())
    }

    /// SB3's after-step bookkeeping for the environment steps since `from` (none of which
    /// trained): the hard target update if one fell due, then the training phase if this step
    /// is a training step, run now or, with `overlap`, left in `owed` for the next steps.
    /// Returns the mean loss if it trained.
    pub fn end_of_steps(&mut self, from: u64) -> Result<Option<f32>> {
        self.end_of_vec_steps(from, 1)
    }

    /// [`Dqn::end_of_steps`] for a vector of `n_envs` environments, SB3's `n_envs` meaning:
    /// each vector step adds `n_envs` to the step count (transitions), `train_freq` counts
    /// vector steps, and the target update falls due every `max(target_update_interval /
    /// n_envs, 1)` vector steps (DQN's `_on_step`).
    pub fn end_of_vec_steps(&mut self, from: u64, n_envs: u64) -> Result<Option<f32>> {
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
        if self.cfg.overlap {
            self.owed = self.cfg.gradient_steps;
            return Ok(None);
        }
        let mut sum = 0.0;
        for _ in 0..self.cfg.gradient_steps {
            sum += self.train_step()?;
        }
        Ok(Some(sum / self.cfg.gradient_steps.max(1) as f32))
    }

    /// Writes the online and target networks to `path` (safetensors), atomically.
    pub fn save_weights(&self, path: &Path) -> Result<()> {
        let mut all: HashMap<String, Tensor> = HashMap::new();
        all.extend(self.q.named("q"));
        all.extend(self.target.named("target"));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The fused in-place Adam against candle-nn's AdamW (no weight decay) on the same
    /// gradients, with and without a clipping factor.
    #[test]
    fn fused_adam_matches_candle_adamw() {
        use candle_nn::Optimizer;
        let d = Device::Cpu;
        let make = || {
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            QNetwork::new(&[OBS_DIM, 16, 16, N_ACTIONS], &mut rng, &d).unwrap()
        };
        let (ours, theirs) = (make(), make());
        let mut adam = Adam::new(ours.vars(), 1e-2, 1e-8);
        let mut adamw = candle_nn::AdamW::new(
            theirs.vars(),
            candle_nn::ParamsAdamW {
                lr: 1e-2,
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
                weight_decay: 0.0,
            },
        )
        .unwrap();
        let x = Tensor::from_vec(
            (0..32).map(|i| (i as f32 * 0.37).sin()).collect::<Vec<_>>(),
            (8, OBS_DIM),
            &d,
        )
        .unwrap();
        for (step, scale) in [(0, 1.0f32), (1, 0.25), (2, 1.0)] {
            let g1 = ours.forward(&x).unwrap().sqr().unwrap().sum_all().unwrap();
            let g1 = g1.backward().unwrap();
            adam.step(&g1, scale).unwrap();
            let l2 = theirs
                .forward(&x)
                .unwrap()
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap();
            let mut g2 = l2.backward().unwrap();
            for v in theirs.vars() {
                let g = g2.remove(v.as_tensor()).unwrap();
                g2.insert(v.as_tensor(), (g * f64::from(scale)).unwrap());
            }
            adamw.step(&g2).unwrap();
            for (a, b) in ours.vars().iter().zip(theirs.vars()) {
                let a = a.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let b = b.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let worst = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0f32, f32::max);
                assert!(worst < 1e-6, "step {step}: differs by {worst}");
            }
        }
        // And it moved the weights at all.
        let fresh = make();
        let w = |n: &QNetwork| n.vars()[0].flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_ne!(w(&ours), w(&fresh));
    }

    #[test]
    fn stretches_end_at_training_steps_checkpoints_and_the_total() {
        use crate::agent::train::stretch_end;
        assert_eq!(stretch_end(0, 4, 0, 100), 4);
        assert_eq!(stretch_end(4, 4, 0, 100), 8);
        assert_eq!(stretch_end(5, 4, 0, 100), 8);
        assert_eq!(stretch_end(5, 4, 6, 100), 6);
        assert_eq!(stretch_end(97, 4, 0, 99), 99);
        assert_eq!(stretch_end(3, 0, 0, 99), 4);
        // n environments: steps come n at a time, training every train_freq vector steps,
        // a checkpoint on the first vector step at or after a multiple of `every`.
        use crate::agent::train::vec_stretch_end;
        assert_eq!(vec_stretch_end(0, 2, 4, 0, 100), 8);
        assert_eq!(vec_stretch_end(8, 2, 4, 0, 100), 16);
        assert_eq!(vec_stretch_end(0, 2, 4, 5, 100), 6);
        assert_eq!(vec_stretch_end(6, 2, 4, 5, 100), 8);
        assert_eq!(vec_stretch_end(96, 4, 4, 0, 100), 100);
        assert_eq!(vec_stretch_end(5, 1, 4, 6, 100), stretch_end(5, 4, 6, 100));
    }

    #[test]
    fn epsilon_decays_linearly_over_the_first_tenth() {
        let c = DqnConfig::default();
        assert_eq!(epsilon(&c, 0, 20_000), 1.0);
        assert!((epsilon(&c, 1_000, 20_000) - 0.525).abs() < 1e-12);
        assert!((epsilon(&c, 2_000, 20_000) - 0.05).abs() < 1e-12);
        assert_eq!(epsilon(&c, 15_000, 20_000), 0.05);
    }

    #[test]
    fn replay_buffer_wraps_and_samples_what_was_pushed() {
        let mut b = ReplayBuffer::new(3);
        for i in 0..5 {
            let f = i as f32;
            b.push([f; 4], i % 5, f, [f + 1.0; 4], i == 4);
        }
        assert_eq!(b.len(), 3);
        // Slots hold 3, 4 and 2 (the oldest, 0 and 1, were overwritten).
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::default();
        b.sample_into(200, &mut rng, &mut batch);
        assert_eq!(batch.actions.len(), 200);
        assert_eq!(batch.obs.len(), 800);
        for k in 0..200 {
            let r = batch.rewards[k];
            assert!([2.0, 3.0, 4.0].contains(&r), "{r}");
            assert_eq!(batch.obs[4 * k], r);
            assert_eq!(batch.next_obs[4 * k], r + 1.0);
            assert_eq!(batch.actions[k], r as u32);
            assert_eq!(batch.dones[k], if r == 4.0 { 1.0 } else { 0.0 });
        }
        for r in [2.0, 3.0, 4.0] {
            assert!(batch.rewards.contains(&r));
        }
    }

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
    fn validation_names_the_field_and_the_limit() {
        let bad = |f: &dyn Fn(&mut DqnConfig)| {
            let mut c = DqnConfig::default();
            f(&mut c);
            c.validate().unwrap_err().to_string()
        };
        let e = bad(&|c| c.hidden = vec![0]);
        assert!(e.contains("`hidden`") && e.contains("1 ..="), "{e}");
        let e = bad(&|c| c.buffer_size = usize::MAX);
        assert!(e.contains("`buffer_size`") && e.contains("bytes"), "{e}");
        let e = bad(&|c| c.batch_size = c.buffer_size + 1);
        assert!(e.contains("`batch_size`"), "{e}");
        let e = bad(&|c| c.gamma = f64::NAN);
        assert!(e.contains("`gamma` = NaN"), "{e}");
        let e = bad(&|c| c.learning_rate = f64::INFINITY);
        assert!(e.contains("`learning_rate`"), "{e}");
        let e = bad(&|c| c.target_update_interval = 0);
        assert!(e.contains("`target_update_interval`"), "{e}");
        let e = bad(&|c| c.hidden = vec![MAX_HIDDEN_WIDTH; 8]);
        assert!(e.contains("bytes of parameters"), "{e}");
        // And Dqn::new refuses before allocating.
        let c = DqnConfig {
            hidden: vec![0],
            ..DqnConfig::default()
        };
        assert!(matches!(
            Dqn::new(c),
            Err(DqnError::Config {
                field: "hidden",
                ..
            })
        ));
        DqnConfig::default().validate().unwrap();
    }

    #[test]
    fn a_non_finite_reward_never_reaches_the_weights() {
        let cfg = DqnConfig {
            hidden: vec![8],
            batch_size: 4,
            ..DqnConfig::default()
        };
        let mut dqn = Dqn::new(cfg).unwrap();
        dqn.buffer.push([1.0; 4], 0, f32::NAN, [1.0; 4], false);
        let before = dqn.q.q_values(&[1.0; 4], &dqn.device).unwrap();
        let e = dqn.train_step().unwrap_err();
        assert!(
            matches!(e, DqnError::NonFinite { what: "reward", .. }),
            "{e}"
        );
        assert_eq!(dqn.q.q_values(&[1.0; 4], &dqn.device).unwrap(), before);
    }

    #[test]
    fn argmax_takes_the_first_of_ties() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 0.0]), 1);
        assert_eq!(argmax(&[5.0]), 0);
    }
}
