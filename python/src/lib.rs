//! `sumo_llm_rl._native`: the crate's environment ([`sumo_llm_rl::env::Env`]) and its vector
//! ([`sumo_llm_rl::env::vector::VecEnv`]) as Python classes, for the Gymnasium glue in
//! `python/sumo_llm_rl/`. Everything the environment does happens in the crate; this module
//! only builds it from Python arguments, converts values, and releases the GIL while SUMO runs.

mod convert;
mod single;
mod spec;
mod vector;

use pyo3::prelude::*;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<single::NativeEnv>()?;
    m.add_class::<vector::NativeVecEnv>()?;
    m.add("PINNED_SUMO", sumo_llm_rl::provision::PINNED_VERSION)?;
    Ok(())
}
