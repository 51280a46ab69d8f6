//! The reacher experiment from the command line: datasets whose trajectories are the
//! planner's straight lines, the paper's dataset variants, bad input, and the quick reproduce.

mod common;

use std::path::Path;

use common::{pgvl, stderr};
use pgvl_learn::EpisodeSet;

const SMALL: [&str; 10] = [
    "--set",
    "splits.plan.episodes=50",
    "--set",
    "splits.demo.episodes=20",
    "--set",
    "splits.auto.images=30",
    "--set",
    "splits.test.episodes=10",
    "--set",
    "stay_steps=1",
];

fn generate(out: &Path, extra: &[&str]) {
    let mut args = vec!["generate", "reacher", "--out", out.to_str().unwrap(), "-q"];
    args.extend_from_slice(&SMALL);
    args.extend_from_slice(extra);
    let o = pgvl(&args);
    assert!(o.status.success(), "pgvl {args:?}: {}", stderr(&o));
}

fn episodes(set: &EpisodeSet) -> impl Iterator<Item = (usize, usize)> + '_ {
    set.offsets.windows(2).map(|w| (w[0], w[1]))
}

#[test]
fn trajectories_are_clipped_straight_lines_that_end_at_the_goal() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    generate(&dir, &[]);
    let plan = EpisodeSet::load(&dir.join("plan.safetensors"), false).unwrap();
    assert_eq!((plan.world.as_str(), plan.dx, plan.dy, plan.du), ("reacher", 3, 3, 3));
    let goal = [0.6f32, 1.1, -0.9]; // the default fixed goal
    let mut lengths = Vec::new();
    for (s, e) in episodes(&plan) {
        assert!(e - s >= 2, "at least one move and the stay step");
        lengths.push(e - s);
        let (first, last) = (&plan.u[s * 3..s * 3 + 3], &plan.u[(e - 1) * 3..e * 3]);
        assert_eq!(last, [0.0; 3], "the episode ends with one stay step");
        // Full steps (the farthest joint moves 0.15), then one shorter step onto the goal.
        let largest = |u: &[f32]| u.iter().fold(0f32, |m, v| m.max(v.abs()));
        for t in s..e.saturating_sub(2) {
            assert!((largest(&plan.u[t * 3..t * 3 + 3]) - 0.15).abs() < 1e-5, "step {t} is a full step");
        }
        assert!(largest(&plan.u[(e - 2) * 3..(e - 1) * 3]) <= 0.15 + 1e-6);
        for t in s..e {
            assert_eq!(&plan.y[t * 3..t * 3 + 3], goal);
            let u = &plan.u[t * 3..t * 3 + 3];
            for d in 0..3 {
                assert!(u[d].abs() <= 0.15 + 1e-6, "step {t}: {u:?}");
                if t < e - 1 {
                    // Parallel to the first move: one straight line in joint space.
                    let (lu, lf) = (largest(u), largest(first));
                    assert!((u[d] / lu - first[d] / lf).abs() < 1e-3, "one direction: {u:?} vs {first:?}");
                }
                if t + 1 < e {
                    let (x, xn) = (plan.x[t * 3 + d], plan.x[(t + 1) * 3 + d]);
                    assert!((xn - (x + u[d])).abs() < 1e-5, "the kinematic arm realises the whole step");
                }
            }
        }
        for (x, g) in plan.x[(e - 1) * 3..e * 3].iter().zip(goal) {
            assert!((x - g).abs() < 1e-3, "the stay step is at the goal");
        }
    }
    assert!(lengths.iter().any(|&l| l > 10), "{lengths:?}");
    let demo = EpisodeSet::load(&dir.join("demo.safetensors"), true).unwrap();
    assert_eq!(demo.image_hw, (64, 64));
    let image = demo.image.as_ref().unwrap();
    for frame in image.chunks(64 * 64).take(20) {
        let arm = frame.iter().filter(|&&p| p == 255).count();
        assert!((20..600).contains(&arm), "the arm covers a plausible area: {arm} pixels");
    }
}

#[test]
fn the_dataset_variants_fix_start_or_goal() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    generate(&a, &["--set", "reacher.task=\"fixed-start\"", "--set", "reacher.image_size=128"]);
    generate(&b, &["--set", "reacher.task=\"random\""]);
    let fixed_start = EpisodeSet::load(&a.join("test.safetensors"), true).unwrap();
    assert_eq!(fixed_start.image_hw, (128, 128));
    let random = EpisodeSet::load(&b.join("test.safetensors"), false).unwrap();
    let starts =
        |set: &EpisodeSet| episodes(set).map(|(s, _)| set.x[s * 3..s * 3 + 3].to_vec()).collect::<Vec<_>>();
    let goals =
        |set: &EpisodeSet| episodes(set).map(|(s, _)| set.y[s * 3..s * 3 + 3].to_vec()).collect::<Vec<_>>();
    let distinct = |v: Vec<Vec<f32>>| {
        let mut v: Vec<String> = v.into_iter().map(|q| format!("{q:?}")).collect();
        v.sort();
        v.dedup();
        v.len()
    };
    assert_eq!(distinct(starts(&fixed_start)), 1);
    assert_eq!(starts(&fixed_start)[0], [-2.0, -1.2, 1.5]);
    assert_eq!(distinct(goals(&fixed_start)), 10);
    assert_eq!(distinct(starts(&random)), 10);
    assert_eq!(distinct(goals(&random)), 10);
}

#[test]
fn bad_reacher_input_is_one_clear_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o_ = out.to_str().unwrap();
    let check = |args: &[&str], needles: &[&str]| {
        let o = pgvl(args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in {err}");
        }
        assert!(!out.exists(), "nothing written for {args:?}");
    };
    check(
        &["generate", "reacher", "--out", o_, "--set", "reacher.image_size=100"],
        &["reacher.image_size", "64"],
    );
    check(&["generate", "reacher", "--out", o_, "--set", "reacher.max_step=-1"], &["reacher.max_step"]);
    check(&["generate", "reacher", "--out", o_, "--set", "reacher.goal=[0, 3, 0]"], &["reacher.goal"]);
    check(&["generate", "reacher", "--out", o_, "--set", "reacher.task=\"sideways\""], &["sideways"]);
    check(&["generate", "grid", "--out", o_, "--sim", "kinematic"], &["--sim", "reacher"]);
    check(
        &["reproduce", "reacher", "--out", o_, "--set", "autoencoder.encoder.channels=[8, 8, 8, 8, 8, 8, 8]"],
        &["autoencoder.encoder.channels", "64×64"],
    );
    if !cfg!(feature = "mujoco") {
        check(&["generate", "reacher", "--out", o_, "--sim", "mujoco"], &["mujoco", "--features mujoco"]);
        check(&["reproduce", "reacher", "--out", o_, "--sim", "mujoco"], &["mujoco", "--features mujoco"]);
    }
}

fn method<'a>(r: &'a serde_json::Value, name: &str, rollout: &str) -> &'a serde_json::Value {
    r["methods"].as_array().unwrap().iter().find(|m| m["name"] == name && m["rollout"] == rollout).unwrap()
}

#[test]
fn quick_reproduce_reacher_reports_table_iii() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    let o = pgvl(&["reproduce", "reacher", "--out", dir.to_str().unwrap(), "--scale", "quick", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
    assert_eq!(r["world"], "reacher");
    assert_eq!(r["methods"].as_array().unwrap().len(), 18, "nine methods, two rollout lengths");
    let pi = method(&r, "pi_mp", "horizon");
    assert!(pi["success_rate"].as_f64().unwrap() >= 0.95, "π_mp on ground-truth y: {pi}");
    assert!(pi["policy_accuracy_avg"].is_null(), "no accuracy for continuous actions");
    assert!(pi["policy_error_avg"].as_f64().unwrap() < 0.01, "{pi}");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("Table III") && report.contains("goal loss avg"), "{report}");
    assert!(report.contains("| e2e_y |") && report.contains("0.0051 / 0.021"), "{report}");
    for f in ["goal_deviation.png", "rollout_best.gif", "loss_curves.svg"] {
        assert!(dir.join(f).exists(), "{f}");
    }
}
