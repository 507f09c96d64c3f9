//! The Q-network: a ReLU MLP whose parameters are candle `Var`s, its seeded initialisation,
//! greedy actions, hard copies, and its tensors by name for checkpoints.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{DqnError, Result, OBS_DIM};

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
    pub(super) fn like(other: &QNetwork, device: &Device) -> Result<QNetwork> {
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

    pub(super) fn named(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut v = Vec::new();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            v.push((format!("{prefix}.{i}.weight"), w.as_tensor().clone()));
            v.push((format!("{prefix}.{i}.bias"), b.as_tensor().clone()));
        }
        v
    }

    pub(super) fn load_named(
        &self,
        prefix: &str,
        t: &HashMap<String, Tensor>,
        path: &Path,
    ) -> Result<()> {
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
    pub fn greedy(&self, obs: &[f32], device: &Device) -> Result<usize> {
        let x = self.input(obs, device)?;
        let q = self.forward(&x)?.squeeze(0)?.to_vec1::<f32>()?;
        Ok(argmax(&q))
    }

    pub fn q_values(&self, obs: &[f32], device: &Device) -> Result<Vec<f32>> {
        let x = self.input(obs, device)?;
        Ok(self.forward(&x)?.squeeze(0)?.to_vec1::<f32>()?)
    }

    /// Values the network takes: its first layer's input width.
    pub fn width(&self) -> usize {
        self.layers
            .first()
            .and_then(|(w, _)| w.as_tensor().dims().get(1).copied())
            .unwrap_or(OBS_DIM)
            .min(OBS_DIM)
    }

    /// One observation as a batch of one, of the values the network takes (its first
    /// [`Self::width`]; an observation may carry padding after them).
    fn input(&self, obs: &[f32], device: &Device) -> Result<Tensor> {
        let n = self.width();
        let Some(x) = obs.get(..n) else {
            return Err(DqnError::Candle(candle_core::Error::Msg(format!(
                "an observation of {} values for a network that takes {n}",
                obs.len()
            ))));
        };
        Ok(Tensor::from_slice(x, (1, n), device)?)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_takes_the_first_of_ties() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 0.0]), 1);
        assert_eq!(argmax(&[5.0]), 0);
    }
}
