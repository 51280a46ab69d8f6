//! Where pgvl writes, and how: one output-path rule for every command's `--out` and for the
//! Python package, a lock per output so a second writer fails fast, a marker that says which
//! kind of folder pgvl wrote, and outputs that appear whole or not at all.
//!
//! The rule ([`OutPath::claim`]): the path must end in a name (not `.`, `..` or `/`) and must
//! not resolve (symbolic links followed, a dangling link refused) to the file-system root, the
//! home folder, the working folder or one of its ancestors, or an input of the command or one
//! of its ancestors. Every folder pgvl writes holds a marker file, [`MARKER`] (`.pgvl`), naming
//! its [`FolderKind`]. An existing non-empty folder is
//! - replaced (`generate`, `merge`, `train`, `dagger`, `export`) only with `force`, and only when
//!   its marker names the same kind: a folder without a marker was not written by pgvl, and a
//!   folder of another kind (a checkpoint where a dataset is to go) is refused, naming what it is;
//! - continued (`reproduce`) only when its marker says it is an experiment; never replaced.
//!
//! An existing file is replaced only with `force`. While the claim is held, `.<name>.lock` beside
//! the output is locked (an advisory `flock`, released by the kernel when its process dies), so a
//! second writer of the same output stops instead of mixing its files with the first's; staging
//! folders (`.<name>.partial-<pid>`) left by a killed run are removed when the next claim is taken,
//! since under the lock no live process can be writing them.

use std::fs::File;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::ExperimentError;
use crate::fs::move_into_place;

/// The marker file every output folder of pgvl holds: `{"kind": "<kind>"}`.
pub const MARKER: &str = ".pgvl";

/// The kinds of folder pgvl writes, as their [`MARKER`] names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FolderKind {
    /// A dataset folder: `generate`, `merge`, `pgvl.generate`.
    Dataset,
    /// A checkpoint folder: `train`.
    Checkpoint,
    /// A DAgger run: `dagger`.
    Dagger,
    /// A LeRobot dataset: `export lerobot`.
    Lerobot,
    /// An experiment: `reproduce`, continued by a rerun, never replaced.
    Experiment,
}

impl FolderKind {
    /// What the folder is, for messages ("a dataset folder (of `pgvl generate`)").
    pub fn describe(self) -> &'static str {
        match self {
            Self::Dataset => "a dataset folder (of `pgvl generate` or `pgvl merge`)",
            Self::Checkpoint => "a checkpoint folder (of `pgvl train`)",
            Self::Dagger => "a DAgger run (of `pgvl dagger`)",
            Self::Lerobot => "a LeRobot dataset (of `pgvl export`)",
            Self::Experiment => "an experiment folder (of `pgvl reproduce`)",
        }
    }
}

/// What a command writes at its output path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutKind {
    /// A folder of this kind: replaced as a whole, or continued for [`FolderKind::Experiment`].
    Folder(FolderKind),
    /// One file (`eval`, `plan`, `problems`, `inspect --png`).
    File,
}

/// Writes the marker of a folder of kind `kind` into `dir`.
pub fn write_marker(dir: &Path, kind: FolderKind) -> Result<(), ExperimentError> {
    let text = serde_json::json!({ "kind": kind }).to_string() + "\n";
    let path = dir.join(MARKER);
    crate::fs::write_atomic(&path, text.as_bytes()).map_err(ExperimentError::io("writing", path))
}

/// The kind `dir`'s marker names; `None` when it has no readable marker.
pub fn marker_kind(dir: &Path) -> Option<FolderKind> {
    #[derive(Deserialize)]
    struct Marker {
        kind: FolderKind,
    }
    let text = std::fs::read_to_string(dir.join(MARKER)).ok()?;
    serde_json::from_str::<Marker>(&text).ok().map(|m| m.kind)
}

/// A claimed output path: checked against the rule and locked until dropped.
#[derive(Debug)]
pub struct OutPath {
    out: PathBuf,
    flag: String,
    kind: OutKind,
    _lock: OutLock,
}

/// An error about output path `out` given by `flag`.
fn out_error(flag: &str, out: &Path, why: impl Into<String>) -> ExperimentError {
    ExperimentError::Output { flag: flag.into(), path: out.to_path_buf(), why: why.into() }
}

impl OutPath {
    /// Checks `out` (given by the flag or argument `flag`, usually `--out`) against the rule for
    /// a command that reads `inputs` (each with its flag), takes its lock, and removes stale
    /// staging folders. A folder's missing parent folders are created; a file's parent folder
    /// must exist. Every refusal is bad input ([`ExperimentError::Output`]) naming `flag`.
    pub fn claim(
        flag: &str,
        out: &Path,
        kind: OutKind,
        inputs: &[(&str, &Path)],
        force: bool,
    ) -> Result<Self, ExperimentError> {
        check_rule(flag, out, kind, inputs, force)?;
        let parent = parent_of(out);
        if kind == OutKind::File {
            if !parent.is_dir() {
                return Err(out_error(flag, out, format!("its folder {} does not exist", parent.display())));
            }
        } else {
            std::fs::create_dir_all(parent)
                .map_err(|e| out_error(flag, out, format!("cannot create its parent folder ({e})")))?;
        }
        let lock = OutLock::acquire(flag, out)?;
        // Under the lock no other process writes this output: any staging folder left is a
        // killed run's.
        remove_stale_staging(out);
        // Checked again under the lock: another process may have written it meanwhile.
        check_rule(flag, out, kind, inputs, force)?;
        Ok(Self { out: out.to_path_buf(), flag: flag.into(), kind, _lock: lock })
    }

    /// The output path as given.
    pub fn path(&self) -> &Path {
        &self.out
    }

    /// The folder kind claimed; `None` for a file.
    pub fn folder_kind(&self) -> Option<FolderKind> {
        match self.kind {
            OutKind::Folder(k) => Some(k),
            OutKind::File => None,
        }
    }

    /// For an experiment folder: creates it if missing and writes its marker, so that a rerun
    /// may continue it. Other kinds are staged ([`Staging`]) and get their marker there.
    pub fn begin_experiment(&self) -> Result<(), ExperimentError> {
        std::fs::create_dir_all(&self.out)
            .map_err(|e| out_error(&self.flag, &self.out, format!("cannot create ({e})")))?;
        write_marker(&self.out, FolderKind::Experiment)
    }
}

fn parent_of(out: &Path) -> &Path {
    out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

fn file_name(out: &Path) -> String {
    out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

fn is_empty_dir(path: &Path) -> bool {
    std::fs::read_dir(path).map(|mut d| d.next().is_none()).unwrap_or(false)
}

/// `path` made absolute, `.` and `..` resolved, and symbolic links followed as far as it exists.
pub fn resolved(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out = std::fs::canonicalize(&out).unwrap_or(out);
                out.pop();
            }
            other => out.push(other),
        }
    }
    // Follow links in the longest existing prefix; the rest does not exist yet.
    let mut head = out.clone();
    let mut tail = Vec::new();
    loop {
        if let Ok(mut real) = std::fs::canonicalize(&head) {
            real.extend(tail.iter().rev());
            return real;
        }
        match head.file_name() {
            Some(n) => {
                tail.push(n.to_os_string());
                head.pop();
            }
            None => return out,
        }
    }
}

fn check_rule(
    flag: &str,
    out: &Path,
    kind: OutKind,
    inputs: &[(&str, &Path)],
    force: bool,
) -> Result<(), ExperimentError> {
    let bad = |why: String| Err(out_error(flag, out, why));
    if out.as_os_str().is_empty() {
        return bad("expected a path, got an empty one".into());
    }
    if !matches!(out.components().next_back(), Some(Component::Normal(_))) {
        return bad("expected a path ending in a name (not `.`, `..` or `/`)".into());
    }
    if let Ok(meta) = std::fs::symlink_metadata(out)
        && meta.file_type().is_symlink()
        && std::fs::metadata(out).is_err()
    {
        return bad(
            "is a symbolic link to nothing (a dangling link): expected a new path or a real one".into()
        );
    }
    let real = resolved(out);
    if real.parent().is_none() {
        return bad("is the file-system root".into());
    }
    if let Some(home) = std::env::var_os("HOME").filter(|h| !h.is_empty())
        && real == resolved(Path::new(&home))
    {
        return bad("is the home folder".into());
    }
    if let Ok(cwd) = std::env::current_dir()
        && resolved(&cwd).starts_with(&real)
    {
        return bad("is the working folder or one of its ancestors".into());
    }
    for (flag, input) in inputs {
        let input_real = resolved(input);
        if input_real == real {
            return bad(format!("is the same path as {flag} {}", input.display()));
        }
        if input_real.starts_with(&real) {
            return bad(format!("holds {flag} {}", input.display()));
        }
    }
    let Ok(meta) = std::fs::metadata(out) else { return Ok(()) };
    let folder = match kind {
        OutKind::File => {
            if meta.is_dir() {
                return bad("is a folder (expected a file path)".into());
            }
            if !force {
                return bad(format!("already exists{}", force_hint(flag)));
            }
            return Ok(());
        }
        OutKind::Folder(folder) => folder,
    };
    if !meta.is_dir() {
        return bad("exists and is not a folder".into());
    }
    if is_empty_dir(out) {
        return Ok(());
    }
    let found = marker_kind(out);
    match found {
        None => bad(format!(
            "is not empty and holds no {MARKER} marker, so pgvl did not write it: expected a new or \
             empty folder{}",
            if folder == FolderKind::Experiment {
                " or an experiment folder of `pgvl reproduce`"
            } else {
                ""
            }
        )),
        Some(k) if k != folder => bad(format!(
            "holds {} (its {MARKER} marker); expected {}: choose another path",
            k.describe(),
            if folder == FolderKind::Experiment {
                "a new folder or an experiment folder".to_string()
            } else {
                format!("a new folder or {}", folder.describe())
            }
        )),
        Some(_) if folder == FolderKind::Experiment => Ok(()),
        Some(_) if !force => bad(format!("already exists and is not empty{}", force_hint(flag))),
        Some(_) => Ok(()),
    }
}

/// How to replace an existing output: `--force` for a command-line flag; a program's argument
/// (`out` of `pgvl.generate`) takes a new or empty folder.
fn force_hint(flag: &str) -> &'static str {
    if flag.starts_with("--") {
        " (pass --force to replace it)"
    } else {
        ": expected a new path or an empty folder"
    }
}

/// An exclusive lock on `.<name>.lock` beside an output, released (and the file removed) on drop.
#[derive(Debug)]
struct OutLock {
    path: PathBuf,
    _file: File,
}

impl OutLock {
    fn acquire(flag: &str, out: &Path) -> Result<Self, ExperimentError> {
        let path = parent_of(out).join(format!(".{}.lock", file_name(out)));
        let err = |why: String| out_error(flag, out, why);
        loop {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .write(true)
                .open(&path)
                .map_err(|e| err(format!("cannot create the lock file {} ({e})", path.display())))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(err(format!(
                        "another pgvl command is writing it (its lock {} is held)",
                        path.display()
                    )));
                }
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(err(format!("cannot lock {} ({e})", path.display())));
                }
            }
            // The previous holder removes the file before unlocking it: a lock taken on a file
            // no longer at `path` guards nothing, so take the new one.
            if same_file(&file, &path) {
                return Ok(Self { path, _file: file });
            }
        }
    }
}

#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

impl Drop for OutLock {
    fn drop(&mut self) {
        // Removed while still locked; the file handle (and the lock) goes after.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Removes `.<name>.partial-*` folders beside `out`: staging folders of runs that were killed.
fn remove_stale_staging(out: &Path) {
    let prefix = format!(".{}.partial-", file_name(out));
    let Ok(entries) = std::fs::read_dir(parent_of(out)) else { return };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// A staging folder for a claimed output folder, holding the folder's marker from the start;
/// removed on drop unless committed.
#[derive(Debug)]
pub struct Staging {
    out: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl Staging {
    /// Creates the staging folder `.<name>.partial-<pid>` of a claimed output folder and writes
    /// the folder kind's marker into it.
    pub fn new(claim: &OutPath) -> Result<Self, ExperimentError> {
        let out = claim.path();
        let Some(kind) = claim.folder_kind() else {
            return Err(out_error(&claim.flag, out, "is claimed as a file, not a folder"));
        };
        let tmp = parent_of(out).join(format!(".{}.partial-{}", file_name(out), std::process::id()));
        if tmp.exists() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
        std::fs::create_dir(&tmp)
            .map_err(|e| out_error(&claim.flag, out, format!("cannot write there ({e})")))?;
        let staging = Self { out: out.to_path_buf(), tmp, committed: false };
        write_marker(&staging.tmp, kind)?;
        Ok(staging)
    }

    /// The folder to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Moves the staged outputs to the output path, replacing what was there.
    pub fn commit(mut self) -> std::io::Result<()> {
        move_into_place(&self.tmp, &self.out)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn claim(out: &Path, kind: OutKind, force: bool) -> Result<OutPath, ExperimentError> {
        OutPath::claim("--out", out, kind, &[], force)
    }

    #[test]
    fn a_folder_is_replaced_only_when_its_marker_names_the_same_kind() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("ds");
        let data = OutKind::Folder(FolderKind::Dataset);
        {
            let c = claim(&out, data, false).unwrap();
            let s = Staging::new(&c).unwrap();
            std::fs::write(s.path().join("plan.safetensors"), b"x").unwrap();
            s.commit().unwrap();
        }
        assert_eq!(marker_kind(&out), Some(FolderKind::Dataset));
        let e = claim(&out, data, false).unwrap_err().to_string();
        assert!(e.contains("pass --force"), "{e}");
        assert!(claim(&out, data, true).is_ok());
        for other in [FolderKind::Checkpoint, FolderKind::Experiment, FolderKind::Dagger] {
            let e = claim(&out, OutKind::Folder(other), true).unwrap_err();
            assert!(e.is_bad_input());
            assert!(e.to_string().contains("holds a dataset folder"), "{e}");
        }
    }

    #[test]
    fn a_folder_without_a_marker_is_never_taken_even_with_a_config_json() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("mine");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("config.json"), b"{}").unwrap();
        std::fs::write(out.join("thesis.tex"), b"years of work").unwrap();
        for kind in [FolderKind::Dataset, FolderKind::Experiment, FolderKind::Checkpoint] {
            let e = claim(&out, OutKind::Folder(kind), true).unwrap_err().to_string();
            assert!(e.contains("pgvl did not write it"), "{e}");
        }
        assert_eq!(std::fs::read(out.join("thesis.tex")).unwrap(), b"years of work");
    }

    #[test]
    fn stale_staging_goes_and_a_dangling_link_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("ds");
        let stale = dir.path().join(".ds.partial-999999999");
        std::fs::create_dir(&stale).unwrap();
        drop(claim(&out, OutKind::Folder(FolderKind::Dataset), false).unwrap());
        assert!(!stale.exists());
        #[cfg(unix)]
        {
            let link = dir.path().join("link");
            std::os::unix::fs::symlink(dir.path().join("nowhere"), &link).unwrap();
            let e = claim(&link, OutKind::File, true).unwrap_err().to_string();
            assert!(e.contains("dangling"), "{e}");
        }
    }
}
