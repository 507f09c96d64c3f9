//! N environments at once: `sumo_llm_rl.SumoVectorEnv`'s engine, the crate's `VecEnv` (one
//! SUMO and one thread each, SB3's same-step autoreset, environment `i`'s `k`-th episode on
//! seed `seed + i + k * N`).

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sumo_llm_rl::env::vector::{self, VecEnv, VecInfo};

use crate::convert::{self, env_error};
use crate::single::OnThisThread;
use crate::spec::{self, Args};

#[pyclass(unsendable, module = "sumo_llm_rl._native")]
pub struct NativeVecEnv {
    /// None once closed.
    envs: Option<VecEnv>,
    n: usize,
    bounds: ([f32; 4], [f32; 4]),
}

/// Observations, rewards, terminated, truncated, infos (one dict per environment).
type VecStepResult = (Vec<[f32; 4]>, Vec<f64>, Vec<bool>, Vec<bool>, Vec<PyObject>);

impl NativeVecEnv {
    fn envs(&mut self) -> PyResult<&mut VecEnv> {
        self.envs
            .as_mut()
            .ok_or_else(|| PyRuntimeError::new_err("the vector environment is closed"))
    }
}

/// One environment's info: the step's record; on the step that ended an episode also
/// `final_observation` (that episode's last) and `reset` (the next episode's start).
fn info(py: Python<'_>, i: &VecInfo) -> PyResult<PyObject> {
    let d = convert::step_info(py, &i.record)?;
    let dict = d.downcast_bound::<PyDict>(py)?;
    if let Some(o) = &i.final_observation {
        dict.set_item("final_observation", o.to_array())?;
    }
    if let Some(r) = &i.reset {
        dict.set_item("reset", convert::to_py(py, r)?)?;
    }
    Ok(d)
}

#[pymethods]
impl NativeVecEnv {
    /// Starts `n` SUMOs (TraCI), all at once.
    #[new]
    #[pyo3(signature = (args, n, seed=0))]
    fn new(py: Python<'_>, args: Args, n: usize, seed: u64) -> PyResult<Self> {
        let s = spec::build(&args)?;
        let bounds = spec::bounds(&s.cfg, &s.scenario);
        let envs = py
            .allow_threads(move || vector::launch(s, n, seed))
            .map_err(|e| env_error(e, true))?;
        Ok(NativeVecEnv {
            envs: Some(envs),
            n,
            bounds,
        })
    }

    /// Resets every environment; with `seed`, the seed sequence restarts there (environment
    /// `i` on `seed + i`), else it goes on. `(observations, reset infos)`.
    #[pyo3(signature = (seed=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seed: Option<u64>,
    ) -> PyResult<(Vec<[f32; 4]>, Vec<PyObject>)> {
        let envs = OnThisThread(self.envs()?);
        let resets = py
            .allow_threads(move || {
                let envs = envs.into_inner();
                match seed {
                    Some(s) => envs.reset_with_seed(s),
                    None => envs.reset(),
                }
            })
            .map_err(|e| env_error(e, false))?;
        let obs = resets.iter().map(|r| r.observation.to_array()).collect();
        let infos = resets
            .iter()
            .map(|r| convert::to_py(py, r))
            .collect::<PyResult<_>>()?;
        Ok((obs, infos))
    }

    /// Steps every environment with its action; finished ones reset in the same step.
    fn step(&mut self, py: Python<'_>, actions: Vec<i64>) -> PyResult<VecStepResult> {
        let actions = actions
            .into_iter()
            .map(convert::action)
            .collect::<PyResult<Vec<_>>>()?;
        let envs = OnThisThread(self.envs()?);
        let out = py
            .allow_threads(move || envs.into_inner().step(&actions))
            .map_err(|e| env_error(e, false))?;
        let infos = out
            .infos
            .iter()
            .map(|i| info(py, i))
            .collect::<PyResult<_>>()?;
        let obs = out
            .observations
            .iter()
            .map(sumo_llm_rl::env::Observation::to_array)
            .collect();
        Ok((obs, out.rewards, out.terminated, out.truncated, infos))
    }

    /// Shuts every SUMO down (idempotent).
    fn close(&mut self, py: Python<'_>) {
        if let Some(envs) = self.envs.take() {
            let envs = OnThisThread(envs);
            py.allow_threads(move || drop(envs));
        }
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    /// `(low, high)` of one environment's observation.
    #[getter]
    fn bounds(&self) -> ([f32; 4], [f32; 4]) {
        self.bounds
    }
}
