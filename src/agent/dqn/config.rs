//! The DQN's settings: every hyperparameter in [`DqnConfig`], the bounds each is checked
//! against before anything is allocated, and the exploration schedule they define.

use serde::{Deserialize, Serialize};

use super::{DqnError, Result, N_ACTIONS, OBS_DIM};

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
    /// Double DQN (van Hasselt et al. 2016): the online network picks the next action, the
    /// target network values it. Off is the paper's (SB3's) max over the target network.
    pub double_q: bool,
    /// n-step returns (SB3's `n_steps`): a transition's target sums the next `n_steps`
    /// rewards before it bootstraps. 1 is the paper's one-step target.
    pub n_steps: u32,
    /// Which weights are the trained policy. 0 (the paper, SB3 without an evaluation
    /// callback): the final weights. K > 0: the best of the last K snapshots, taken
    /// `select_every` steps apart and ending at the final step, by success rate (then speed)
    /// over `select_episodes` validation episodes on the training net, whose seeds no training
    /// or evaluation episode uses. Training itself is the same either way.
    pub select_candidates: u32,
    pub select_every: u64,
    pub select_episodes: u64,
    /// Values the Q-network takes: the environment's observation width (4, the paper's; 16
    /// with `[observation] kinematics`). Training sets it from the environment; written only
    /// where it is not 4, so that every earlier config, checkpoint and cache key is unchanged.
    #[serde(skip_serializing_if = "is_paper_width")]
    pub obs_dim: usize,
}

// serde's `skip_serializing_if` passes a reference.
#[allow(clippy::trivially_copy_pass_by_ref)]
fn is_paper_width(d: &usize) -> bool {
    *d == crate::env::observation::PAPER_FEATURES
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
            double_q: false,
            n_steps: 1,
            select_candidates: 0,
            select_every: 2_500,
            select_episodes: 30,
            obs_dim: crate::env::observation::PAPER_FEATURES,
        }
    }
}

/// Bytes one transition takes in the replay buffer: two observations, the action, the reward,
/// the done flag and the bootstrap's discount.
pub const TRANSITION_BYTES: u64 = (2 * OBS_DIM as u64 + 4) * 4;
/// Most steps an n-step return may sum: far past any horizon a discount below 1 reaches.
pub const MAX_N_STEPS: u32 = 1000;
/// Most snapshots a training may choose its policy among, and most validation episodes per
/// snapshot: far past what distinguishes them, and within the run's time.
pub const MAX_SELECT_CANDIDATES: u32 = 100;
pub const MAX_SELECT_EPISODES: u64 = 10_000;
/// Deeper plain ReLU MLPs do not train without normalisation; the paper uses two layers.
pub const MAX_HIDDEN_LAYERS: usize = 32;
/// Most environment steps any count of the training loop may name (steps, intervals,
/// checkpoints): millennia of training at SUMO's speed, and far enough from `u64::MAX` that
/// step arithmetic on them (times the number of environments, rounded up) cannot wrap.
pub const MAX_STEP_COUNT: u64 = 1 << 40;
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
            if !(1..=MAX_STEP_COUNT).contains(&n) {
                let e = format!("an integer in 1 ..= {MAX_STEP_COUNT}");
                return bad(field, n.to_string(), e);
            }
        }
        // Written to config.toml and model.json, whose integers are signed 64-bit.
        if self.seed > i64::MAX as u64 {
            let e = format!("an integer in 0 ..= {}", i64::MAX);
            return bad("seed", self.seed.to_string(), e);
        }
        if !(1..=MAX_N_STEPS).contains(&self.n_steps) {
            let e = format!("an integer in 1 ..= {MAX_N_STEPS}");
            return bad("n_steps", self.n_steps.to_string(), e);
        }
        self.validate_selection()?;
        if self.learning_starts > MAX_STEP_COUNT {
            let e = format!("an integer in 0 ..= {MAX_STEP_COUNT}");
            return bad("learning_starts", self.learning_starts.to_string(), e);
        }
        Ok(())
    }

    /// The policy's selection (checked when it is on).
    fn validate_selection(&self) -> Result<()> {
        let bad = |field, value: String, expected: String| {
            Err(DqnError::Config {
                field,
                value,
                expected,
            })
        };
        if self.select_candidates > MAX_SELECT_CANDIDATES {
            let e = format!("an integer in 0 ..= {MAX_SELECT_CANDIDATES}");
            return bad("select_candidates", self.select_candidates.to_string(), e);
        }
        if self.select_candidates == 0 {
            return Ok(());
        }
        if !(1..=MAX_STEP_COUNT).contains(&self.select_every) {
            let e = format!("an integer in 1 ..= {MAX_STEP_COUNT}");
            return bad("select_every", self.select_every.to_string(), e);
        }
        if !(1..=MAX_SELECT_EPISODES).contains(&self.select_episodes) {
            let e = format!("an integer in 1 ..= {MAX_SELECT_EPISODES}");
            return bad("select_episodes", self.select_episodes.to_string(), e);
        }
        Ok(())
    }

    /// The steps of the snapshots the policy is chosen among, in a training of `total` steps:
    /// `total` and up to `select_candidates - 1` steps before it, `select_every` apart (none
    /// before the first step). Empty when selection is off or there is nothing to choose
    /// between (a training shorter than `select_every`: the final weights).
    pub fn candidate_steps(&self, total: u64) -> Vec<u64> {
        let mut steps: Vec<u64> = (0..u64::from(self.select_candidates))
            .map_while(|k| total.checked_sub(k.saturating_mul(self.select_every)))
            .filter(|&s| s > 0)
            .collect();
        if steps.len() < 2 {
            return Vec::new();
        }
        steps.reverse();
        steps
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
        if !(1..=OBS_DIM).contains(&self.obs_dim) {
            let e = format!("an integer in 1 ..= {OBS_DIM}, the observation's width");
            return bad("obs_dim", self.obs_dim.to_string(), e);
        }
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
        let mut sizes = vec![self.obs_dim as u64];
        sizes.extend(self.hidden.iter().map(|&w| w as u64));
        sizes.push(N_ACTIONS as u64);
        sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::dqn::Dqn;

    #[test]
    fn epsilon_decays_linearly_over_the_first_tenth() {
        let c = DqnConfig::default();
        assert_eq!(epsilon(&c, 0, 20_000), 1.0);
        assert!((epsilon(&c, 1_000, 20_000) - 0.525).abs() < 1e-12);
        assert!((epsilon(&c, 2_000, 20_000) - 0.05).abs() < 1e-12);
        assert_eq!(epsilon(&c, 15_000, 20_000), 0.05);
    }

    #[test]
    fn candidates_end_at_the_final_step_and_never_reach_before_the_first() {
        let c = DqnConfig {
            select_candidates: 4,
            select_every: 2_500,
            ..DqnConfig::default()
        };
        assert_eq!(c.candidate_steps(20_000), [12_500, 15_000, 17_500, 20_000]);
        assert_eq!(c.candidate_steps(5_000), [2_500, 5_000]);
        assert!(
            c.candidate_steps(2_500).is_empty(),
            "one snapshot: no choice"
        );
        assert!(DqnConfig::default().candidate_steps(20_000).is_empty());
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
        let e = bad(&|c| c.n_steps = 0);
        assert!(e.contains("`n_steps` = 0"), "{e}");
        let e = bad(&|c| {
            c.select_candidates = 4;
            c.select_episodes = 0;
        });
        assert!(e.contains("`select_episodes` = 0"), "{e}");
        let e = bad(&|c| c.select_candidates = MAX_SELECT_CANDIDATES + 1);
        assert!(e.contains("`select_candidates`"), "{e}");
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
}
