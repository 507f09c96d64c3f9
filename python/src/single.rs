//! One environment: `sumo_llm_rl.SumoEnv`'s engine. Seeds are the crate's traffic seeds; the
//! Gymnasium seeding rules live in the Python class.

use pyo3::prelude::*;
use sumo_llm_rl::env::Env;

use crate::convert::{self, env_error};
use crate::spec::{self, Args};

/// Lets `&mut Env` cross into `Python::allow_threads`, which wants `Send` for its closure.
/// Sound here: the closure runs on the calling thread (the GIL is only released around it),
/// and `NativeEnv` is `unsendable`, so pyo3 keeps the environment on the thread that made it.
pub(crate) struct OnThisThread<T>(pub(crate) T);
// SAFETY: see the type's doc; the value never leaves the thread it was created on.
unsafe impl<T> Send for OnThisThread<T> {}

impl<T> OnThisThread<T> {
    /// Taking `self` makes a closure capture the whole wrapper, not its (unsendable) field.
    pub(crate) fn into_inner(self) -> T {
        self.0
    }
}

#[pyclass(unsendable, module = "sumo_llm_rl._native")]
pub struct NativeEnv {
    /// None once closed.
    env: Option<Env>,
    bounds: ([f32; 4], [f32; 4]),
    max_steps: u32,
    name: String,
    /// The action of the last step, written on rendered frames (None after a reset).
    last_action: Option<sumo_llm_rl::env::Action>,
}

/// Observation, reward, terminated, truncated, info.
type StepResult = ([f32; 4], f64, bool, bool, PyObject);

impl NativeEnv {
    fn env(&mut self) -> PyResult<&mut Env> {
        self.env
            .as_mut()
            .ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("the environment is closed"))
    }
}

#[pymethods]
impl NativeEnv {
    /// Starts SUMO on the scenario (with `gui`, sumo-gui); the first `reset` picks the seed.
    #[new]
    #[pyo3(signature = (args, gui=false))]
    fn new(py: Python<'_>, args: Args, gui: bool) -> PyResult<Self> {
        let s = spec::build(&args)?;
        let bounds = spec::bounds(&s.cfg, &s.scenario);
        let env = py
            .allow_threads(move || {
                let sim = sumo_llm_rl::sim::start_logged(
                    s.backend,
                    &s.sumo,
                    &s.scenario,
                    0,
                    gui,
                    s.log.as_deref(),
                )?;
                Env::new(sim, s.scenario, s.cfg, s.start).map(OnThisThread)
            })
            .map_err(|e| env_error(e, true))?
            .0;
        Ok(NativeEnv {
            max_steps: env.max_steps(),
            name: env.scenario().name.clone(),
            env: Some(env),
            bounds,
            last_action: None,
        })
    }

    /// Restarts SUMO on `seed`'s traffic and inserts the ego: `(observation, reset info)`.
    fn reset(&mut self, py: Python<'_>, seed: u64) -> PyResult<([f32; 4], PyObject)> {
        self.last_action = None;
        let env = OnThisThread(self.env()?);
        let r = py
            .allow_threads(move || env.into_inner().reset(seed))
            .map_err(|e| env_error(e, false))?;
        Ok((r.observation.to_array(), convert::to_py(py, &r)?))
    }

    /// Starts an episode in the running traffic (the ego removed and inserted again), as the
    /// binary's training does by default: no restart, no warm-up; deterministic given the
    /// last `reset`'s seed. `(observation, reset info)`.
    fn reset_continue(&mut self, py: Python<'_>) -> PyResult<([f32; 4], PyObject)> {
        self.last_action = None;
        let env = OnThisThread(self.env()?);
        let r = py
            .allow_threads(move || env.into_inner().reset_continue())
            .map_err(|e| env_error(e, false))?;
        Ok((r.observation.to_array(), convert::to_py(py, &r)?))
    }

    /// One policy step with meta-action `action` (0..=4).
    fn step(&mut self, py: Python<'_>, action: i64) -> PyResult<StepResult> {
        let a = convert::action(action)?;
        let env = OnThisThread(self.env()?);
        let out = py
            .allow_threads(move || env.into_inner().step(a))
            .map_err(|e| env_error(e, false))?;
        self.last_action = Some(a);
        let truncated = out.done == Some(sumo_llm_rl::env::Termination::TimeLimit);
        let terminated = out.done.is_some() && !truncated;
        let info = convert::step_info(py, &out.record)?;
        Ok((
            out.observation.to_array(),
            out.reward,
            terminated,
            truncated,
            info,
        ))
    }

    /// The benchmark's baseline: `actions` stepped in Rust with no Python between the steps,
    /// until the episode ends. `(policy steps, SUMO steps, seconds in env.step)`.
    fn time_native_steps(
        &mut self,
        py: Python<'_>,
        actions: Vec<i64>,
    ) -> PyResult<(u32, u64, f64)> {
        let actions = actions
            .into_iter()
            .map(convert::action)
            .collect::<PyResult<Vec<_>>>()?;
        let env = OnThisThread(self.env()?);
        py.allow_threads(move || {
            let env = env.into_inner();
            let dt = env.sim_info().step_length;
            let (mut steps, mut sumo_steps, mut secs) = (0, 0, 0.0);
            for a in actions {
                let before = env.sim_mut().time();
                let t = std::time::Instant::now();
                let out = env.step(a)?;
                secs += t.elapsed().as_secs_f64();
                steps += 1;
                sumo_steps += ((env.sim_mut().time() - before) / dt).round() as u64;
                if out.done.is_some() {
                    break;
                }
            }
            Ok((steps, sumo_steps, secs))
        })
        .map_err(|e| env_error(e, false))
    }

    /// An RGB frame of the ego's surroundings after the last step, `height` rows of `width`
    /// pixels, 3 bytes each (our renderer: no display, no sumo-gui).
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        let view = sumo_llm_rl::env::render::View { width, height };
        let last = self.last_action;
        let env = self.env()?;
        let rgb = sumo_llm_rl::env::render::frame(env, last, view)
            .map_err(pyo3::exceptions::PyValueError::new_err)?;
        Ok(pyo3::types::PyBytes::new(py, &rgb))
    }

    /// Shuts SUMO down (idempotent).
    fn close(&mut self, py: Python<'_>) {
        if let Some(env) = self.env.take() {
            let env = OnThisThread(env);
            py.allow_threads(move || drop(env));
        }
    }

    /// `(low, high)` of the observation.
    #[getter]
    fn bounds(&self) -> ([f32; 4], [f32; 4]) {
        self.bounds
    }

    /// Policy steps in an episode (the time limit).
    #[getter]
    fn max_steps(&self) -> u32 {
        self.max_steps
    }

    /// The scenario's name (the `.sumocfg`'s stem).
    #[getter]
    fn scenario(&self) -> String {
        self.name.clone()
    }
}
