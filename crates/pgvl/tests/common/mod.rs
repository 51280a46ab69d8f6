//! Helpers shared by the CLI's integration tests.
#![allow(dead_code, unreachable_pub)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use pgvl_data::{SafetensorsFile, TensorRef, write_safetensors};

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

/// A grid experiment small enough for tests: `--set` pairs over `--scale quick`.
pub const TINY: [&str; 18] = [
    "--set",
    "data.splits.plan.episodes=200",
    "--set",
    "data.splits.demo.episodes=40",
    "--set",
    "data.splits.auto.images=200",
    "--set",
    "data.splits.test.episodes=6",
    "--set",
    "policy.fit.epochs=2",
    "--set",
    "autoencoder.fit.epochs=1",
    "--set",
    "visuomotor.latent.epochs=1",
    "--set",
    "visuomotor.e2e.epochs=1",
    "--set",
    "baseline.fit.epochs=1",
];

/// Runs `pgvl reproduce grid --scale quick` with [`TINY`] and `extra` into `out`; asserts success.
pub fn reproduce_tiny(out: &Path, extra: &[&str]) {
    let mut args = vec!["reproduce", "grid", "--scale", "quick", "--out", out.to_str().unwrap()];
    args.extend_from_slice(&TINY);
    args.extend_from_slice(extra);
    let o = pgvl(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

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

/// Asserts exit code 2 and one line of stderr holding every one of `needles`.
pub fn assert_bad(args: &[&str], needles: &[&str]) {
    assert_bad_at(args, needles, None);
}

/// As [`assert_bad`], and that `out` (where given) was not created.
pub fn assert_bad_at(args: &[&str], needles: &[&str], out: Option<&Path>) {
    let o = pgvl(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "pgvl {args:?}: expected exit 2, stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected, got: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr of {args:?} should mention `{n}`: {err}");
    }
    if let Some(out) = out {
        assert!(!out.exists(), "{} must not exist after a failed run", out.display());
    }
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

/// One tensor of a safetensors file, owned.
pub enum Data {
    /// f32 values.
    F32(Vec<f32>),
    /// i64 values.
    I64(Vec<i64>),
    /// Bytes.
    U8(Vec<u8>),
}

/// A safetensors file in memory, to alter and write back: tensors by name (with shapes) and
/// metadata.
pub struct Tensors {
    /// Tensors by name.
    pub tensors: BTreeMap<String, (Vec<usize>, Data)>,
    /// The `__metadata__` map.
    pub meta: BTreeMap<String, String>,
}

impl Tensors {
    /// Reads every tensor of `path`.
    pub fn read(path: &Path) -> Self {
        let f = SafetensorsFile::open(path).unwrap();
        let mut tensors = BTreeMap::new();
        for info in f.tensors() {
            let (shape, data) = match info.dtype.as_str() {
                "F32" => f.f32(&info.name).map(|(s, v)| (s, Data::F32(v))).unwrap(),
                "I64" => f.i64(&info.name).map(|(s, v)| (s, Data::I64(v))).unwrap(),
                _ => f.u8(&info.name).map(|(s, v)| (s, Data::U8(v.to_vec()))).unwrap(),
            };
            tensors.insert(info.name.clone(), (shape, data));
        }
        Self { tensors, meta: f.metadata().clone() }
    }

    /// Writes the tensors and metadata to `path`.
    pub fn write(&self, path: &Path) {
        let refs: Vec<(&str, Vec<usize>, TensorRef<'_>)> = self
            .tensors
            .iter()
            .map(|(n, (s, d))| {
                let r = match d {
                    Data::F32(v) => TensorRef::F32(v),
                    Data::I64(v) => TensorRef::I64(v),
                    Data::U8(v) => TensorRef::U8(v),
                };
                (n.as_str(), s.clone(), r)
            })
            .collect();
        write_safetensors(path, &refs, &self.meta).unwrap();
    }

    /// The f32 tensor `name` and its shape, to change.
    pub fn f32_mut(&mut self, name: &str) -> (&mut Vec<usize>, &mut Vec<f32>) {
        match self.tensors.get_mut(name).unwrap() {
            (s, Data::F32(v)) => (s, v),
            _ => panic!("{name} is not f32"),
        }
    }

    /// The i64 tensor `name` and its shape, to change.
    pub fn i64_mut(&mut self, name: &str) -> (&mut Vec<usize>, &mut Vec<i64>) {
        match self.tensors.get_mut(name).unwrap() {
            (s, Data::I64(v)) => (s, v),
            _ => panic!("{name} is not i64"),
        }
    }
}
