//! The gradient step: a minibatch from the replay buffer, the Huber TD loss against the
//! target network, clipping by global norm, and the fused Adam update.

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;

use super::adam::Adam;
use super::network::QNetwork;
use super::replay::{Batch, ReplayBuffer};
use super::{DqnConfig, DqnError, Result};

/// What a training phase reads and writes, borrowed apart from [`super::Actor`] so the two
/// can run on two threads.
pub(super) struct Learner<'a> {
    pub(super) q: &'a QNetwork,
    pub(super) target: &'a QNetwork,
    pub(super) opt: &'a mut Adam,
    pub(super) buffer: &'a ReplayBuffer,
    pub(super) rng: &'a mut ChaCha8Rng,
    pub(super) batch: &'a mut Batch,
    pub(super) cfg: &'a DqnConfig,
    pub(super) device: &'a Device,
    pub(super) gradient_steps: &'a mut u64,
}

impl Learner<'_> {
    /// `n` gradient steps; the mean loss.
    pub(super) fn train(&mut self, n: u32) -> Result<f32> {
        let mut sum = 0.0;
        for _ in 0..n {
            sum += self.step()?;
        }
        Ok(sum / n.max(1) as f32)
    }

    /// One gradient step on a sampled minibatch; returns the loss.
    pub(super) fn step(&mut self) -> Result<f32> {
        let (cfg, d) = (self.cfg, self.device);
        let n = cfg.batch_size;
        if self.buffer.is_empty() {
            return Err(DqnError::EmptyBuffer);
        }
        self.buffer.sample_into(n, self.rng, self.batch);
        let b = &*self.batch;
        check_finite(b)?;
        let obs = Tensor::from_slice(&b.obs, (n, cfg.obs_dim), d)?;
        let next = Tensor::from_slice(&b.next_obs, (n, cfg.obs_dim), d)?;
        let actions = Tensor::from_slice(&b.actions, (n, 1), d)?;
        let rewards = Tensor::from_slice(&b.rewards, n, d)?;
        let dones = Tensor::from_slice(&b.dones, n, d)?;
        // y = r + gamma^k (1 - done) max_a' Q_target(s', a'), k = 1 but for n-step returns;
        // double DQN: Q_target(s', a*), a* = argmax_a' Q(s', a').
        let next_q = self.next_values(&next)?;
        let not_done = (1.0 - dones)?;
        // gamma^k for a k-step return; one step (the paper's) keeps the scalar gamma.
        let bootstrap = if cfg.n_steps > 1 {
            let discounts = Tensor::from_slice(&b.discounts, n, d)?;
            ((next_q * not_done)? * discounts)?
        } else {
            (next_q * not_done)?.affine(cfg.gamma, 0.0)?
        };
        let y = (rewards + bootstrap)?;
        let q_sa = self.q.forward(&obs)?.gather(&actions, 1)?.squeeze(1)?;
        let loss = candle_nn::loss::huber(&q_sa, &y, cfg.huber_delta)?;
        let grads = loss.backward()?;
        // Clip by global norm, as torch's clip_grad_norm_.
        let norm = self.opt.squared_grad_norm(&grads)?.sqrt();
        let max = cfg.max_grad_norm as f32;
        let scale = if norm > max { max / (norm + 1e-6) } else { 1.0 };
        self.opt.step(&grads, scale)?;
        *self.gradient_steps += 1;
        Ok(loss.to_scalar::<f32>()?)
    }
}

impl Learner<'_> {
    /// The bootstrap value of each next observation (detached from the graph).
    fn next_values(&self, next: &Tensor) -> Result<Tensor> {
        let target_q = self.target.forward(next)?;
        let v = if self.cfg.double_q {
            let best = self.q.forward(next)?.argmax_keepdim(1)?;
            target_q.gather(&best, 1)?.squeeze(1)?
        } else {
            target_q.max(1)?
        };
        Ok(v.detach())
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

#[cfg(test)]
mod tests {
    use super::super::{padded, Dqn, DqnConfig, Step, N_ACTIONS, OBS_DIM};
    use candle_core::Tensor;

    /// Online and target networks that disagree: a few gradient steps move the online one.
    fn apart(double_q: bool) -> Dqn {
        let mut dqn = Dqn::new(DqnConfig {
            hidden: vec![16],
            batch_size: 8,
            learning_rate: 1e-2,
            double_q,
            ..DqnConfig::default()
        })
        .unwrap();
        for i in 0..32 {
            let f = i as f32 / 8.0;
            let step = Step {
                obs: padded([f, 10.0 - f, 3.0, 1.0]),
                action: i % N_ACTIONS,
                reward: f - 2.0,
                next: padded([f + 0.5; 4]),
                terminated: i % 7 == 0,
                truncated: false,
            };
            dqn.record(0, step);
        }
        for _ in 0..20 {
            dqn.train_step().unwrap();
        }
        dqn
    }

    #[test]
    fn the_bootstrap_is_the_targets_max_or_its_value_of_the_online_choice() {
        let xs: Vec<[f32; 4]> = (0..6)
            .map(|i| [i as f32, 1.0, 2.0 * i as f32, 5.0])
            .collect();
        let flat: Vec<f32> = xs.iter().flatten().copied().collect();
        let mut differ = 0;
        for double_q in [false, true] {
            let mut dqn = apart(double_q);
            let d = dqn.device.clone();
            let next = Tensor::from_slice(&flat, (xs.len(), 4), &d).unwrap();
            let got: Vec<f32> = dqn
                .split(false)
                .0
                .next_values(&next)
                .unwrap()
                .to_vec1()
                .unwrap();
            for (x, v) in xs.iter().zip(&got) {
                let q = dqn.q.q_values(x, &d).unwrap();
                let t = dqn.target.q_values(x, &d).unwrap();
                let best = (0..N_ACTIONS).fold(0, |b, a| if q[a] > q[b] { a } else { b });
                let max = t.iter().copied().fold(f32::MIN, f32::max);
                let want = if double_q { t[best] } else { max };
                assert!(
                    (v - want).abs() < 1e-5,
                    "double_q {double_q}: {v} vs {want}"
                );
                differ += usize::from((t[best] - max).abs() > 1e-4);
            }
        }
        assert!(
            differ > 0,
            "the networks never disagreed: the test shows nothing"
        );
    }

    #[test]
    fn an_n_step_target_bootstraps_at_gamma_to_the_n() {
        let mut dqn = Dqn::new(DqnConfig {
            hidden: vec![8],
            batch_size: 1,
            buffer_size: 1,
            gamma: 0.5,
            n_steps: 2,
            huber_delta: 1e6,
            ..DqnConfig::default()
        })
        .unwrap();
        let step = |x: f32, reward| Step {
            obs: [x; OBS_DIM],
            action: 2,
            reward,
            next: [x + 1.0; OBS_DIM],
            terminated: false,
            truncated: false,
        };
        // Two steps fill the window of the first: R = 1 + 0.5 * 3, from [2; 4] at 0.25.
        dqn.record(0, step(1.0, 1.0));
        dqn.record(0, step(2.0, 3.0));
        let d = dqn.device.clone();
        let q = dqn.q.q_values(&[1.0; OBS_DIM], &d).unwrap()[2];
        let t = dqn.target.q_values(&[3.0; OBS_DIM], &d).unwrap();
        let y = 2.5 + 0.25 * t.iter().copied().fold(f32::MIN, f32::max);
        let loss = dqn.train_step().unwrap();
        let want = 0.5 * (q - y) * (q - y);
        assert!(
            (loss - want).abs() < 1e-4 * want.max(1.0),
            "{loss} vs {want}"
        );
    }
}
