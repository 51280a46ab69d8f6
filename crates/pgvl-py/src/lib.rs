//! `pgvl._pgvl`: pgvl's Rust core as a CPython extension module (stable ABI, CPython ≥ 3.9).
//!
//! The Python package `pgvl` (`python/pgvl`) wraps it in Gymnasium environments, numpy arrays and
//! typed functions; this module only moves bytes and small lists across the boundary. Bulk data
//! (states, actions, images) travel as little-endian `float32` / `uint8` bytes, which the Python
//! side views with `numpy.frombuffer`; every long computation (stepping and rendering many worlds,
//! planning, generating, a policy's forward pass) runs with the interpreter detached, so other
//! Python threads run meanwhile. Errors arrive as Python exceptions carrying the Rust message:
//! `ValueError` for bad input (a config key, an action of the wrong length, a missing file),
//! `RuntimeError` for a failure (a planner that found no path).

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

mod data;
mod env;
mod policy;

/// The Python exception for an error of the experiment layer: bad input or a failure.
fn py_err(e: pgvl_experiment::ExperimentError) -> PyErr {
    if e.is_bad_input() {
        PyValueError::new_err(e.to_string())
    } else {
        PyRuntimeError::new_err(e.to_string())
    }
}

/// `bytes` of little-endian `float32` values as a vector, or a `ValueError` naming `what`.
fn f32s(bytes: &[u8], what: &str) -> PyResult<Vec<f32>> {
    if !bytes.len().is_multiple_of(4) {
        return Err(PyValueError::new_err(format!(
            "{what}: {} bytes is not a whole number of float32 values",
            bytes.len()
        )));
    }
    Ok(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// A vector of `f32` as little-endian bytes.
fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Keyword arguments as JSON text → a TOML table of config keys, or a `ValueError`.
fn keywords(json: &str, origin: &str) -> PyResult<toml::Table> {
    let value: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| PyValueError::new_err(format!("{origin}keywords are not JSON: {e}")))?;
    match toml::Value::try_from(value) {
        Ok(toml::Value::Table(t)) => Ok(t),
        Ok(_) => Err(PyValueError::new_err(format!("{origin}expected keyword arguments"))),
        Err(e) => Err(PyValueError::new_err(format!(
            "{origin}a keyword's value has no config form ({e}; None is not a config value)"
        ))),
    }
}

/// The module: the world and vector-world cores of the environments, the policy, and the
/// dataset and planning functions.
#[pymodule]
fn _pgvl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<env::World>()?;
    m.add_class::<env::VecWorld>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(env::worlds, m)?)?;
    m.add_function(wrap_pyfunction!(data::generate, m)?)?;
    m.add_function(wrap_pyfunction!(data::load, m)?)?;
    m.add_function(wrap_pyfunction!(data::plan, m)?)?;
    m.add_function(wrap_pyfunction!(data::problems, m)?)?;
    Ok(())
}
