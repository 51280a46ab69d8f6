//! Path length after shortcutting against a reference optimum
//! (`cargo run --release -p pgvl-plan --example path_quality -- [COUNT] [SPACING] [SEEDS] [PATIENCE]`;
//! `PROBLEMS=file.json` reads a `pgvl problems` file instead of generating one with seed 0).
//!
//! For each problem: `solve(.., simplify = true, seed = id)` (what `pgvl plan --shortcut` does),
//! and [`reference_path`]: the shortest of a lattice search (spacing `SPACING` rad, then
//! shortcut) and `SEEDS` RRT-Connect runs, every shortcut run with `PATIENCE` failures in a row.
//! The reference is an upper bound of the true optimum, so the ratios printed are lower bounds
//! of the ratios to the optimum. Prints the mean, median, p90 and worst ratio.

use std::time::Instant;

use pgvl_plan::arm::{
    ArmBatchChecker, CheckerKind, ProblemSet, ProblemSetConfig, random_problems, solve_best_of,
};
use pgvl_plan::reference::{ReferenceConfig, reference_path};
use pgvl_plan::{BoxSpace, RrtConnectConfig, path_length, path_valid, rrt_connect_batched, shortcut_batched};
use pgvl_world::{PlanarArm, SplitMix64};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: f64| args.get(i).map_or(default, |a| a.parse().expect("a number"));
    let count = arg(0, 200.0) as usize;
    let spacing = arg(1, 0.1);
    let seeds = arg(2, 8.0) as usize;
    let patience = arg(3, 2000.0) as usize;
    let arm = PlanarArm::three_link();
    let set = match std::env::var("PROBLEMS") {
        Ok(path) => serde_json::from_str::<ProblemSet>(&std::fs::read_to_string(path).unwrap()).unwrap(),
        Err(_) => random_problems(&arm, &ProblemSetConfig { count, ..ProblemSetConfig::default() }).unwrap(),
    };
    let problems = &set.problems[..count.min(set.problems.len())];
    let cfg = RrtConnectConfig { resolution: set.motion_resolution, ..RrtConnectConfig::default() };
    let space = BoxSpace::new(&arm.joint_limits);
    let reference = ReferenceConfig {
        resolution: set.motion_resolution,
        spacing: (spacing > 0.0).then_some(spacing),
        seeds,
        patience,
        rrt: cfg.clone(),
    };
    // OURS_PATIENCE=n: our side shortcut with patience n instead of `solve`'s.
    // OURS_RUNS=k: our side is `solve_best_of` with k runs (default 1, which is `solve`).
    let runs: usize = std::env::var("OURS_RUNS").map_or(1, |v| v.parse().unwrap());
    let ours_patience: Option<usize> = std::env::var("OURS_PATIENCE").ok().map(|v| v.parse().unwrap());
    let t0 = Instant::now();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rows: Vec<(u64, f64, f64)> = Vec::new();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (arm, space, cfg, reference) = (&arm, &space, &cfg, &reference);
                scope.spawn(move || {
                    let mut out = Vec::new();
                    for p in problems.iter().skip(t).step_by(threads) {
                        let ours = match ours_patience {
                            None => solve_best_of(arm, p, cfg, true, p.id, CheckerKind::Batched, runs)
                                .path_length
                                .expect("solved"),
                            Some(patience) => {
                                // `solve`'s steps with another shortcut patience.
                                let circles = p.circles().unwrap();
                                let checker = ArmBatchChecker::new(arm, &circles).unwrap();
                                let mut rng = SplitMix64::new(p.id);
                                let mut path =
                                    rrt_connect_batched(space, &checker, &p.start, &p.goal, cfg, &mut rng)
                                        .unwrap()
                                        .unwrap()
                                        .path;
                                let res = cfg.resolution;
                                shortcut_batched(space, &checker, &mut path, res, patience, &mut rng)
                            }
                        };
                        let circles = p.circles().unwrap();
                        let checker = ArmBatchChecker::new(arm, &circles).unwrap();
                        let best = reference_path(space, &checker, &p.start, &p.goal, reference)
                            .expect("a reference");
                        assert!(path_valid(space, &checker, &best, reference.resolution));
                        out.push((p.id, ours, path_length(space, &best)));
                    }
                    out
                })
            })
            .collect();
        for h in handles {
            rows.extend(h.join().unwrap());
        }
    });
    rows.sort_by_key(|r| r.0);
    let mut ratios: Vec<f64> = rows.iter().map(|&(_, ours, reference)| ours / reference).collect();
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let within = ratios.iter().filter(|&&r| r <= 1.10).count();
    let shorter = ratios.iter().filter(|&&r| r < 1.0).count();
    let worst = rows.iter().zip(&ratios).max_by(|a, b| a.1.total_cmp(b.1)).map(|(r, &v)| (*r, v)).unwrap();
    ratios.sort_by(f64::total_cmp);
    let pct = |p: f64| ratios[((ratios.len() - 1) as f64 * p).round() as usize];
    println!(
        "{} problems, lattice spacing {spacing}, {seeds} seeds, patience {patience} ({:.0} s): \
         ours / reference mean {mean:.4}, median {:.4}, p90 {:.4}, worst {:.4} (problem {}: {:.3} vs {:.3}); \
         {within} within 1.10; {shorter} shorter than the reference; mean lengths ours {:.4}, reference {:.4}",
        rows.len(),
        t0.elapsed().as_secs_f64(),
        pct(0.5),
        pct(0.9),
        worst.1,
        worst.0.0,
        worst.0.1,
        worst.0.2,
        rows.iter().map(|r| r.1).sum::<f64>() / rows.len() as f64,
        rows.iter().map(|r| r.2).sum::<f64>() / rows.len() as f64,
    );
    if std::env::var_os("ROWS").is_some() {
        for (id, ours, reference) in &rows {
            println!("{id} {ours:.4} {reference:.4} {:.4}", ours / reference);
        }
    }
}
