//! n-step returns: each environment's last `n` transitions held back until their n-step
//! return is known, then stored as one transition with its own bootstrap discount.
//!
//! The values are those of SB3's `NStepReplayBuffer` (tested against it in `tests/sb3.rs`):
//! for the transition at step `t`, `R = sum_k gamma^k r_(t+k)` over `k < n`, stopping after
//! the step that ends the episode (terminated or truncated), the next observation of that
//! last step, terminal only where the episode terminated, and the bootstrap discount
//! `gamma^(steps summed)`. SB3 computes them when it samples, and so also samples the
//! newest `n - 1` transitions with shortened returns; here they wait for their `n` steps,
//! and transitions from several environments never mix, whatever order they arrive in.

use std::collections::VecDeque;

use super::OBS_DIM;

/// One environment step, as the training loop sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub obs: [f32; OBS_DIM],
    pub action: usize,
    pub reward: f32,
    pub next: [f32; OBS_DIM],
    /// The episode ended without bootstrapping (a collision, the route's end).
    pub terminated: bool,
    /// The episode was cut by its time limit (it bootstraps, but the next step is another
    /// episode's).
    pub truncated: bool,
}

/// What the replay buffer stores: the n-step return and where it bootstraps from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stored {
    pub obs: [f32; OBS_DIM],
    pub action: usize,
    pub reward: f32,
    pub next: [f32; OBS_DIM],
    pub terminal: bool,
    /// `gamma^k`, `k` the steps summed into `reward`.
    pub discount: f32,
}

/// The held-back steps of every environment.
#[derive(Debug)]
pub struct NStep {
    n: usize,
    gamma: f64,
    pending: Vec<VecDeque<Step>>,
}

impl NStep {
    /// `n` >= 1 (1: every step is stored as it comes, with discount `gamma`).
    pub fn new(n: usize, gamma: f64) -> Self {
        NStep {
            n: n.max(1),
            gamma,
            pending: Vec::new(),
        }
    }

    /// Takes environment `env`'s next step; appends to `out` the transitions whose n-step
    /// return it completes (all that environment's held steps where it ends the episode).
    pub fn push(&mut self, env: usize, step: Step, out: &mut Vec<Stored>) {
        if self.pending.len() <= env {
            self.pending.resize_with(env + 1, VecDeque::new);
        }
        let q = &mut self.pending[env];
        q.push_back(step);
        if step.terminated || step.truncated {
            while !q.is_empty() {
                out.push(fold(q, self.gamma));
                q.pop_front();
            }
        } else if q.len() == self.n {
            out.push(fold(q, self.gamma));
            q.pop_front();
        }
    }
}

/// The n-step transition of the queue's first step over every step held (the last one ends
/// the window).
fn fold(q: &VecDeque<Step>, gamma: f64) -> Stored {
    let (mut ret, mut g) = (0.0f64, 1.0f64);
    for s in q {
        ret += g * f64::from(s.reward);
        g *= gamma;
    }
    let (first, last) = (q[0], q[q.len() - 1]);
    Stored {
        obs: first.obs,
        action: first.action,
        reward: ret as f32,
        next: last.next,
        terminal: last.terminated,
        discount: g as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(r: f32, terminated: bool, truncated: bool) -> Step {
        Step {
            obs: [r; OBS_DIM],
            action: 1,
            reward: r,
            next: [r + 0.5; OBS_DIM],
            terminated,
            truncated,
        }
    }

    #[test]
    fn returns_stop_at_the_episodes_end_and_environments_do_not_mix() {
        let mut ns = NStep::new(3, 0.5);
        let mut out = Vec::new();
        ns.push(0, step(1.0, false, false), &mut out);
        ns.push(1, step(10.0, false, false), &mut out);
        ns.push(0, step(2.0, false, false), &mut out);
        assert!(out.is_empty());
        ns.push(0, step(4.0, false, false), &mut out);
        // 1 + 0.5 * 2 + 0.25 * 4, bootstrapping from step 4's next at 0.125.
        assert_eq!(out.len(), 1);
        assert_eq!((out[0].reward, out[0].discount), (3.0, 0.125));
        assert_eq!(
            (out[0].obs[0], out[0].next[0], out[0].terminal),
            (1.0, 4.5, false)
        );
        out.clear();
        ns.push(0, step(8.0, true, false), &mut out);
        // 2 + 2 + 2 (terminal), then 4 + 4, then 8: every held step of env 0.
        let got: Vec<_> = out
            .iter()
            .map(|s| (s.reward, s.discount, s.terminal))
            .collect();
        assert_eq!(
            got,
            [(6.0, 0.125, true), (8.0, 0.25, true), (8.0, 0.5, true)]
        );
        out.clear();
        ns.push(1, step(20.0, false, true), &mut out);
        let got: Vec<_> = out
            .iter()
            .map(|s| (s.reward, s.discount, s.terminal))
            .collect();
        assert_eq!(got, [(20.0, 0.25, false), (20.0, 0.5, false)]);
        // n = 1 stores every step as it comes.
        let mut one = NStep::new(1, 0.98);
        one.push(0, step(1.0, false, false), &mut out);
        assert_eq!(
            out.last().map(|s| (s.reward, s.discount)),
            Some((1.0, 0.98))
        );
    }
}
