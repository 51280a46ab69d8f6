//! stdout, written as Unix tools write it. Results and summaries go through [`outln!`] and
//! [`out!`]: when stdout is a closed pipe (`pgvl inspect FILE | head`) printing stops quietly
//! and the command goes on to finish its files and exits 0; any other write error (stdout on a
//! full device) also stops the printing, is kept, and [`finish`] returns it once the command is
//! done, so that `main` reports it on one line with exit code 1 after every output file has been
//! written in full. stderr (errors, logs) is written through [`errln!`], which never fails.

use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once stdout refused a write: nothing more is printed.
static STOPPED: AtomicBool = AtomicBool::new(false);
/// The first write error other than a closed pipe.
static FAILED: Mutex<Option<std::io::Error>> = Mutex::new(None);

/// Takes note of a failed write to stdout.
fn failed(e: std::io::Error) {
    STOPPED.store(true, Ordering::Relaxed);
    if e.kind() != std::io::ErrorKind::BrokenPipe {
        let mut first = FAILED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        first.get_or_insert(e);
    }
}

/// Writes `args` to stdout unless an earlier write failed; never panics.
pub(crate) fn write(args: std::fmt::Arguments<'_>) {
    if STOPPED.load(Ordering::Relaxed) {
        return;
    }
    if let Err(e) = std::io::stdout().lock().write_fmt(args) {
        failed(e);
    }
}

/// Flushes stdout; the write error to report, if one other than a closed pipe happened.
pub(crate) fn finish() -> Option<std::io::Error> {
    if !STOPPED.load(Ordering::Relaxed)
        && let Err(e) = std::io::stdout().lock().flush()
    {
        failed(e);
    }
    FAILED.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take()
}

/// Writes `args` to stderr, ignoring a closed or full stderr.
pub(crate) fn write_err(args: std::fmt::Arguments<'_>) {
    let _ = std::io::stderr().lock().write_fmt(args);
}

/// `println!` that never panics: see the module.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::stdout::write(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that never panics: see the module.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::stdout::write(format_args!($($arg)*))
    };
}

/// `eprintln!` that never panics on a closed or full stderr.
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::stdout::write_err(format_args!("{}\n", format_args!($($arg)*)))
    };
}

pub(crate) use {errln, out, outln};
