//! RRT-Connect and shortcutting on a generated set of arm problems whose straight-line motion
//! collides, every returned path checked by an independent, deliberately simple checker.

use pgvl_plan::arm::{
    ArmBatchChecker, ArmProblem, CheckerKind, ProblemSetConfig, SHORTCUT_PATIENCE, ShortestConfig,
    random_problems, solve, solve_best_of, solve_shortest, solve_with,
};
use pgvl_plan::{
    Batched, BoxSpace, Certified, RrtConnectConfig, StateSpace, motion_valid, path_length, reduce_vertices,
    rrt_connect, shortcut, with_portable_builds,
};
use pgvl_world::{Circle, PlanarArm, SplitMix64};

/// An independent collision test: 64 points along each link (not the exact segment distance
/// the library uses), each against every circle. It can only miss contacts the exact test finds,
/// so a path valid under the library's test must pass it.
fn independent_valid(arm: &PlanarArm, obstacles: &[[f64; 3]], q: &[f64]) -> bool {
    if q.len() != arm.link_lengths.len() {
        return false;
    }
    for (v, l) in q.iter().zip(&arm.joint_limits) {
        if *v < l[0] || *v > l[1] {
            return false;
        }
    }
    let (mut x, mut y, mut a) = (arm.base[0], arm.base[1], 0.0);
    for (len, qi) in arm.link_lengths.iter().zip(q) {
        a += qi;
        let (ex, ey) = (x + len * a.cos(), y + len * a.sin());
        for k in 0..=64 {
            let t = k as f64 / 64.0;
            let (px, py) = (x + (ex - x) * t, y + (ey - y) * t);
            for &[cx, cy, r] in obstacles {
                if (px - cx).hypot(py - cy) < r + arm.link_radius {
                    return false;
                }
            }
        }
        (x, y) = (ex, ey);
    }
    true
}

/// Every motion of `path`, stepped at `resolution` in joint space, passes the independent test.
fn independently_valid_path(arm: &PlanarArm, p: &ArmProblem, path: &[Vec<f64>], resolution: f64) -> bool {
    path.windows(2).all(|w| {
        let d: f64 = w[0].iter().zip(&w[1]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        let n = (d / resolution).ceil().max(1.0) as usize;
        (0..=n).all(|i| {
            let t = i as f64 / n as f64;
            let q: Vec<f64> = w[0].iter().zip(&w[1]).map(|(a, b)| a + (b - a) * t).collect();
            independent_valid(arm, &p.obstacles, &q)
        })
    })
}

#[test]
fn solves_every_generated_problem_with_valid_shortcut_paths() {
    let arm = PlanarArm::three_link();
    let set = random_problems(&arm, &ProblemSetConfig { count: 200, ..ProblemSetConfig::default() }).unwrap();
    assert_eq!(set.problems.len(), 200);
    let space = BoxSpace::new(&arm.joint_limits);
    // The budget is in samples, not seconds, so the test does not depend on the machine.
    let cfg = RrtConnectConfig {
        max_iterations: 50_000,
        max_time: std::time::Duration::from_secs(600),
        resolution: set.motion_resolution,
        ..RrtConnectConfig::default()
    };
    let (mut raw_total, mut short_total) = (0.0, 0.0);
    for p in &set.problems {
        let circles: Vec<Circle> =
            p.obstacles.iter().map(|&[x, y, r]| Circle { center: [x, y], radius: r }).collect();
        let checker = pgvl_plan::arm::ArmChecker { arm: &arm, circles: &circles };
        assert!(
            !motion_valid(&space, &checker, &p.start, &p.goal, set.motion_resolution),
            "problem {}: the straight line must collide",
            p.id
        );
        // `solve` checks motions with certified spans; in batches or one by one, the same
        // states get the same answers, so the paths are the same.
        let raw = solve(&arm, p, &cfg, false, p.id);
        let short = solve(&arm, p, &cfg, true, p.id);
        let scalar_raw = solve_with(&arm, p, &cfg, false, p.id, CheckerKind::Scalar);
        assert_eq!(scalar_raw.path, raw.path, "problem {}: scalar and certified checks differ", p.id);
        let batched_raw = solve_with(&arm, p, &cfg, false, p.id, CheckerKind::Batched);
        assert_eq!(batched_raw.path, raw.path, "problem {}: batched and certified checks differ", p.id);
        // The AVX2 build (where the CPU has it) and the portable build: the same arithmetic.
        let (portable, portable_batched, path) = with_portable_builds(|| {
            let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
            let mut rng = SplitMix64::new(p.id);
            let raw = rrt_connect(&space, &Certified::new(&fast), &p.start, &p.goal, &cfg, &mut rng)
                .unwrap()
                .unwrap();
            let mut path = raw.path.clone();
            shortcut(&space, &Certified::new(&fast), &mut path, cfg.resolution, SHORTCUT_PATIENCE, &mut rng);
            let mut rng = SplitMix64::new(p.id);
            let batched =
                rrt_connect(&space, &Batched(&fast), &p.start, &p.goal, &cfg, &mut rng).unwrap().unwrap();
            (raw, batched, path)
        });
        assert_eq!(portable.path, raw.path, "problem {}: portable and dispatched builds differ", p.id);
        assert_eq!(portable_batched.path, raw.path, "problem {}: portable batched build differs", p.id);
        assert_eq!(path, short.path, "problem {}: portable and dispatched shortcuts differ", p.id);
        if p.id < 20 {
            for kind in [CheckerKind::Scalar, CheckerKind::Batched] {
                let other = solve_with(&arm, p, &cfg, true, p.id, kind);
                assert_eq!(
                    other.path, short.path,
                    "problem {}: {kind:?} and certified shortcuts differ",
                    p.id
                );
            }
        }
        for o in [&raw, &short, &scalar_raw] {
            assert!(o.solved && o.error.is_none(), "problem {} unsolved: {o:?}", p.id);
            assert_eq!(o.path.first(), Some(&p.start), "problem {}", p.id);
            assert_eq!(o.path.last(), Some(&p.goal), "problem {}", p.id);
            assert!(
                independently_valid_path(&arm, p, &o.path, set.motion_resolution),
                "problem {}: the independent checker rejects the path",
                p.id
            );
            let len = path_length(&space, &o.path);
            assert!((o.path_length.unwrap() - len).abs() < 1e-9);
        }
        let (r, s) = (raw.path_length.unwrap(), short.path_length.unwrap());
        assert!(s <= r + 1e-9, "problem {}: shortcutting lengthened {r} to {s}", p.id);
        let straight = space.distance(&p.start, &p.goal);
        assert!(s >= straight - 1e-9, "problem {}: shorter than the straight line", p.id);
        raw_total += r;
        short_total += s;
    }
    assert!(short_total < 0.9 * raw_total, "shortcutting gains little: {raw_total} → {short_total}");
}

#[test]
fn same_seed_same_path() {
    let arm = PlanarArm::three_link();
    let set = random_problems(&arm, &ProblemSetConfig { count: 5, seed: 3, ..ProblemSetConfig::default() })
        .unwrap();
    let cfg = RrtConnectConfig::default();
    for p in &set.problems {
        let a = solve(&arm, p, &cfg, true, 7);
        let b = solve(&arm, p, &cfg, true, 7);
        assert_eq!(a.path, b.path);
        // A fresh thread (no trees of earlier searches to reuse) finds the same path.
        let c = std::thread::scope(|s| s.spawn(|| solve(&arm, p, &cfg, true, 7)).join().unwrap());
        assert_eq!(a.path, c.path);
    }
    // So does a search in another space after the arm's (its trees reused at another size).
    struct Wall;
    impl pgvl_plan::ValidityChecker for Wall {
        fn is_valid(&self, q: &[f64]) -> bool {
            !(q[0].abs() < 0.1 && q[1] < 0.8)
        }
    }
    let plane = BoxSpace::new(&[[-1.0, 1.0], [-1.0, 1.0]]);
    let (start, goal) = ([-0.5, -0.5], [0.5, -0.5]);
    let plan_wall = || {
        let mut rng = SplitMix64::new(1);
        pgvl_plan::rrt_connect(&plane, &Wall, &start, &goal, &cfg, &mut rng).unwrap().unwrap().path
    };
    let here = plan_wall();
    assert_eq!(here, std::thread::scope(|s| s.spawn(plan_wall).join().unwrap()));
    // A prefix of a larger set is the smaller set.
    let more = random_problems(&arm, &ProblemSetConfig { count: 7, seed: 3, ..ProblemSetConfig::default() })
        .unwrap();
    assert_eq!(more.problems[..5], set.problems[..]);
}

#[test]
fn problems_that_cannot_be_attempted_say_why() {
    let arm = PlanarArm::three_link();
    let cfg = RrtConnectConfig::default();
    let p = |obstacles: Vec<[f64; 3]>, start: Vec<f64>| ArmProblem {
        id: 9,
        obstacles,
        start,
        goal: vec![0.5, 0.5, 0.5],
    };
    // The straight arm along x touches a circle at (1.0, 0).
    let in_collision = solve(&arm, &p(vec![[1.0, 0.0, 0.1]], vec![0.0, 0.0, 0.0]), &cfg, true, 0);
    assert!(
        !in_collision.solved && in_collision.error.as_deref().unwrap().contains("start"),
        "{in_collision:?}"
    );
    let outside = solve(&arm, &p(vec![], vec![0.0, 3.0, 0.0]), &cfg, true, 0);
    assert!(outside.error.as_deref().unwrap().contains("start"), "{outside:?}");
    let negative = solve(&arm, &p(vec![[5.0, 5.0, -1.0]], vec![0.0, 0.0, 0.0]), &cfg, true, 0);
    assert!(negative.error.as_deref().unwrap().contains("radius"), "{negative:?}");
    let short = solve(&arm, &p(vec![], vec![0.0, 0.0]), &cfg, true, 0);
    assert!(short.error.as_deref().unwrap().contains("coordinates"), "{short:?}");
    let fine = solve(&arm, &p(vec![[5.0, 5.0, 0.5]], vec![0.0, 0.0, 0.0]), &cfg, true, 0);
    assert!(fine.solved && fine.error.is_none() && fine.path.len() == 2, "a free straight line: {fine:?}");
}

#[test]
fn shortest_paths_are_valid_and_no_longer_than_the_best_run() {
    let arm = PlanarArm::three_link();
    let set = random_problems(&arm, &ProblemSetConfig { count: 12, seed: 5, ..ProblemSetConfig::default() })
        .unwrap();
    let cfg = RrtConnectConfig {
        max_iterations: 20_000,
        max_time: std::time::Duration::from_secs(600),
        resolution: set.motion_resolution,
        ..RrtConnectConfig::default()
    };
    let space = BoxSpace::new(&arm.joint_limits);
    let shortest = ShortestConfig::default();
    let (mut ours, mut runs_only) = (0.0, 0.0);
    for p in &set.problems {
        let o = solve_shortest(&arm, p, &cfg, p.id, CheckerKind::Certified, &shortest);
        assert!(o.solved && o.error.is_none(), "problem {}: {o:?}", p.id);
        assert_eq!(o.path.first(), Some(&p.start));
        assert_eq!(o.path.last(), Some(&p.goal));
        assert!(independently_valid_path(&arm, p, &o.path, set.motion_resolution), "problem {}", p.id);
        assert!((o.path_length.unwrap() - path_length(&space, &o.path)).abs() < 1e-9);
        // The runs' best path is one of the candidates, and polishing only shortens.
        let best = solve_best_of(&arm, p, &cfg, true, p.id, CheckerKind::Certified, shortest.runs);
        assert!(o.path_length.unwrap() <= best.path_length.unwrap() + 1e-12, "problem {}", p.id);
        // Whichever checker: the same path.
        let scalar = solve_shortest(&arm, p, &cfg, p.id, CheckerKind::Scalar, &shortest);
        assert_eq!(scalar.path, o.path, "problem {}", p.id);
        ours += o.path_length.unwrap();
        runs_only += best.path_length.unwrap();
    }
    assert!(ours < runs_only, "the lattice candidates never helped: {ours} vs {runs_only}");
    // A lattice too fine for memory is refused, per problem, with the setting named.
    let fine = ShortestConfig { lattice: vec![0.001], ..ShortestConfig::default() };
    let o = solve_shortest(&arm, &set.problems[0], &cfg, 0, CheckerKind::Certified, &fine);
    assert!(!o.solved && o.error.as_deref().unwrap().contains("lattice"), "{o:?}");
}

#[test]
fn reducing_vertices_keeps_the_ends_skips_what_it_can_and_stays_valid() {
    let arm = PlanarArm::three_link();
    let set = random_problems(&arm, &ProblemSetConfig { count: 40, ..ProblemSetConfig::default() }).unwrap();
    let space = BoxSpace::new(&arm.joint_limits);
    let cfg = RrtConnectConfig::default();
    let (mut shorter, mut solved) = (0, 0);
    for (k, p) in set.problems.iter().enumerate() {
        let checker = ArmBatchChecker::new(&arm, &p.circles().unwrap()).unwrap();
        let mut rng = SplitMix64::new(k as u64);
        let Some(sol) = rrt_connect(&space, &checker, &p.start, &p.goal, &cfg, &mut rng).unwrap() else {
            continue;
        };
        solved += 1;
        let mut path = sol.path.clone();
        let before = path_length(&space, &path);
        let after = reduce_vertices(&space, &checker, &mut path, cfg.resolution);
        assert_eq!((path.first(), path.last()), (sol.path.first(), sol.path.last()));
        assert!(after <= before + 1e-12 && path.len() <= sol.path.len());
        // Every kept vertex was on the path, in order.
        let mut at = 0;
        for v in &path {
            at += sol.path[at..].iter().position(|w| w == v).expect("a vertex of the path");
        }
        assert!(independently_valid_path(&arm, p, &path, cfg.resolution), "problem {k}");
        for w in path.windows(2) {
            assert!(motion_valid(&space, &checker, &w[0], &w[1], cfg.resolution));
        }
        shorter += usize::from(after < before - 1e-9);
    }
    assert!(solved >= 30 && shorter * 2 >= solved, "{shorter} of {solved} shorter");
    // Free space: any path reduces to the straight motion.
    let free = ArmBatchChecker::new(&arm, &[]).unwrap();
    let mut path = vec![vec![0.0; 3], vec![0.5, 0.2, 0.0], vec![0.1, 0.4, 0.3], vec![0.6, 0.6, 0.6]];
    reduce_vertices(&space, &free, &mut path, cfg.resolution);
    assert_eq!(path, vec![vec![0.0; 3], vec![0.6, 0.6, 0.6]]);
}
