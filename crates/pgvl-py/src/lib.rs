//! `pgvl._pgvl`: pgvl's Rust core as a CPython extension module (stable ABI, CPython ≥ 3.9).
//!
//! The Python package `pgvl` (`python/pgvl`) wraps it in Gymnasium environments, numpy arrays and
//! typed functions; this module only moves bytes and small lists across the boundary. Bulk data
//! (states, actions, images) travel as little-endian `float32` / `uint8` bytes, which the Python
//! side views with `numpy.frombuffer`; every long computation (stepping and rendering many worlds,
//! planning, generating, a policy's forward pass) runs with the interpreter detached, so other
//! Python threads run meanwhile. Errors arrive as Python exceptions carrying the Rust message:
//! `ValueError` for bad input (a config key, an action of the wrong length, a missing file),
//! `RuntimeError` for a failure (a planner that found no path). Every function and method that
//! does real work runs inside [`guarded`], so a Rust panic reaches Python as a `RuntimeError`
//! (`pgvl internal error: ...`), never as pyo3's `PanicException`, which `except Exception` misses.

use std::panic::{AssertUnwindSafe, catch_unwind};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

mod data;
mod env;
mod policy;

/// Runs `f`, turning a Rust panic inside it (on this thread, inside `py.detach`, or on a rayon
/// worker, which rayon hands back to this thread) into `RuntimeError("pgvl internal error: ...")`.
/// A panic is a bug in pgvl, never bad input; what `f` borrowed mutably may be left half-updated.
fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into());
        Err(PyRuntimeError::new_err(format!("pgvl internal error: {message}")))
    })
}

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

/// Keyword arguments as JSON text → a TOML table of config keys, or a `ValueError` naming the
/// keyword whose value has no config form.
fn keywords(json: &str, origin: &str) -> PyResult<toml::Table> {
    let value: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| PyValueError::new_err(format!("{origin}keywords are not JSON: {e}")))?;
    let serde_json::Value::Object(map) = value else {
        return Err(PyValueError::new_err(format!("{origin}expected keyword arguments (a JSON object)")));
    };
    let mut table = toml::Table::new();
    for (key, value) in map {
        let v = toml::Value::try_from(&value).map_err(|e| {
            PyValueError::new_err(format!(
                "{origin}keyword `{key}`: the value has no config form ({e}; expected numbers within \
                 ±2^63, strings, bools, lists and dicts, no None)"
            ))
        })?;
        table.insert(key, v);
    }
    Ok(table)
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
