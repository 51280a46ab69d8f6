//! Outputs that appear whole or not at all: a run writes into a hidden staging folder beside
//! `--out` and renames it into place only when everything succeeded.

use std::path::{Path, PathBuf};

use crate::BadInput;

/// A staging folder for the output folder `out`; removed on drop unless committed.
pub(crate) struct Staging {
    out: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

fn is_empty_dir(path: &Path) -> bool {
    std::fs::read_dir(path).map(|mut d| d.next().is_none()).unwrap_or(false)
}

impl Staging {
    /// Checks that `out` may be written (absent, empty, or `force`) and creates the staging folder.
    pub(crate) fn new(out: &Path, force: bool) -> Result<Self, BadInput> {
        let shown = out.display();
        if out.exists() {
            if !out.is_dir() {
                return Err(BadInput(format!("--out {shown}: exists and is not a folder")));
            }
            if !force && !is_empty_dir(out) {
                return Err(BadInput(format!(
                    "--out {shown}: already exists and is not empty (pass --force to replace it)"
                )));
            }
        }
        let name = out
            .file_name()
            .ok_or_else(|| BadInput(format!("--out {shown}: expected a folder path with a final name")))?;
        let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent)
            .map_err(|e| BadInput(format!("--out {shown}: cannot create its parent folder ({e})")))?;
        let tmp = parent.join(format!(".{}.partial-{}", name.to_string_lossy(), std::process::id()));
        if tmp.exists() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
        std::fs::create_dir(&tmp)
            .map_err(|e| BadInput(format!("--out {shown}: cannot write there ({e})")))?;
        Ok(Self { out: out.to_path_buf(), tmp, committed: false })
    }

    /// The folder to write into.
    pub(crate) fn path(&self) -> &Path {
        &self.tmp
    }

    /// Moves the staged outputs to `out`, replacing what was there.
    pub(crate) fn commit(mut self) -> std::io::Result<()> {
        if self.out.exists() && !is_empty_dir(&self.out) {
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.out, &old)?;
            std::fs::rename(&self.tmp, &self.out)?;
            std::fs::remove_dir_all(&old)?;
        } else {
            if self.out.exists() {
                std::fs::remove_dir(&self.out)?;
            }
            std::fs::rename(&self.tmp, &self.out)?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Refuses to go on when the output file `out` (a `--out` flag) exists and `force` is off.
pub(crate) fn refuse_existing_file(out: &Path, force: bool) -> Result<(), BadInput> {
    if out.exists() && !force {
        return Err(BadInput(format!(
            "--out {}: already exists (pass --force to replace it)",
            out.display()
        )));
    }
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path)).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// The stable work folder of a resumable output `out`: `.<name>.partial` beside it.
pub(crate) fn partial_dir(out: &Path) -> PathBuf {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!(".{name}.partial"))
}

/// Moves the finished folder `work` to `out`, replacing whatever was there.
pub(crate) fn move_into_place(work: &Path, out: &Path) -> std::io::Result<()> {
    if out.exists() {
        std::fs::remove_dir_all(out)?;
    }
    std::fs::rename(work, out)
}
