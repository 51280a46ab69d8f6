//! Where commands write, and how: one output-path rule for every `--out`, a lock per output so a
//! second writer fails fast, and outputs that appear whole or not at all.
//!
//! The rule ([`OutPath::claim`]): `--out` must end in a name (not `.`, `..` or `/`) and must not
//! resolve (symbolic links followed) to the file-system root, the home folder, the working folder
//! or one of its ancestors, or an input of the command or one of its ancestors. An existing
//! non-empty folder is replaced only with `--force`, and only when it holds a `config.json` (every
//! folder a pgvl command writes does); an existing file only with `--force`. While the claim is
//! held, `.<name>.lock` beside the output is locked, so a second command writing the same output
//! stops with exit 2 instead of mixing its files with the first's; leftovers of killed runs
//! (`.<name>.partial-*` staging folders) are removed when the next claim is taken.

use std::fs::File;
use std::path::{Component, Path, PathBuf};

use crate::BadInput;
pub(crate) use pgvl_experiment::fs::{move_into_place, partial_dir, write_atomic};

/// What a command writes at its `--out`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum OutKind {
    /// A folder replaced as a whole (`generate`, `train`).
    Folder,
    /// A folder that a rerun continues (`reproduce`): never replaced, only added to.
    Experiment,
    /// One file (`eval`, `plan`, `problems`).
    File,
}

/// The file every output folder of pgvl holds; `--force` replaces only folders that have it.
const MARKER: &str = "config.json";

/// A claimed output path: checked against the rule and locked until dropped.
#[derive(Debug)]
pub(crate) struct OutPath {
    out: PathBuf,
    _lock: OutLock,
}

impl OutPath {
    /// Checks `out` (given by the flag `flag`, usually `--out`) against the output-path rule
    /// for a command that reads `inputs` (each with its flag), takes its lock, and removes
    /// stale staging folders. A folder's missing parent folders are created; a file's parent
    /// folder must exist.
    pub(crate) fn claim(
        flag: &str,
        out: &Path,
        kind: OutKind,
        inputs: &[(&str, &Path)],
        force: bool,
    ) -> Result<Self, BadInput> {
        check_rule(flag, out, kind, inputs, force)?;
        let parent = parent_of(out);
        if kind == OutKind::File {
            if !parent.is_dir() {
                return Err(BadInput(format!(
                    "{flag} {}: its folder {} does not exist",
                    out.display(),
                    parent.display()
                )));
            }
        } else {
            std::fs::create_dir_all(parent).map_err(|e| {
                BadInput(format!("{flag} {}: cannot create its parent folder ({e})", out.display()))
            })?;
        }
        let lock = OutLock::acquire(flag, out)?;
        // Under the lock no other command writes this output: any staging folder left is a
        // killed run's.
        remove_stale_staging(out);
        // Checked again under the lock: another command may have written it meanwhile.
        check_rule(flag, out, kind, inputs, force)?;
        Ok(Self { out: out.to_path_buf(), _lock: lock })
    }

    /// The output path as given.
    pub(crate) fn path(&self) -> &Path {
        &self.out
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
pub(crate) fn resolved(path: &Path) -> PathBuf {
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
) -> Result<(), BadInput> {
    let shown = out.display();
    let bad = |why: String| Err(BadInput(format!("{flag} {shown}: {why}")));
    if !matches!(out.components().next_back(), Some(Component::Normal(_))) {
        return bad("expected a path ending in a name (not `.`, `..` or `/`)".into());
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
    match kind {
        OutKind::File => {
            if meta.is_dir() {
                return bad("is a folder (expected a file path)".into());
            }
            if !force {
                return bad("already exists (pass --force to replace it)".into());
            }
        }
        OutKind::Folder | OutKind::Experiment => {
            if !meta.is_dir() {
                return bad("exists and is not a folder".into());
            }
            if is_empty_dir(out) {
                return Ok(());
            }
            let marked = out.join(MARKER).is_file();
            if kind == OutKind::Experiment {
                if !marked {
                    return bad(format!(
                        "is not empty and holds no {MARKER}: not an experiment folder of `pgvl reproduce`"
                    ));
                }
                return Ok(());
            }
            if !force {
                return bad("already exists and is not empty (pass --force to replace it)".into());
            }
            if !marked {
                return bad(format!(
                    "holds no {MARKER}, so it is not a pgvl output: --force replaces only folders pgvl wrote"
                ));
            }
        }
    }
    Ok(())
}

/// An exclusive lock on `.<name>.lock` beside an output, released (and the file removed) on drop.
#[derive(Debug)]
struct OutLock {
    path: PathBuf,
    _file: File,
}

impl OutLock {
    fn acquire(flag: &str, out: &Path) -> Result<Self, BadInput> {
        let path = parent_of(out).join(format!(".{}.lock", file_name(out)));
        let err = |why: String| BadInput(format!("{flag} {}: {why}", out.display()));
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

/// A staging folder for the output folder `out`; removed on drop unless committed.
pub(crate) struct Staging {
    out: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl Staging {
    /// Creates the staging folder of a claimed output folder.
    pub(crate) fn new(out: &OutPath) -> Result<Self, BadInput> {
        let out = out.path();
        let tmp = parent_of(out).join(format!(".{}.partial-{}", file_name(out), std::process::id()));
        if tmp.exists() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
        std::fs::create_dir(&tmp)
            .map_err(|e| BadInput(format!("--out {}: cannot write there ({e})", out.display())))?;
        Ok(Self { out: out.to_path_buf(), tmp, committed: false })
    }

    /// The folder to write into.
    pub(crate) fn path(&self) -> &Path {
        &self.tmp
    }

    /// Moves the staged outputs to `out`, replacing what was there.
    pub(crate) fn commit(mut self) -> std::io::Result<()> {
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
