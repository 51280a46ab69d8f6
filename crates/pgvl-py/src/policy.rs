//! A trained policy from Python: the same network and the same action rule as `pgvl eval`.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use pgvl_eval::{Policy as _, sanitise};
use pgvl_experiment::Trained;
use pgvl_experiment::evaluate::method_name;
use pgvl_learn::Checkpoint;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::{f32_bytes, f32s, guarded, py_err};

/// A policy checkpoint (π_mp, a visuomotor variant or a baseline), loaded once.
#[pyclass(module = "pgvl._pgvl")]
pub(crate) struct Policy {
    trained: Mutex<Trained>,
    dims: (usize, usize, usize, usize, usize),
    discrete: bool,
    method: String,
    world: String,
    world_config: String,
}

#[pymethods]
impl Policy {
    /// Opens and validates the checkpoint folder `path` (as `pgvl eval --checkpoint` does).
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        guarded(|| py.detach(|| guarded(|| Self::open(&path))))
    }

    /// `(state_dim, action_dim, env_dim, image_height, image_width)` of the training data.
    #[getter]
    fn dims(&self) -> (usize, usize, usize, usize, usize) {
        self.dims
    }
    /// Whether the world's actions are discrete (each value -1, 0 or 1).
    #[getter]
    fn discrete(&self) -> bool {
        self.discrete
    }
    /// The method (`pi_mp`, `finetune_y`, `image_bc`, ...).
    #[getter]
    fn method(&self) -> &str {
        &self.method
    }
    /// The world it was trained in (`grid`, `reacher`).
    #[getter]
    fn world(&self) -> &str {
        &self.world
    }
    /// The world's parameters as JSON text, from the training data.
    #[getter]
    fn world_config(&self) -> &str {
        &self.world_config
    }
    /// Whether `act` reads the images (every policy but π_mp, which reads `y`).
    #[getter]
    fn needs_images(&self) -> PyResult<bool> {
        guarded(|| Ok(self.lock()?.needs_images()))
    }

    /// Actions for `rows` observations: `x` (`rows * state_dim` float32 bytes), `y`
    /// (`rows * env_dim`) and `images` (`rows * height * width` uint8 bytes; may be empty for
    /// π_mp). Returns `rows * action_dim` float32 bytes, each value as a rollout of `pgvl eval`
    /// passes it to the world (discrete actions rounded to -1, 0 or 1). A non-finite value of
    /// `x` or `y` raises `ValueError` naming it and its `(row, column)`.
    fn act<'py>(
        &self,
        py: Python<'py>,
        x: &[u8],
        y: &[u8],
        images: &[u8],
        rows: usize,
    ) -> PyResult<Bound<'py, PyBytes>> {
        guarded(|| self.act_rows(py, [x, y, images], rows))
    }
}

/// A `ValueError` naming `what` and the `(row, column)` of the first non-finite value of `v`
/// (rows of `dim` values), if it holds one.
fn check_finite(v: &[f32], dim: usize, what: &str) -> PyResult<()> {
    match v.iter().position(|e| !e.is_finite()) {
        Some(i) => Err(PyValueError::new_err(format!(
            "{what}: {} at index ({}, {}), expected finite values",
            v[i],
            i / dim.max(1),
            i % dim.max(1)
        ))),
        None => Ok(()),
    }
}

impl Policy {
    fn open(path: &Path) -> PyResult<Self> {
        let ckpt = Checkpoint::open(path).map_err(|e| py_err(e.into()))?;
        let trained = Trained::load(&ckpt).map_err(py_err)?;
        let d = ckpt.config.dims;
        Ok(Self {
            trained: Mutex::new(trained),
            dims: (d.dx, d.du, d.dy, d.h, d.w),
            discrete: ckpt.discrete_actions,
            method: method_name(&ckpt),
            world: ckpt.config.world.clone(),
            world_config: ckpt.config.world_config.clone(),
        })
    }

    fn lock(&self) -> PyResult<MutexGuard<'_, Trained>> {
        self.trained
            .lock()
            .map_err(|_| PyRuntimeError::new_err("the policy is unusable: an earlier call failed inside it"))
    }

    /// [`Policy::act`]'s work on its `[x, y, images]` bytes.
    fn act_rows<'py>(
        &self,
        py: Python<'py>,
        [x, y, images]: [&[u8]; 3],
        rows: usize,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let (dx, du, dy, h, w) = self.dims;
        let (x, y) = (f32s(x, "x")?, f32s(y, "y")?);
        let needs_images = self.lock()?.needs_images();
        let expected = [(x.len(), rows.checked_mul(dx), "x"), (y.len(), rows.checked_mul(dy), "y")];
        for (got, want, what) in expected {
            if Some(got) != want {
                return Err(PyValueError::new_err(format!(
                    "{what}: {got} values for {rows} observations, expected {rows} × {} (the policy was \
                     trained on state_dim {dx}, env_dim {dy})",
                    if what == "x" { dx } else { dy }
                )));
            }
        }
        check_finite(&x, dx, "x")?;
        check_finite(&y, dy, "y")?;
        if needs_images && Some(images.len()) != rows.checked_mul(h * w) {
            return Err(PyValueError::new_err(format!(
                "image: {} bytes for {rows} observations, expected {rows} × {h}×{w}",
                images.len()
            )));
        }
        if rows == 0 {
            return Ok(PyBytes::new(py, &[]));
        }
        let u = py.detach(|| {
            guarded(|| {
                let mut u = self.lock()?.act(&x, &y, images);
                sanitise(&mut u, self.discrete);
                Ok(u)
            })
        })?;
        if u.len() != rows * du {
            return Err(PyRuntimeError::new_err(format!(
                "the policy gave {} values for {rows} rows",
                u.len()
            )));
        }
        Ok(PyBytes::new(py, &f32_bytes(&u)))
    }
}
