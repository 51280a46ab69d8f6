//! pgvl-panda's geometry against an independent implementation: the Panda URDF of
//! `pybullet_data` through PyBullet (`tests/python/panda_pybullet.py`). Needs `python3` with
//! `pybullet` (`pip install -r tests/python/requirements.txt`); `PGVL_PYTHON` picks another.
//! The collision checks draw 3,000 configurations each; `PGVL_PANDA_CONFIGS=N` draws `N`
//! instead (the benchmark of docs/panda.md: 100,000).

use std::path::{Path, PathBuf};
use std::process::Command;

use pgvl_panda::kinematics::{DOF, JOINT_LIMITS, Link, forward_open};
use pgvl_panda::{Obstacle, PandaChecker, SELF_PAIRS};
use pgvl_world::SplitMix64;
use serde_json::{Value, json};

/// Configurations per collision check: 3,000, or `PGVL_PANDA_CONFIGS`.
fn config_count() -> usize {
    std::env::var("PGVL_PANDA_CONFIGS").ok().and_then(|v| v.parse().ok()).unwrap_or(3000)
}

/// `n` configurations uniform within the joint limits.
fn configs(n: usize, seed: u64) -> Vec<[f64; DOF]> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let mut q = [0.0; DOF];
            for (v, [lo, hi]) in q.iter_mut().zip(JOINT_LIMITS) {
                *v = lo + (hi - lo) * rng.uniform();
            }
            q
        })
        .collect()
}

/// Runs the PyBullet script in `mode` on `input`; its JSON output.
fn pybullet(mode: &str, input: &Value, dir: &Path) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/panda_pybullet.py");
    let python = std::env::var("PGVL_PYTHON").unwrap_or_else(|_| "python3".into());
    let (src, dst) = (dir.join(format!("{mode}-in.json")), dir.join(format!("{mode}-out.json")));
    std::fs::write(&src, input.to_string()).unwrap();
    let out =
        Command::new(&python).arg(&script).args([mode]).arg(&src).arg(&dst).output().unwrap_or_else(|e| {
            panic!(
                "{python}: {e} (needs python3 with pybullet: pip install -r tests/python/requirements.txt)"
            )
        });
    assert!(out.status.success(), "{}: {}", script.display(), String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&std::fs::read_to_string(&dst).unwrap()).unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pgvl-panda-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn forward_kinematics_match_pybullets_urdf_within_a_micrometre() {
    let qs = configs(1000, 1);
    // Every frame but the base, which PyBullet fixes at the origin.
    let links = &Link::ALL[1..];
    let dir = temp("fk");
    let names: Vec<&str> = links.iter().map(|l| l.urdf_name()).collect();
    let (mut worst_pos, mut worst_rot) = (0.0f64, 0.0f64);
    // Closed, and open as MotionBenchMaker's problems hold the fingers.
    for opening in [0.0, 0.065] {
        let theirs = pybullet("fk", &json!({ "configs": qs, "links": names, "opening": opening }), &dir);
        for (q, frames) in qs.iter().zip(theirs["frames"].as_array().unwrap()) {
            let ours = forward_open(q, opening);
            for (link, f) in links.iter().zip(frames.as_array().unwrap()) {
                let f: Vec<f64> = f.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                let o = ours[*link as usize];
                let pos = (0..3).map(|i| (o.pos[i] - f[i]).abs()).fold(0.0, f64::max);
                let r = pgvl_panda::Iso::from_quaternion([f[3], f[4], f[5], f[6]]).rot;
                let rot = (0..9).map(|k| (o.rot[k / 3][k % 3] - r[k / 3][k % 3]).abs()).fold(0.0, f64::max);
                worst_pos = worst_pos.max(pos);
                worst_rot = worst_rot.max(rot);
            }
        }
    }
    eprintln!(
        "worst over 1000 configurations, two finger openings and 12 frames: {worst_pos:.2e} m, {worst_rot:.2e} in a rotation entry"
    );
    assert!(worst_pos < 1e-6 && worst_rot < 1e-6, "{worst_pos:e} m, {worst_rot:e}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Obstacles near the arm: boxes, cylinders and balls of a few centimetres to a few decimetres.
fn obstacles(seed: u64) -> Vec<Obstacle> {
    let mut rng = SplitMix64::new(seed);
    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
    (0..12)
        .map(|k| {
            let centre = [u(-0.8, 0.8), u(-0.8, 0.8), u(0.0, 1.2)];
            let (s, c) = (u(0.0, 1.0) * std::f64::consts::PI).sin_cos();
            let axis = [u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)];
            let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt().max(1e-9);
            let orientation = [s * axis[0] / n, s * axis[1] / n, s * axis[2] / n, c];
            match k % 3 {
                0 => Obstacle::Cuboid {
                    centre,
                    half_extents: [u(0.02, 0.2), u(0.02, 0.2), u(0.02, 0.2)],
                    orientation,
                },
                1 => Obstacle::Cylinder {
                    centre,
                    radius: u(0.02, 0.1),
                    half_length: u(0.05, 0.3),
                    orientation,
                },
                _ => Obstacle::Sphere { centre, radius: u(0.02, 0.15) },
            }
        })
        .collect()
}

/// `(configurations the spheres call free, those whose meshes touch, per self-pair contacts)`
/// for `qs` in a scene of `obstacles`, the meshes checked by FCL.
fn mesh_check(qs: &[[f64; DOF]], obstacles: &[Obstacle], opening: f64, dir: &Path) -> Value {
    let pairs: Vec<[&str; 2]> = SELF_PAIRS.iter().map(|(a, b)| [a.urdf_name(), b.urdf_name()]).collect();
    let input = json!({ "configs": qs, "obstacles": obstacles, "self_pairs": pairs, "opening": opening });
    pybullet("meshes", &input, dir)
}

/// Each finger's distance from the middle in the mesh tests: closed, and MotionBenchMaker's.
const OPENINGS: [f64; 2] = [0.0, 0.065];

#[test]
fn where_the_spheres_are_free_of_obstacles_the_meshes_are_too() {
    for opening in OPENINGS {
        spheres_free_of_obstacles_are_free_at_mesh_level(opening);
    }
}

fn spheres_free_of_obstacles_are_free_at_mesh_level(opening: f64) {
    let dir = temp("obstacles");
    let (mut free, mut hit, mut meshes_free) = (0, 0, 0);
    for s in 0..6 {
        let obs = obstacles(100 + s);
        let checker = PandaChecker::with_hand(&obs, 0.0, opening).unwrap();
        let qs = configs(config_count() / 6, 200 + s);
        let theirs = mesh_check(&qs, &obs, opening, &dir);
        for (q, h) in qs.iter().zip(theirs["obstacle"].as_array().unwrap()) {
            let mesh_hit = h.as_bool().unwrap();
            meshes_free += usize::from(!mesh_hit);
            if !checker.hits_obstacle(q) {
                free += 1;
                if mesh_hit {
                    hit += 1;
                    eprintln!(
                        "{q:?}: free by the spheres (clearance {:.4} m), not by the meshes",
                        checker.obstacle_clearance(q)
                    );
                }
            }
        }
    }
    eprintln!(
        "opening {opening}: {free} of {} configurations free of obstacles by the spheres, {meshes_free} by the meshes; {hit} of the former touch at mesh level",
        config_count() / 6 * 6
    );
    assert_eq!(hit, 0);
    // Tight enough to plan grasps with: of the configurations free at mesh level the spheres
    // call free at least 19 in 20 (they reach at most a few millimetres outside the meshes).
    assert!(20 * free >= 19 * meshes_free, "{free} against {meshes_free}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn where_the_model_is_free_of_self_collision_the_meshes_are_too() {
    for opening in OPENINGS {
        model_free_of_self_collision_is_free_at_mesh_level(opening);
    }
}

fn model_free_of_self_collision_is_free_at_mesh_level(opening: f64) {
    let qs = configs(config_count(), 7);
    let checker = PandaChecker::with_hand(&[], 0.0, opening).unwrap();
    let dir = temp("self");
    let theirs = mesh_check(&qs, &[], opening, &dir);
    let per: Vec<Vec<bool>> = theirs["self_pairs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_array().unwrap().iter().map(|x| x.as_bool().unwrap()).collect())
        .collect();
    let (mut free, mut meshes_free, mut hit) = (0, 0, vec![0; SELF_PAIRS.len()]);
    for (q, pairs) in qs.iter().zip(&per) {
        meshes_free += usize::from(!pairs.iter().any(|&h| h));
        if !checker.hits_itself(q) {
            free += 1;
            for (k, &h) in pairs.iter().enumerate() {
                hit[k] += usize::from(h);
                if h {
                    eprintln!("{:?} at {q:?}: free by the model, touching at mesh level", SELF_PAIRS[k]);
                }
            }
        }
    }
    eprintln!(
        "opening {opening}: {free} of {} configurations free of self-collision by the model, {meshes_free} by the meshes",
        qs.len()
    );
    for ((a, b), n) in SELF_PAIRS.iter().zip(&hit) {
        if *n > 0 {
            eprintln!("{a:?}-{b:?}: {n} free by the model touch at mesh level");
        }
    }
    assert_eq!(hit.iter().sum::<usize>(), 0);
    // Tight too: of the configurations free at mesh level the model calls free at least 19 in 20.
    assert!(20 * free >= 19 * meshes_free, "opening {opening}: {free} against {meshes_free}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn depth_images_match_pybullets_ray_casts() {
    use pgvl_panda::camera::{Camera, Label};
    use pgvl_panda::scene::{DrawConfig, Family};
    let camera = Camera { width: 48, height: 48, ..Camera::default() };
    let dir = temp("rays");
    let (mut obstacle_px, mut robot_px, mut agree, mut total) = (0usize, 0usize, 0usize, 0usize);
    let (mut obstacle_err, mut robot_err) = (Vec::new(), Vec::new());
    for (k, f) in [Family::Table, Family::ShelfSmall, Family::Box, Family::Cage].into_iter().enumerate() {
        let scene = f.generate(k as u64);
        let checker = PandaChecker::with_hand(&scene.obstacles, 0.0, 0.04).unwrap();
        let problem = pgvl_panda::draw_problem(&scene, &checker, k as u64, &DrawConfig::default()).unwrap();
        for q in [problem.start, problem.goal] {
            let img = camera.depth(&scene.obstacles, &q, 0.04);
            let mut rays = Vec::new();
            for row in 0..camera.height {
                for col in 0..camera.width {
                    let (d, cos) = camera.ray(row, col);
                    let t = camera.far / cos;
                    let e = camera.eye;
                    rays.push([e[0], e[1], e[2], e[0] + t * d[0], e[1] + t * d[1], e[2] + t * d[2]]);
                }
            }
            let input = json!({ "config": q, "opening": 0.04, "obstacles": scene.obstacles, "rays": rays });
            let theirs = pybullet("rays", &input, &dir);
            for (i, hit) in theirs["hits"].as_array().unwrap().iter().enumerate() {
                let what = hit[0].as_i64().unwrap();
                let p = [hit[1].as_f64().unwrap(), hit[2].as_f64().unwrap(), hit[3].as_f64().unwrap()];
                let (d, cos) = camera.ray(i / camera.width, i % camera.width);
                let v = [p[0] - camera.eye[0], p[1] - camera.eye[1], p[2] - camera.eye[2]];
                let depth = (v[0] * d[0] + v[1] * d[1] + v[2] * d[2]) * cos;
                let label = match what {
                    -1 => Label::None,
                    -2 => Label::Robot(0),
                    o => Label::Obstacle(o as u16),
                };
                let ours = img.labels[i];
                total += 1;
                let same = match (ours, label) {
                    (Label::Robot(_), Label::Robot(_)) => true,
                    (a, b) => a == b,
                };
                agree += usize::from(same);
                let err = (f64::from(img.depth[i]) - depth).abs();
                match (ours, label) {
                    (Label::Obstacle(a), Label::Obstacle(b)) if a == b => {
                        obstacle_px += 1;
                        obstacle_err.push(err);
                    }
                    (Label::Robot(_), Label::Robot(_)) => {
                        robot_px += 1;
                        robot_err.push(err);
                    }
                    _ => {}
                }
            }
        }
    }
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((p * v.len() as f64) as usize).min(v.len() - 1)]
    };
    eprintln!(
        "{agree} of {total} pixels see the same thing; obstacle pixels {obstacle_px}: depth error median {:.2e} max {:.2e} m; \
         robot pixels {robot_px}: median {:.4} 95th percentile {:.4} m",
        pct(&mut obstacle_err, 0.5),
        pct(&mut obstacle_err, 1.0),
        pct(&mut robot_err, 0.5),
        pct(&mut robot_err, 0.95)
    );
    let within = |v: &[f64], tol: f64| v.iter().filter(|&&e| e <= tol).count() as f64 / v.len() as f64;
    eprintln!(
        "obstacle pixels within 1e-4 m: {:.4}; robot pixels within 1 cm: {:.4}",
        within(&obstacle_err, 1e-4),
        within(&robot_err, 0.01)
    );
    // The same thing in 99 pixels of 100. Obstacles (the same primitives): to 1e-6 m at the
    // median, 0.1 mm in 9 of 10 pixels and 5 mm in all (about one pixel in ten of boxes and
    // cylinders differs by 0.1-3.6 mm; the analytic casts pass exact unit tests, and Bullet casts
    // rays at convex shapes iteratively). The arm, spheres within 2-6 mm of meshes that PyBullet
    // casts against as convex hulls: 5 mm at the median and 2 cm in 95 of 100.
    assert!(100 * agree >= 99 * total, "{agree} of {total}");
    assert!(obstacle_px > 500 && pct(&mut obstacle_err, 0.5) < 1e-6 && pct(&mut obstacle_err, 1.0) < 5e-3);
    assert!(within(&obstacle_err, 1e-4) >= 0.9);
    assert!(pct(&mut robot_err, 0.5) < 0.005 && pct(&mut robot_err, 0.95) < 0.02 && robot_px > 500);
    std::fs::remove_dir_all(dir).unwrap();
}
