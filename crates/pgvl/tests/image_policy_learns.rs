//! An image policy learns to read the goal off the image: behavioural cloning from images on the
//! grid, trained end to end on pgvl's kernels, beats every policy that ignores the image.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{Data, Tensors, pgvl, stderr};

/// The f32 rows of tensor `name` (`dim` values each) of a split file, as integer cells/moves.
fn rows(t: &Tensors, name: &str) -> Vec<Vec<i64>> {
    let (shape, data) = &t.tensors[name];
    let Data::F32(v) = data else { panic!("{name} is not f32") };
    v.chunks(shape[1]).map(|r| r.iter().map(|&a| a.round() as i64).collect()).collect()
}

/// The step accuracy on `test` of the best policy that sees only the robot's position `x`:
/// each `x` mapped to its most frequent planner action in `plan` (the most frequent action
/// overall where `plan` never visits it).
fn best_x_only_accuracy(plan: &Path, test: &Path) -> f64 {
    let (plan, test) = (Tensors::read(plan), Tensors::read(test));
    let mut counts: BTreeMap<Vec<i64>, BTreeMap<Vec<i64>, usize>> = BTreeMap::new();
    let mut overall: BTreeMap<Vec<i64>, usize> = BTreeMap::new();
    for (x, u) in rows(&plan, "x").into_iter().zip(rows(&plan, "u")) {
        *counts.entry(x).or_default().entry(u.clone()).or_default() += 1;
        *overall.entry(u).or_default() += 1;
    }
    let mode =
        |c: &BTreeMap<Vec<i64>, usize>| c.iter().max_by_key(|(_, n)| **n).map(|(u, _)| u.clone()).unwrap();
    let fallback = mode(&overall);
    let (x, u) = (rows(&test, "x"), rows(&test, "u"));
    let policy: BTreeMap<&Vec<i64>, Vec<i64>> = counts.iter().map(|(x, c)| (x, mode(c))).collect();
    let right = x.iter().zip(&u).filter(|(x, u)| policy.get(x).unwrap_or(&fallback) == *u).count();
    right as f64 / u.len() as f64
}

#[test]
fn image_bc_on_the_grid_beats_any_policy_blind_to_the_image() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, ckpt) = (tmp.path().join("data"), tmp.path().join("bc"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let run = |args: &[&str]| {
        let o = pgvl(args);
        assert!(o.status.success(), "pgvl {args:?}: {}", stderr(&o));
    };
    run(&[
        "-q",
        "generate",
        "grid",
        "--out",
        &s(&data),
        "--set",
        "splits.plan.episodes=5000",
        "--set",
        "splits.demo.episodes=1000",
        "--set",
        "splits.auto.images=10",
        "--set",
        "splits.test.episodes=100",
    ]);
    run(&["-q", "train", "image-bc", "--data", &s(&data), "--out", &s(&ckpt), "--set", "fit.epochs=10"]);
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ckpt.join("test_metrics.json")).unwrap()).unwrap();
    let image_bc = metrics["step_accuracy"].as_f64().unwrap();
    let blind = best_x_only_accuracy(&data.join("plan.safetensors"), &data.join("test.safetensors"));
    // The goal is only in the image: a policy that reads it is right on most steps, one that does
    // not can only guess the direction.
    assert!(blind < 0.3, "the blind baseline is {blind:.3}: the goal is not hidden from x");
    assert!(image_bc > blind + 0.4, "image BC {image_bc:.3} against the best blind policy {blind:.3}");
}
