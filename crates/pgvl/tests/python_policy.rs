//! Other tools can use our weights: Python with only numpy and safetensors loads π_mp's
//! weights and normalisation, runs the forward pass in numpy, and reproduces the Rust policy's
//! actions. Also: save, load and predict give identical outputs.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use pgvl_data::{TensorRef, write_safetensors};
use pgvl_learn::{Checkpoint, MpPolicy};

#[test]
fn python_reproduces_the_rust_policy() {
    python_reproduces("classification");
}

#[test]
fn python_reproduces_the_joint_head() {
    python_reproduces("joint");
}

#[test]
fn python_reproduces_the_mixture_head() {
    python_reproduces("mixture");
}

#[test]
fn python_reproduces_the_obstacle_set_encoder() {
    python_reproduces_in("grid-obstacles", "classification", &["--set", "policy.obstacles.hidden=[16, 8]"]);
}

/// π_mp with head `head` on the grid, acting in Rust and in numpy.
fn python_reproduces(head: &str) {
    python_reproduces_in("grid", head, &[]);
}

/// π_mp with head `head` (and the `--set`s `extra`) on `world`, acting in Rust and in numpy.
fn python_reproduces_in(world: &str, head: &str, extra: &[&str]) {
    let head_set = format!("policy.head=\"{head}\"");
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let mut args = vec!["generate", world, "--out", data.to_str().unwrap()];
    args.extend_from_slice(&common::SMALL);
    args.extend_from_slice(&["--set", "splits.plan.episodes=400"]);
    let o = common::pgvl(&args);
    assert!(o.status.success(), "pgvl {args:?}: {}", common::stderr(&o));
    let ckpt = tmp.path().join("policy");
    let mut args = vec![
        "train",
        "policy",
        "--data",
        data.to_str().unwrap(),
        "--out",
        ckpt.to_str().unwrap(),
        "--set",
        "fit.epochs=20",
        "--set",
        "policy.hidden=[32, 32]",
        "--set",
        &head_set,
        "--set",
        "policy.modes=3",
        "-q",
    ];
    args.extend_from_slice(extra);
    let o = common::pgvl(&args);
    assert!(o.status.success(), "{}", common::stderr(&o));
    // The test split's step accuracy counts the moves a rollout takes (a mixture's means
    // rounded to {-1, 0, 1}), so it is far from 0 whatever the head.
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ckpt.join("test_metrics.json")).unwrap()).unwrap();
    let accuracy = metrics["step_accuracy"].as_f64().unwrap();
    assert!(accuracy > 0.3, "{head}: test-split step accuracy {accuracy}");

    // Sample inputs over the whole grid, including states the planner never visits; among
    // obstacles, the test split's states with their scenes.
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let dy = if extra.is_empty() {
        for i in 0..200u32 {
            x.extend([(2 + i % 28) as f32, (2 + (i * 7) % 28) as f32]);
            y.extend([(2 + (i * 13) % 28) as f32, (2 + (i * 5) % 28) as f32]);
        }
        2
    } else {
        let test = pgvl_learn::EpisodeSet::load(&data.join("test.safetensors"), false).unwrap();
        assert!(test.steps() >= 200, "{} test steps", test.steps());
        x.extend_from_slice(&test.x[..200 * test.dx]);
        y.extend_from_slice(&test.y[..200 * test.dy]);
        test.dy
    };
    let a = MpPolicy::load(&Checkpoint::open(&ckpt).unwrap()).unwrap();
    let b = MpPolicy::load(&Checkpoint::open(&ckpt).unwrap()).unwrap();
    let (outputs, u) = (a.outputs(&x, &y), a.act(&x, &y));
    assert_eq!(outputs, b.outputs(&x, &y), "loading twice gives identical outputs");
    assert_eq!(u, b.act(&x, &y));

    let samples = tmp.path().join("samples.safetensors");
    write_safetensors(
        &samples,
        &[
            ("x", vec![200, 2], TensorRef::F32(&x)),
            ("y", vec![200, dy], TensorRef::F32(&y)),
            ("outputs", vec![200, outputs.len() / 200], TensorRef::F32(&outputs)),
            ("u", vec![200, 2], TensorRef::F32(&u)),
        ],
        &BTreeMap::new(),
    )
    .unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/check_policy_weights.py");
    let python = std::env::var("PGVL_PYTHON").unwrap_or_else(|_| "python3".into());
    let o = Command::new(&python).arg(&script).arg(&ckpt).arg(&samples).output().expect("run python3");
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "python check failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("2 passed, 0 failed"), "{stdout}");
}
