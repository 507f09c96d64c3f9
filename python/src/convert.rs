//! Values between the crate and Python: errors as Python exceptions (with the crate's
//! messages), records as dicts, actions from integers.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;
use sumo_llm_rl::env::{Action, EnvError};

/// A misuse of the environment (a bad argument, a step after the end) is a `ValueError` when
/// building it and a `RuntimeError` later; SUMO failures are `RuntimeError`s.
pub fn env_error(e: EnvError, building: bool) -> PyErr {
    match e {
        EnvError::Usage(m) if building => PyValueError::new_err(m),
        other => PyRuntimeError::new_err(other.to_string()),
    }
}

/// Gymnasium's actions are integers (numpy's too); anything but 0..=4 is refused by name.
pub fn action(a: i64) -> PyResult<Action> {
    usize::try_from(a)
        .ok()
        .and_then(Action::from_index)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "action {a}: expected 0..=4 (LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER)"
            ))
        })
}

/// Any serialisable record of the crate as Python values (dicts, lists, floats, ...).
pub fn to_py<T: serde::Serialize>(py: Python<'_>, value: &T) -> PyResult<PyObject> {
    let v = serde_json::to_value(value)
        .map_err(|e| PyRuntimeError::new_err(format!("cannot convert a record: {e}")))?;
    json_to_py(py, &v)
}

fn json_to_py(py: Python<'_>, v: &Value) -> PyResult<PyObject> {
    Ok(match v {
        Value::Null => py.None(),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any().unbind(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any().unbind(),
            _ => n
                .as_f64()
                .unwrap_or(f64::NAN)
                .into_pyobject(py)?
                .into_any()
                .unbind(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| json_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any().unbind()
        }
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any().unbind()
        }
    })
}

/// The step record as the info dict, with `termination` (why the episode ended, or None)
/// next to the record's own fields. The record's `episode` (how many episodes this
/// environment has begun) is left out: an info must depend on the seed and the actions alone
/// (Gymnasium's determinism check), and `info["episode"]` is where Gymnasium's and SB3's
/// monitors put their episode statistics.
pub fn step_info(py: Python<'_>, record: &sumo_llm_rl::env::StepRecord) -> PyResult<PyObject> {
    let info = to_py(py, record)?;
    let d = info.downcast_bound::<PyDict>(py)?;
    d.del_item("episode")?;
    d.set_item(
        "termination",
        record.done.map(sumo_llm_rl::env::Termination::name),
    )?;
    Ok(info)
}
