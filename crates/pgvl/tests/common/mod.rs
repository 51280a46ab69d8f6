//! Helpers shared by the CLI's integration tests.
#![allow(dead_code, unreachable_pub)]

use std::path::Path;
use std::process::{Command, Output};

/// Split sizes small enough for tests.
pub const SMALL: [&str; 8] = [
    "--set",
    "splits.plan.episodes=60",
    "--set",
    "splits.demo.episodes=40",
    "--set",
    "splits.auto.images=30",
    "--set",
    "splits.test.episodes=20",
];

/// Runs the `pgvl` binary with `args`.
pub fn pgvl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pgvl")).args(args).output().expect("run pgvl")
}

/// Runs `pgvl generate grid --out out` with the small sizes and `extra` arguments; asserts success.
pub fn generate_small(out: &Path, extra: &[&str]) {
    let mut args = vec!["generate", "grid", "--out", out.to_str().unwrap()];
    args.extend_from_slice(&SMALL);
    args.extend_from_slice(extra);
    let o = pgvl(&args);
    assert!(o.status.success(), "pgvl {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
}

/// stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every file in `dir`, sorted, with its bytes.
pub fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect();
    v.sort();
    v
}
