//! Datasets and planning from Python: `generate`, `load`, `plan`, `problems`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use pgvl_data::SafetensorsFile;
use pgvl_experiment::WorldConfig;
use pgvl_experiment::fs::write_atomic;
use pgvl_experiment::out::{FolderKind, OutKind, OutPath, Staging};
use pgvl_learn::{EpisodeSet, ImageSet};
use pgvl_plan::RrtConnectConfig;
use pgvl_plan::arm::{
    ArmProblem, CheckerKind, Outcome, ProblemSet, ProblemSetConfig, random_problems, solve_best_of,
};
use pgvl_world::{PlanarArm, derive_seed};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyDict};
use rayon::prelude::*;

use crate::{guarded, keywords, py_err};

/// Generates the world's datasets into the folder `out` (new or empty) from the defaults of
/// `pgvl generate <world>` and the keywords (JSON text, keys as for the environments, plus
/// `seed`, `splits`, `stay_steps`). `out` is claimed by the command line's rule
/// (`pgvl_experiment::out`: never the working folder, an ancestor of it or a folder pgvl did not
/// write; a lock against a second writer; a killed run's staging folder removed); the split
/// files, `config.json` and the marker are written into a staging folder beside `out`, renamed
/// into place at the end. Returns the report as JSON text.
#[pyfunction]
pub(crate) fn generate(py: Python<'_>, world: &str, out: PathBuf, keywords_json: &str) -> PyResult<String> {
    guarded(|| {
        let origin = format!("pgvl.generate(\"{world}\"): ");
        let table = keywords(keywords_json, &origin)?;
        py.detach(|| {
            guarded(|| {
                let plugin = pgvl_experiment::plugin(world).map_err(py_err)?;
                generate_into(&*plugin.resolve_keywords(table, &origin).map_err(py_err)?, &out)
            })
        })
    })
}

fn generate_into(cfg: &dyn WorldConfig, out: &Path) -> PyResult<String> {
    // Refused here, as `pgvl generate` without `--force` refuses: a non-empty folder.
    let claim =
        OutPath::claim("out", out, OutKind::Folder(FolderKind::Dataset), &[], false).map_err(py_err)?;
    let staging = Staging::new(&claim).map_err(py_err)?;
    let io = |what: &str, e: std::io::Error| PyRuntimeError::new_err(format!("{what}: {e}"));
    let report = cfg.generate_shard(staging.path(), pgvl_data::Shard::WHOLE, &()).map_err(py_err)?;
    let json = cfg.to_json(true).map_err(py_err)?;
    write_atomic(&staging.path().join("config.json"), json.as_bytes()).map_err(|e| io("config.json", e))?;
    staging.commit().map_err(|e| io(&out.display().to_string(), e))?;
    serde_json::to_string(&report).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// One tensor of a file: name, numpy dtype, shape, bytes.
type Tensor<'py> = (String, String, Vec<usize>, Bound<'py, PyByteArray>);

/// The Python exception for an error of the learning layer's dataset readers.
fn learn_err(e: pgvl_learn::LearnError) -> PyErr {
    if e.is_bad_input() {
        PyValueError::new_err(e.to_string())
    } else {
        PyRuntimeError::new_err(e.to_string())
    }
}

/// Reads a safetensors file (a dataset split or a checkpoint's weights) with pgvl's validating
/// readers: `(metadata, tensors)`, each tensor `(name, dtype, shape, bytearray)` in the file's
/// order, the dtype as numpy spells it (`float32`, `uint8`, `int64`). A file whose metadata names
/// an episode split (`split` = `plan`, `demo` or `test`) is checked as the command line's stages
/// read it (`pgvl_learn::EpisodeSet::load`: finite states and actions, episode offsets rising
/// from 0 to the step count, columns and images that fit the world of its metadata, not one
/// shard of a sharded generation), the `auto` split as `pgvl_learn::ImageSet::load`; any other
/// file (a checkpoint's weights) by the safetensors reader alone. A bad file raises `ValueError`
/// naming it.
#[pyfunction]
pub(crate) fn load<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Bound<'py, PyDict>, Vec<Tensor<'py>>)> {
    guarded(|| {
        let file = py.detach(|| {
            guarded(|| {
                let file = SafetensorsFile::open(&path).map_err(|e| learn_err(e.into()))?;
                match file.metadata().get("split").map(String::as_str) {
                    Some("plan" | "demo" | "test") => {
                        EpisodeSet::from_file(&file, false).map_err(learn_err)?;
                    }
                    Some("auto") => {
                        ImageSet::from_file(&file).map_err(learn_err)?;
                    }
                    _ => {}
                }
                Ok(file)
            })
        })?;
        let meta = PyDict::new(py);
        for (k, v) in file.metadata() {
            meta.set_item(k, v)?;
        }
        let tensors = file
            .tensors()
            .iter()
            .map(|t| {
                let dtype = match t.dtype.as_str() {
                    "F32" => "float32",
                    "F64" => "float64",
                    "U8" => "uint8",
                    "I64" => "int64",
                    "I32" => "int32",
                    other => other,
                };
                (t.name.clone(), dtype.to_string(), t.shape.clone(), PyByteArray::new(py, file.raw(t)))
            })
            .collect();
        Ok((meta, tensors))
    })
}

/// Plans every problem of `set_json` (the problem-file format of `pgvl plan`: `robot`,
/// `motion_resolution`, `problems`; a missing `robot` is the reacher's three-link arm) with
/// RRT-Connect, in parallel; problem `id` plans from its own stream of `seed`. Returns one
/// outcome per problem as JSON text (`id`, `solved`, `time_ms`, `path`, `path_length`, `error`).
#[pyfunction]
#[pyo3(signature = (set_json, seed = 0, shortcut = true, runs = 1, time_limit = 5.0))]
pub(crate) fn plan(
    py: Python<'_>,
    set_json: &str,
    seed: u64,
    shortcut: bool,
    runs: usize,
    time_limit: f64,
) -> PyResult<String> {
    guarded(|| plan_set(py, set_json, (seed, shortcut, runs), time_limit))
}

/// [`plan`]'s work: `how` is `(seed, shortcut, runs)`.
fn plan_set(py: Python<'_>, set_json: &str, how: (u64, bool, usize), time_limit: f64) -> PyResult<String> {
    let (seed, shortcut, runs) = how;
    let bad = |m: String| PyValueError::new_err(format!("pgvl.plan: {m}"));
    let mut value: serde_json::Value = serde_json::from_str(set_json).map_err(|e| bad(e.to_string()))?;
    if let Some(obj) = value.as_object_mut()
        && !obj.contains_key("robot")
    {
        let arm = serde_json::to_value(PlanarArm::three_link()).map_err(|e| bad(e.to_string()))?;
        obj.insert("robot".into(), arm);
    }
    let set: ProblemSet<serde_json::Value> = serde_json::from_value(value).map_err(|e| {
        bad(format!("{e} (expected {{\"robot\", \"motion_resolution\", \"problems\": [{{\"id\", \"obstacles\", \"start\", \"goal\"}}]}})"))
    })?;
    set.validate().map_err(bad)?;
    if runs == 0 {
        return Err(bad("runs = 0: expected at least 1".into()));
    }
    if !(time_limit.is_finite() && time_limit > 0.0 && time_limit <= 86_400.0) {
        return Err(bad(format!("time_limit = {time_limit}: expected seconds > 0 and at most 86400")));
    }
    let cfg = RrtConnectConfig {
        resolution: set.motion_resolution,
        max_time: Duration::from_secs_f64(time_limit),
        ..RrtConnectConfig::default()
    };
    let outcomes: Vec<Outcome> = py.detach(|| {
        guarded(|| {
            Ok(set
                .problems
                .par_iter()
                .enumerate()
                .map(|(i, raw)| match serde_json::from_value::<ArmProblem>(raw.clone()) {
                    Ok(p) => solve_best_of(
                        &set.robot,
                        &p,
                        &cfg,
                        shortcut,
                        derive_seed(seed, p.id),
                        CheckerKind::Certified,
                        runs,
                    ),
                    Err(e) => Outcome::unsolved(
                        raw.get("id").and_then(serde_json::Value::as_u64).unwrap_or(i as u64),
                        0.0,
                        Some(format!("problems[{i}]: {e}")),
                    ),
                })
                .collect())
        })
    })?;
    serde_json::to_string(&outcomes).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// A random problem set for the reacher's arm (`pgvl problems`): keywords `count`, `obstacles`,
/// `radius`, `distance`, `motion_resolution`, `seed` as JSON text; returns the set as JSON text.
#[pyfunction]
pub(crate) fn problems(keywords_json: &str) -> PyResult<String> {
    guarded(|| random_set(keywords_json))
}

fn random_set(keywords_json: &str) -> PyResult<String> {
    let origin = "pgvl.problems: ";
    let table = keywords(keywords_json, origin)?;
    let cfg: ProblemSetConfig =
        pgvl_experiment::config::resolve_table(ProblemSetConfig::default(), table, origin).map_err(py_err)?;
    cfg.validate().map_err(|e| PyValueError::new_err(format!("{origin}{e}")))?;
    if cfg.count > pgvl_plan::arm::MAX_PROBLEMS {
        return Err(PyValueError::new_err(format!(
            "{origin}count = {}: expected at most {}",
            cfg.count,
            pgvl_plan::arm::MAX_PROBLEMS
        )));
    }
    let set = random_problems(&PlanarArm::three_link(), &cfg)
        .map_err(|e| PyValueError::new_err(format!("{origin}{e}")))?;
    serde_json::to_string(&set).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}
