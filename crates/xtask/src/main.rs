//! Workspace chores, run through cargo aliases defined in `.cargo/config.toml`.
//!
//! `cargo setup-mujoco` puts MuJoCo 3.17.0's shared library into `<workspace>/.mujoco/`, where
//! the `mujoco` feature of `pgvl-mujoco` links it from. The library comes out of PyPI's
//! `mujoco==3.17.0` wheel (a zip file), fetched with `python3 -m pip download` and checked against
//! a pinned sha256; Python is needed for the download only, not at run time.
//!
//! `cargo import-cycles` lists the import circles between the top-level modules of every crate
//! (`cycles.rs`; a test keeps the workspace free of them).

use std::ffi::OsStr;
use std::fmt;
use std::fs;
use std::io::{self, Read};
use std::os::unix::fs::{PermissionsExt, symlink};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use sha2::{Digest, Sha256};

mod cycles;

/// The MuJoCo release that mujoco-rs `=7.0.0+mj-3.17.0` checks for at run time.
const MUJOCO_VERSION: &str = "3.17.0";
/// The wheel pip downloads (cp311, manylinux 2.27/2.28, x86_64) and its pinned sha256.
const WHEEL_NAME: &str = "mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl";
const WHEEL_SHA256: &str = "d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874";
/// The library inside the wheel, and the sha256 of its bytes once extracted.
const LIB_MEMBER: &str = "mujoco/libmujoco.so.3.17.0";
const LIB_NAME: &str = "libmujoco.so.3.17.0";
const LIB_SHA256: &str = "23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad";
/// The unversioned name mujoco-rs's build script looks for (a symlink to [`LIB_NAME`]).
const LINK_NAME: &str = "libmujoco.so";

/// Why a chore failed: printed as one line.
#[derive(Debug)]
enum Error {
    Usage(String),
    Cycles(String),
    Io { what: String, path: PathBuf, source: io::Error },
    PipMissing(String),
    PipFailed { status: String, stderr: String },
    WheelMissing(PathBuf),
    Checksum { path: PathBuf, expected: &'static str, got: String },
    Extract { wheel: PathBuf, member: &'static str, stderr: String },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Usage(got) => write!(f, "unknown task {got:?}; expected `setup-mujoco` or `cycles`"),
            Error::Cycles(list) => write!(f, "import circles: {list}"),
            Error::Io { what, path, source } => write!(f, "{what} {}: {source}", path.display()),
            Error::PipMissing(why) => write!(
                f,
                "`python3 -m pip` is needed to download the mujoco=={MUJOCO_VERSION} wheel from PyPI \
                 and did not run ({why}); install Python 3 with pip"
            ),
            Error::PipFailed { status, stderr } => {
                write!(f, "`pip download mujoco=={MUJOCO_VERSION}` failed ({status}): {}", last_line(stderr))
            }
            Error::WheelMissing(dir) => {
                write!(f, "pip reported success but {} holds no {WHEEL_NAME}", dir.display())
            }
            Error::Checksum { path, expected, got } => {
                write!(f, "checksum mismatch for {}: expected sha256 {expected}, got {got}", path.display())
            }
            Error::Extract { wheel, member, stderr } => {
                write!(f, "could not extract {member} from {}: {}", wheel.display(), last_line(stderr))
            }
        }
    }
}

fn last_line(text: &str) -> &str {
    text.lines().rev().map(str::trim).find(|l| !l.is_empty()).unwrap_or("no output")
}

fn io_err(what: &str, path: &Path) -> impl FnOnce(io::Error) -> Error {
    let (what, path) = (what.to_owned(), path.to_owned());
    move |source| Error::Io { what, path, source }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.as_slice() {
        [task] if task == "setup-mujoco" => setup_mujoco(),
        [task] if task == "cycles" => import_cycles(),
        _ => Err(Error::Usage(args.join(" ").chars().take(200).collect())),
    };
    match result {
        Ok(summary) => {
            println!("{summary}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The import circles of every crate, one line each; an error if there is one.
fn import_cycles() -> Result<String, Error> {
    let crates = workspace_root().join("crates");
    let found = cycles::find(&crates).map_err(io_err("cannot read", &crates))?;
    if found.is_empty() {
        return Ok("no import circles between the top-level modules of any crate".into());
    }
    let lines: Vec<String> = found.iter().map(|(c, m)| format!("{c}: {}", m.join(" -> "))).collect();
    Err(Error::Cycles(lines.join("; ")))
}

/// The workspace root: two levels above this crate's manifest.
fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().and_then(Path::parent).unwrap_or(manifest).to_path_buf()
}

fn sha256_file(path: &Path) -> Result<String, Error> {
    let mut file = fs::File::open(path).map_err(io_err("cannot open", path))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf).map_err(io_err("cannot read", path))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hasher.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn verify(path: &Path, expected: &'static str) -> Result<(), Error> {
    let got = sha256_file(path)?;
    if got == expected { Ok(()) } else { Err(Error::Checksum { path: path.to_owned(), expected, got }) }
}

/// Points `dir/libmujoco.so` at the versioned library (relative link), replacing what was there.
fn ensure_link(dir: &Path) -> Result<(), Error> {
    let link = dir.join(LINK_NAME);
    if fs::read_link(&link).is_ok_and(|target| target == Path::new(LIB_NAME)) {
        return Ok(());
    }
    if fs::symlink_metadata(&link).is_ok() {
        fs::remove_file(&link).map_err(io_err("cannot replace", &link))?;
    }
    symlink(LIB_NAME, &link).map_err(io_err("cannot create the symlink", &link))
}

fn setup_mujoco() -> Result<String, Error> {
    let start = Instant::now();
    let dir = workspace_root().join(".mujoco");
    let lib = dir.join(LIB_NAME);
    let mut note = "";
    if lib.is_file() {
        match verify(&lib, LIB_SHA256) {
            Ok(()) => {
                ensure_link(&dir)?;
                return Ok(format!(
                    "MuJoCo {MUJOCO_VERSION} already set up: {} (sha256 verified)",
                    lib.display()
                ));
            }
            Err(Error::Checksum { .. }) => note = " (replaced a library whose checksum did not match)",
            Err(e) => return Err(e),
        }
    }
    fs::create_dir_all(&dir).map_err(io_err("cannot create", &dir))?;
    let tmp = std::env::temp_dir().join(format!("pgvl-setup-mujoco-{}", std::process::id()));
    let result = install(&tmp, &dir);
    let _ = fs::remove_dir_all(&tmp);
    result?;
    Ok(format!(
        "MuJoCo {MUJOCO_VERSION} set up in {:.1} s: {} -> {LIB_NAME} (from PyPI's {WHEEL_NAME}, \
         sha256 verified){note}",
        start.elapsed().as_secs_f64(),
        dir.join(LINK_NAME).display()
    ))
}

fn python() -> Command {
    let mut cmd = Command::new("python3");
    cmd.stdin(Stdio::null());
    cmd
}

/// Downloads the wheel into `tmp`, checks it, and installs the library into `dir`.
fn install(tmp: &Path, dir: &Path) -> Result<(), Error> {
    let pip = python().args(["-m", "pip", "--version"]).output();
    match pip {
        Ok(out) if out.status.success() => {}
        Ok(out) => return Err(Error::PipMissing(last_line(&String::from_utf8_lossy(&out.stderr)).into())),
        Err(e) => return Err(Error::PipMissing(format!("python3: {e}"))),
    }
    fs::create_dir_all(tmp).map_err(io_err("cannot create", tmp))?;
    let spec = format!("mujoco=={MUJOCO_VERSION}");
    let out = python()
        .args(["-m", "pip", "download", "--no-deps", "--only-binary=:all:", "--python-version", "3.11"])
        .args(["--platform", "manylinux_2_28_x86_64", "--quiet", "-d"])
        .arg(tmp)
        .arg(&spec)
        .output()
        .map_err(|e| Error::PipMissing(format!("python3: {e}")))?;
    if !out.status.success() {
        return Err(Error::PipFailed {
            status: out.status.to_string(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    let wheel = tmp.join(WHEEL_NAME);
    if !wheel.is_file() {
        return Err(Error::WheelMissing(tmp.to_owned()));
    }
    verify(&wheel, WHEEL_SHA256)?;

    // A wheel is a zip file: Python's zipfile reads one member out of it.
    let partial = dir.join(format!("{LIB_NAME}.partial"));
    let out = python()
        .args(["-c", "import sys, zipfile; open(sys.argv[3], 'wb').write(zipfile.ZipFile(sys.argv[1]).read(sys.argv[2]))"])
        .args([wheel.as_os_str(), OsStr::new(LIB_MEMBER), partial.as_os_str()])
        .output()
        .map_err(|e| Error::PipMissing(format!("python3: {e}")))?;
    if !out.status.success() {
        let _ = fs::remove_file(&partial);
        return Err(Error::Extract {
            wheel,
            member: LIB_MEMBER,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    if let Err(e) = verify(&partial, LIB_SHA256) {
        let _ = fs::remove_file(&partial);
        return Err(e);
    }
    fs::set_permissions(&partial, fs::Permissions::from_mode(0o755))
        .map_err(io_err("cannot set permissions of", &partial))?;
    let lib = dir.join(LIB_NAME);
    fs::rename(&partial, &lib).map_err(io_err("cannot move the library to", &lib))?;
    ensure_link(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checksum_mismatch_names_the_file_and_both_hashes() {
        let path = std::env::temp_dir().join(format!("xtask-sha-{}", std::process::id()));
        fs::write(&path, b"abc").unwrap();
        let got = sha256_file(&path).unwrap();
        assert_eq!(got, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        let message = verify(&path, LIB_SHA256).unwrap_err().to_string();
        fs::remove_file(&path).unwrap();
        assert!(message.contains(LIB_SHA256) && message.contains(&got), "{message}");
        assert!(message.contains(&path.display().to_string()), "{message}");
        assert!(workspace_root().join("Cargo.toml").is_file());
    }
}
