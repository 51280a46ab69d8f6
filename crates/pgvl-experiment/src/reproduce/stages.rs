//! The stage cache of `pgvl reproduce`: each stage's fingerprint (of its config and its inputs'
//! fingerprints) in `stage.json`, reuse of a finished stage, and atomic stage folders.

use super::*;

/// What `stage.json` records.
#[derive(Debug, Serialize, Deserialize)]
struct StageRecord {
    fingerprint: String,
    seconds: f64,
}

/// FNV-1a of text, as hex: enough to notice a changed config.
pub(super) fn fingerprint(parts: &[&str]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.bytes().chain([0u8]) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// One stage's timing, for results.json.
#[derive(Debug, Clone, Serialize)]
pub struct StageTime {
    /// The stage (`generate`, `train pi_mp`, `eval pi_mp`, ...).
    pub name: String,
    /// The seconds it took (when it ran, in the run that ran it).
    pub seconds: f64,
    /// Whether this run reused it.
    pub reused: bool,
}

/// The seconds a finished stage took, if `out/stage.json` holds fingerprint `fp`.
pub(super) fn reused(out: &Path, fp: &str) -> Option<f64> {
    let text = std::fs::read_to_string(out.join("stage.json")).ok()?;
    let r = serde_json::from_str::<StageRecord>(&text).ok()?;
    (r.fingerprint == fp).then_some(r.seconds)
}

/// Runs `work` in a fresh `.out.partial` folder, records `fp` there and moves it into place as
/// `out`; returns the seconds it took.
pub(super) fn execute(out: &Path, fp: &str, work: impl FnOnce(&Path) -> Result<()>) -> Result<f64> {
    let t0 = Instant::now();
    let work_dir = crate::fs::partial_dir(out);
    if work_dir.exists() {
        std::fs::remove_dir_all(&work_dir).map_err(ExperimentError::io("removing", &work_dir))?;
    }
    std::fs::create_dir_all(&work_dir).map_err(ExperimentError::io("creating", &work_dir))?;
    work(&work_dir)?;
    let seconds = t0.elapsed().as_secs_f64();
    write_json(&work_dir.join("stage.json"), &StageRecord { fingerprint: fp.into(), seconds })?;
    crate::fs::move_into_place(&work_dir, out).map_err(ExperimentError::io("moving into place", out))?;
    Ok(seconds)
}
