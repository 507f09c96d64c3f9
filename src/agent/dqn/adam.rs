//! Adam, fused: one in-place pass over each parameter's values per step, with the
//! gradient-clipping factor folded in.

use std::cell::RefCell;

use candle_core::{CpuStorage, Layout, Storage, Tensor, Var};

use super::Result;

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
pub(super) struct Adam {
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
    pub(super) fn new(vars: Vec<Var>, lr: f64, eps: f64) -> Adam {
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

    /// The squared global norm of the gradients of this optimiser's parameters, summed
    /// straight from the gradient buffers (for clipping, as torch's `clip_grad_norm_`).
    pub(super) fn squared_grad_norm(
        &self,
        grads: &candle_core::backprop::GradStore,
    ) -> Result<f32> {
        let mut sq = 0f32;
        for p in &self.params {
            if let Some(g) = grads.get(p.var.as_tensor()) {
                sq += with_cpu_slice(g, |g| g.iter().map(|x| x * x).sum::<f32>())?;
            }
        }
        Ok(sq)
    }

    /// One update with the gradients scaled by `grad_scale` (clipping).
    pub(super) fn step(
        &mut self,
        grads: &candle_core::backprop::GradStore,
        grad_scale: f32,
    ) -> Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::dqn::network::QNetwork;
    use crate::agent::dqn::{N_ACTIONS, OBS_DIM};
    use candle_core::Device;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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
}
