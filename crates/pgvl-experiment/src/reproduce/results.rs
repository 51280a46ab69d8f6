//! What a `reproduce` folder holds: the kind of run (`config.json`), `results.json`'s types and
//! where each method's checkpoint lies.

use super::*;

/// The kind of run a `reproduce` folder holds, read off its `config.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Mode {
    /// [`run`]: one seed.
    Single,
    /// [`run_seeds`].
    Seeds,
    /// [`run_demos`].
    Demos,
}

/// Refuses `dir` when its `config.json` is that of another kind of run than `mode`, whose
/// summary files the new run would replace; a rerun of the same kind continues it.
pub(super) fn check_mode(dir: &Path, mode: Mode) -> Result<()> {
    let path = dir.join("config.json");
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(()) };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else { return Ok(()) };
    let found = if v.get("demos").is_some() {
        Mode::Demos
    } else if v.get("seeds").is_some() {
        Mode::Seeds
    } else {
        Mode::Single
    };
    let what = |m: Mode| match m {
        Mode::Single => "a single-seed run",
        Mode::Seeds => "a --seeds run",
        Mode::Demos => "a --demos study",
    };
    if found != mode {
        return Err(ExperimentError::input(format!(
            "--out {}: holds {} (its config.json); {} needs a folder of its own",
            dir.display(),
            what(found),
            what(mode)
        )));
    }
    Ok(())
}

/// Serialises a config for a fingerprint.
pub(super) fn json(v: &impl Serialize) -> String {
    serde_json::to_string(v).expect("configs serialise")
}

/// What `pgvl reproduce` found: `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// The world's name.
    pub world: &'static str,
    /// The size preset.
    pub scale: Scale,
    /// Each method's summary, `exact` and `horizon` rollouts.
    pub methods: Vec<MethodSummary>,
    /// Each stage's time, and whether it was reused from an earlier run.
    pub stages: Vec<StageTime>,
    /// The DAgger methods' rounds, by method (none without DAgger).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dagger: Vec<DaggerMethod>,
    /// The process's peak resident memory when the results were written, in bytes
    /// ([`pgvl_data::peak_memory`]; absent where the system does not report it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_memory_bytes: Option<u64>,
}

/// One DAgger method's rounds in `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DaggerMethod {
    /// The method (`e2e_y_dagger`, `image_bc_dagger`).
    pub name: String,
    /// Round 0 (the method trained on the demonstrations) to the last.
    pub rounds: Vec<crate::dagger::DaggerRound>,
}

/// The folder of method `name`'s checkpoint.
pub fn checkpoint_dir(dir: &Path, name: &str) -> PathBuf {
    dir.join("checkpoints").join(name)
}

/// `metric` of one run's method, by its key in the `--seeds` and `--demos` summaries
/// (percentages for rates and accuracies, centimetres for the hand's error).
pub(super) fn metric(m: &MethodSummary, metric: &str) -> Option<f64> {
    Some(match metric {
        "success_pct" => m.success_rate * 100.0,
        "accuracy_pct" => m.policy_accuracy_avg? * 100.0,
        "accuracy_worst_pct" => m.policy_accuracy_worst? * 100.0,
        "goal_deviation_avg" => m.goal_deviation_avg,
        "goal_deviation_worst" => m.goal_deviation_worst,
        "trajectory_error_avg" => m.trajectory_error_avg,
        "policy_error_avg" => m.policy_error_avg,
        "collision_pct" => m.collision_rate * 100.0,
        "clean_success_pct" => m.clean_success_rate? * 100.0,
        "hand_error_avg_cm" => m.hand_error_avg? * 100.0,
        "hand_error_worst_cm" => m.hand_error_worst? * 100.0,
        "path_ratio" => m.path_ratio_avg?,
        "steps_to_goal" => m.steps_to_goal_avg?,
        _ => return None,
    })
}
