//! The replay buffer: a fixed-size ring of transitions, sampled uniformly with replacement.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::nstep::Stored;
use super::OBS_DIM;

/// A fixed-size ring of transitions in flat arrays: pushing allocates nothing.
#[derive(Debug)]
pub(super) struct ReplayBuffer {
    capacity: usize,
    /// Values of each observation that count (the rest is padding).
    width: usize,
    obs: Vec<[f32; OBS_DIM]>,
    next_obs: Vec<[f32; OBS_DIM]>,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    /// 1.0 where the episode terminated (no bootstrapping); time limits are not terminal.
    dones: Vec<f32>,
    /// The bootstrap's discount, `gamma^k` for a `k`-step return.
    discounts: Vec<f32>,
    pos: usize,
}

/// A sampled minibatch, laid out for tensors.
#[derive(Debug, Default)]
pub(super) struct Batch {
    pub(super) obs: Vec<f32>,
    pub(super) next_obs: Vec<f32>,
    pub(super) actions: Vec<u32>,
    pub(super) rewards: Vec<f32>,
    pub(super) dones: Vec<f32>,
    pub(super) discounts: Vec<f32>,
}

impl ReplayBuffer {
    pub(super) fn new(capacity: usize, width: usize) -> Self {
        ReplayBuffer {
            capacity: capacity.max(1),
            width: width.min(OBS_DIM),
            obs: Vec::with_capacity(capacity),
            next_obs: Vec::with_capacity(capacity),
            actions: Vec::with_capacity(capacity),
            rewards: Vec::with_capacity(capacity),
            dones: Vec::with_capacity(capacity),
            discounts: Vec::with_capacity(capacity),
            pos: 0,
        }
    }

    pub(super) fn len(&self) -> usize {
        self.obs.len()
    }

    pub(super) fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }

    pub(super) fn push(&mut self, t: &Stored) {
        let d = if t.terminal { 1.0 } else { 0.0 };
        if self.obs.len() < self.capacity {
            self.obs.push(t.obs);
            self.next_obs.push(t.next);
            self.actions.push(t.action as u32);
            self.rewards.push(t.reward);
            self.dones.push(d);
            self.discounts.push(t.discount);
        } else {
            let i = self.pos;
            self.obs[i] = t.obs;
            self.next_obs[i] = t.next;
            self.actions[i] = t.action as u32;
            self.rewards[i] = t.reward;
            self.dones[i] = d;
            self.discounts[i] = t.discount;
        }
        self.pos = (self.pos + 1) % self.capacity;
    }

    /// `n` transitions drawn uniformly with replacement (as SB3), into `out`.
    pub(super) fn sample_into(&self, n: usize, rng: &mut ChaCha8Rng, out: &mut Batch) {
        out.obs.clear();
        out.next_obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.dones.clear();
        out.discounts.clear();
        if self.is_empty() {
            return;
        }
        for _ in 0..n {
            let i = rng.random_range(0..self.len());
            out.obs.extend_from_slice(&self.obs[i][..self.width]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i][..self.width]);
            out.actions.push(self.actions[i]);
            out.rewards.push(self.rewards[i]);
            out.dones.push(self.dones[i]);
            out.discounts.push(self.discounts[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn replay_buffer_wraps_and_samples_what_was_pushed() {
        let mut b = ReplayBuffer::new(3, 4);
        for i in 0..5 {
            let f = i as f32;
            b.push(&Stored {
                obs: super::super::padded([f; 4]),
                action: i % 5,
                reward: f,
                next: super::super::padded([f + 1.0; 4]),
                terminal: i == 4,
                discount: 0.5,
            });
        }
        assert_eq!(b.len(), 3);
        // Slots hold 3, 4 and 2 (the oldest, 0 and 1, were overwritten).
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::default();
        b.sample_into(200, &mut rng, &mut batch);
        assert_eq!(batch.actions.len(), 200);
        assert_eq!(batch.obs.len(), 800, "four values of each, not the padding");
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
}
