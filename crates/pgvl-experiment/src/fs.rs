//! Crash-safe file and folder writes: a reader sees the old file or the new one, never a part.

use std::path::{Path, PathBuf};

fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes `bytes` to `path` through a temporary file beside it and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_file_name(format!(".{}.tmp-{}", file_name(path), std::process::id()));
    std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path)).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// The stable work folder of a resumable output `out`: `.<name>.partial` beside it.
pub fn partial_dir(out: &Path) -> PathBuf {
    out.with_file_name(format!(".{}.partial", file_name(out)))
}

/// Moves the finished folder `work` to `out`, replacing whatever was there: the old folder is
/// renamed aside first and removed last, so a kill at any moment leaves `out` either old or new
/// (the aside folder, `.<name>.partial-<pid>.old`, is left for the next run to remove).
pub fn move_into_place(work: &Path, out: &Path) -> std::io::Result<()> {
    if out.exists() {
        let aside = parent_of(out).join(format!(".{}.partial-{}.old", file_name(out), std::process::id()));
        if aside.exists() {
            std::fs::remove_dir_all(&aside)?;
        }
        std::fs::rename(out, &aside)?;
        std::fs::rename(work, out)?;
        std::fs::remove_dir_all(&aside)
    } else {
        std::fs::rename(work, out)
    }
}

/// Writes `v` as pretty JSON and a newline to `path` through [`write_atomic`].
pub fn write_json(path: &Path, v: &impl serde::Serialize) -> crate::Result<()> {
    let name = file_name(path);
    let text = serde_json::to_string_pretty(v).map_err(crate::ExperimentError::json(name))? + "\n";
    write_atomic(path, text.as_bytes()).map_err(crate::ExperimentError::io("writing", path))
}
