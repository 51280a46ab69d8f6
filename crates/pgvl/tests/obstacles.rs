//! The obstacle worlds from the command line: the reacher among circles (RRT-Connect) and the grid
//! with blocked rectangles (A*). Datasets whose trajectories go around the obstacles (checked with
//! a separate, simple geometry), the same bytes for the same seed, and tiny reproduces whose
//! reports carry the collision rate.

mod common;

use std::path::Path;

use common::{files, pgvl, stderr};
use pgvl_learn::EpisodeSet;

const SMALL: [&str; 10] = [
    "--set",
    "splits.plan.episodes=40",
    "--set",
    "splits.demo.episodes=15",
    "--set",
    "splits.auto.images=40",
    "--set",
    "splits.test.episodes=8",
    "--set",
    "stay_steps=1",
];

fn generate(out: &Path, extra: &[&str]) {
    let mut args = vec!["generate", "arm-obstacles", "--out", out.to_str().unwrap(), "-q"];
    args.extend_from_slice(&SMALL);
    args.extend_from_slice(extra);
    let o = pgvl(&args);
    assert!(o.status.success(), "pgvl {args:?}: {}", stderr(&o));
}

/// The default arm: links 1.0, 0.8, 0.6 from the origin, drawn radius 0.08.
const LINKS: [f64; 3] = [1.0, 0.8, 0.6];
const RADIUS: f64 = 0.08;

/// An independent contact test: 100 points along each link against every circle of `y`'s
/// present slots. It can miss contacts the exact segment test finds, never invent them.
fn touches(q: &[f64], y: &[f32]) -> bool {
    let circles: Vec<[f64; 3]> = y[3..]
        .chunks(4)
        .filter(|s| s[3] == 1.0)
        .map(|s| [f64::from(s[0]), f64::from(s[1]), f64::from(s[2])])
        .collect();
    let (mut x, mut yy, mut a) = (0.0f64, 0.0f64, 0.0f64);
    for (l, qi) in LINKS.iter().zip(q) {
        a += qi;
        let (ex, ey) = (x + l * a.cos(), yy + l * a.sin());
        for k in 0..=100 {
            let t = f64::from(k) / 100.0;
            let (px, py) = (x + (ex - x) * t, yy + (ey - yy) * t);
            if circles.iter().any(|c| (px - c[0]).hypot(py - c[1]) <= c[2] + RADIUS) {
                return true;
            }
        }
        (x, yy) = (ex, ey);
    }
    false
}

/// Whether the straight motion `a` → `b` touches an obstacle, sampled every 0.005 rad.
fn motion_touches(a: &[f64], b: &[f64], y: &[f32]) -> bool {
    let d = a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
    let n = (d / 0.005).ceil().max(1.0) as usize;
    (0..=n).any(|i| {
        let t = i as f64 / n as f64;
        let q: Vec<f64> = a.iter().zip(b).map(|(p, e)| p + (e - p) * t).collect();
        touches(&q, y)
    })
}

#[test]
fn planner_trajectories_go_around_the_obstacles_and_repeat_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    generate(&a, &[]);
    let plan = EpisodeSet::load(&a.join("plan.safetensors"), false).unwrap();
    assert_eq!((plan.world.as_str(), plan.dx, plan.dy, plan.du), ("reacher", 3, 15, 3));
    let q = |t: usize, v: &[f32]| v[t * 3..t * 3 + 3].iter().map(|&c| f64::from(c)).collect::<Vec<f64>>();
    // The state step t leads to: the next one recorded, or x + u after the last (the kinematic
    // arm realises each step whole).
    let next = |t: usize, e: usize| {
        if t + 1 < e {
            q(t + 1, &plan.x)
        } else {
            q(t, &plan.x).iter().zip(&plan.u[t * 3..t * 3 + 3]).map(|(a, u)| a + f64::from(*u)).collect()
        }
    };
    let mut detours = 0;
    for w in plan.offsets.windows(2) {
        let (s, e) = (w[0], w[1]);
        let y = &plan.y[s * 15..(s + 1) * 15];
        let present = y[3..].chunks(4).filter(|c| c[3] == 1.0).count();
        assert!((1..=3).contains(&present), "1 to 3 obstacles: {y:?}");
        assert_eq!(&y[..3], [0.6, 1.1, -0.9], "the fixed goal");
        let goal = [0.6, 1.1, -0.9];
        // The world only keeps episodes whose straight line collides (`detour`).
        assert!(motion_touches(&q(s, &plan.x), &goal, y), "episode from {s}: the straight line is free");
        for t in s..e {
            assert_eq!(&plan.y[t * 15..(t + 1) * 15], y, "y is constant over an episode");
            let u = &plan.u[t * 3..t * 3 + 3];
            assert!(u.iter().all(|c| c.abs() <= 0.15 + 1e-6), "clipped steps: {u:?}");
            assert!(!motion_touches(&q(t, &plan.x), &next(t, e), y), "step {t} touches an obstacle");
        }
        let end = next(e - 1, e);
        assert!(end.iter().zip(goal).all(|(a, b)| (a - b).abs() <= 1e-3), "ends at the goal: {end:?}");
        // A detour: the joint-space path is longer than the straight line.
        let walked: f64 = (s..e)
            .map(|t| plan.u[t * 3..t * 3 + 3].iter().map(|&c| f64::from(c).powi(2)).sum::<f64>().sqrt())
            .sum();
        let straight = q(s, &plan.x).iter().zip(goal).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        detours += usize::from(walked > straight * 1.01);
    }
    assert!(detours * 2 > plan.offsets.len() - 1, "most paths bend: {detours}");
    let bytes = std::fs::read(a.join("plan.safetensors")).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    assert_eq!(header["__metadata__"]["expert"], "lattice");
    assert!(header["__metadata__"]["expert_collision_steps"].is_null(), "no expert step touched an obstacle");
    // Obstacles are drawn: the obstacle grey appears in the demo images.
    let demo = EpisodeSet::load(&a.join("demo.safetensors"), true).unwrap();
    let image = demo.image.as_ref().unwrap();
    for frame in image.chunks(64 * 64).take(10) {
        assert!(frame.iter().filter(|&&p| p == pgvl_world::OBSTACLE).count() > 10, "an obstacle is drawn");
    }
    // Same config and seed: the same bytes.
    generate(&b, &[]);
    assert_eq!(files(&a), files(&b));
}

/// `pgvl reproduce WORLD --scale quick` shrunk further: `plan` planner trajectories, one or two
/// epochs per stage.
fn tiny_reproduce(world: &str, dir: &Path, plan: usize) {
    tiny_reproduce_with(world, dir, plan, &[]);
}

/// [`tiny_reproduce`] with more `--set`s.
fn tiny_reproduce_with(world: &str, dir: &Path, plan: usize, more: &[&str]) {
    let plan = format!("data.splits.plan.episodes={plan}");
    let mut args = vec!["reproduce", world, "--out", dir.to_str().unwrap(), "--scale", "quick", "-q"];
    for s in [
        plan.as_str(),
        "data.splits.demo.episodes=20",
        "data.splits.auto.images=200",
        "data.splits.test.episodes=6",
        "policy.fit.epochs=2",
        "autoencoder.fit.epochs=1",
        "visuomotor.latent.epochs=1",
        "visuomotor.e2e.epochs=1",
        "baseline.fit.epochs=1",
        "dagger.rounds=2",
        "dagger.episodes=8",
    ]
    .into_iter()
    .chain(more.iter().copied())
    {
        args.extend(["--set", s]);
    }
    let o = pgvl(&args);
    assert!(o.status.success(), "pgvl {args:?}: {}", stderr(&o));
}

#[test]
fn a_tiny_reproduce_reports_collision_rates_beside_pi_mp_and_image_bc() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    tiny_reproduce("arm-obstacles", &dir, 60);
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
    let methods = r["methods"].as_array().unwrap();
    assert_eq!(methods.len(), 22, "nine methods and two DAgger ones, two rollout lengths");
    for m in methods {
        let c = m["collision_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&c), "{m}");
        // The successes without a collision: at most the successes and the rollouts that never
        // touched.
        let clean = m["clean_success_rate"].as_f64().unwrap();
        assert!(clean <= m["success_rate"].as_f64().unwrap() && clean <= 1.0 - c + 1e-12, "{m}");
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("success without collision %"), "{report}");
    // DAgger: E2E/y and image BC, each from its demonstration-trained checkpoint (round 0) through
    // two rounds that add the relabelled rollouts (8 per round) with their rendered images.
    let dagger = r["dagger"].as_array().unwrap();
    let names: Vec<&str> = dagger.iter().map(|d| d["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["e2e_y_dagger", "image_bc_dagger"]);
    let evals: Vec<&str> = methods.iter().map(|m| m["name"].as_str().unwrap()).collect();
    for d in dagger {
        let rounds = d["rounds"].as_array().unwrap();
        assert_eq!(rounds.len(), 3, "{d}");
        for (k, pair) in rounds.windows(2).enumerate() {
            let added = pair[1]["added"].as_u64().unwrap();
            assert!(added >= 8, "round {} adds at least a row per rollout: {d}", k + 1);
            let rows = |r: &serde_json::Value| r["rows"].as_u64().unwrap();
            assert_eq!(rows(&pair[1]), rows(&pair[0]) + added, "rows accumulate: {d}");
        }
        let name = d["name"].as_str().unwrap();
        assert!(evals.contains(&name), "{name} is scored beside the others");
        for k in 1..3 {
            let round = dir.join("checkpoints").join(name).join(format!("round-{k}"));
            assert!(round.join("weights.safetensors").is_file(), "{}", round.display());
        }
        // The last round's checkpoint is the method's.
        let ck = dir.join("checkpoints").join(name);
        assert_eq!(
            std::fs::read(ck.join("weights.safetensors")).unwrap(),
            std::fs::read(ck.join("round-2/weights.safetensors")).unwrap()
        );
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("collision %") && report.contains("joint-space lattice"), "{report}");
    assert!(report.contains("| pi_mp |") && report.contains("| image_bc |") && report.contains("| e2e_y |"));
    assert!(report.contains("## DAgger") && report.contains("| image_bc_dagger | 2 |"), "{report}");
    assert!(!report.contains("0.0051 / 0.021"), "no paper comparison for a world the paper lacks");

    // Another DAgger variant trains that variant's DAgger stage and scores it; BC from images'
    // DAgger, which does not depend on the variant, is reused.
    tiny_reproduce_with("arm-obstacles", &dir, 60, &["dagger.variant=\"finetune/y\""]);
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
    let redone: Vec<&str> = r["stages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["reused"] == false)
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(redone, ["train finetune_y_dagger", "eval finetune_y_dagger"]);
    let names: Vec<&str> =
        r["dagger"].as_array().unwrap().iter().map(|d| d["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["finetune_y_dagger", "image_bc_dagger"]);
}

#[test]
fn bad_obstacle_settings_are_one_clear_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o_ = out.to_str().unwrap();
    for (world, set, needle) in [
        ("arm-obstacles", "reacher.obstacles.count=[3, 1]", "reacher.obstacles.count"),
        ("arm-obstacles", "reacher.obstacles.radius=[-1, 0.2]", "reacher.obstacles.radius"),
        ("arm-obstacles", "planner.resolution=0", "planner.resolution"),
        ("arm-obstacles", "planner.margin=0.1", "planner.margin"),
        ("arm-obstacles", "reacher.obstacles.clearance=-1", "reacher.obstacles.clearance"),
        ("arm-obstacles", "reacher.obstacles.radius=[3, 3]", "reacher.obstacles"),
        ("arm-obstacles", "planner.preferred_margin=0.01", "planner.preferred_margin"),
        ("arm-obstacles", "planner.preferred_margin=-1", "planner.preferred_margin"),
        ("arm-obstacles", "planner.spacing=0", "planner.spacing"),
        ("arm-obstacles", "planner.spacing=0.001", "planner.spacing"),
        ("arm-obstacles", "planner.penalty=-1", "planner.penalty"),
        ("arm-obstacles", "planner.kind=\"prm\"", "planner.kind"),
        ("grid-obstacles", "planner.clearance=9", "planner.clearance"),
        ("grid-obstacles", "planner.penalty=5000", "planner.penalty"),
        ("grid-obstacles", "planner.clearance=-1", "planner.clearance"),
        ("grid-obstacles", "planner.margin=1", "planner.margin"),
    ] {
        common::assert_bad_at(&["generate", world, "--out", o_, "--set", set], &[needle], Some(&out));
    }
}

#[test]
fn grid_paths_go_around_the_rectangles_and_the_report_counts_collisions() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    tiny_reproduce("grid-obstacles", &dir, 200);
    let plan = EpisodeSet::load(&dir.join("data").join("plan.safetensors"), false).unwrap();
    assert_eq!((plan.world.as_str(), plan.dx, plan.dy), ("grid", 2, 2 + 5 * 3));
    let mut longer = 0;
    for w in plan.offsets.windows(2) {
        let (s, e) = (w[0], w[1]);
        let y = &plan.y[s * 17..(s + 1) * 17];
        let blocked = |c: [f32; 2]| {
            y[2..]
                .chunks(5)
                .filter(|r| r[4] == 1.0)
                .any(|r| c[0] >= r[0] && c[0] < r[0] + r[2] && c[1] >= r[1] && c[1] < r[1] + r[3])
        };
        let mut c = [plan.x[s * 2], plan.x[s * 2 + 1]];
        let start = c;
        let mut moves = 0;
        for t in s..e {
            let u = [plan.u[t * 2], plan.u[t * 2 + 1]];
            assert!(u.iter().all(|v| [-1.0, 0.0, 1.0].contains(v)), "{u:?}");
            if u != [0.0, 0.0] {
                moves += 1;
                // No corner cutting: a diagonal move passes two free cells beside it.
                if u[0] != 0.0 && u[1] != 0.0 {
                    assert!(
                        !blocked([c[0] + u[0], c[1]]) && !blocked([c[0], c[1] + u[1]]),
                        "corner cut at {c:?}"
                    );
                }
                c = [c[0] + u[0], c[1] + u[1]];
                assert!(!blocked(c), "episode from {s}: step {t} enters a blocked cell at {c:?}");
            }
        }
        assert_eq!(c, [y[0], y[1]], "ends at the goal");
        let chebyshev = (start[0] - y[0]).abs().max((start[1] - y[1]).abs()) as usize;
        assert!(moves >= chebyshev);
        longer += usize::from(moves > chebyshev);
    }
    assert!(longer > 0, "some paths must go around a rectangle");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
    let pi = r["methods"].as_array().unwrap().iter().find(|m| m["name"] == "pi_mp").unwrap();
    assert!((0.0..=1.0).contains(&pi["collision_rate"].as_f64().unwrap()), "{pi}");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("collision %") && report.contains("A*"), "{report}");
    assert!(!report.contains("99.38 / 60 / 0.004"), "no paper comparison for a world the paper lacks");
}
