//! `sumo_llm_rl._native`: the crate's environment ([`sumo_llm_rl::env::Env`]) and its vector
//! ([`sumo_llm_rl::env::vector::VecEnv`]) as Python classes, for the Gymnasium glue in
//! `python/sumo_llm_rl/`. Everything the environment does happens in the crate; this module
//! only builds it from Python arguments, converts values, and releases the GIL while SUMO runs.

mod convert;
mod single;
mod spec;
mod vector;

use pyo3::prelude::*;

/// A libsumo vector's worker: this interpreter serving one simulation over its stdin and
/// stdout (started by the vector itself, see `sumo_llm_rl::sim::remote`).
#[pyfunction]
fn sim_worker() -> PyResult<()> {
    sumo_llm_rl::env::remote::serve()
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("simulator worker: {e}")))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<single::NativeEnv>()?;
    m.add_class::<vector::NativeVecEnv>()?;
    m.add_function(wrap_pyfunction!(sim_worker, m)?)?;
    m.add("PINNED_SUMO", sumo_llm_rl::provision::PINNED_VERSION)?;
    // Workers of a libsumo vector are this interpreter, not a `sumo-llm-rl` binary.
    let exe: String = m.py().import("sys")?.getattr("executable")?.extract()?;
    sumo_llm_rl::sim::remote::set_worker_command(sumo_llm_rl::sim::remote::WorkerCommand {
        program: exe.into(),
        args: vec![
            "-c".into(),
            "from sumo_llm_rl import _native; _native.sim_worker()".into(),
        ],
    });
    Ok(())
}
