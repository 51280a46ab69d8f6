//! Path length after shortcutting against a reference optimum
//! (`cargo run --release -p pgvl-plan-bench --bin path_quality -- [COUNT] [SPACING] [SEEDS] [PATIENCE]`;
//! `PROBLEMS=file.json` reads a `pgvl problems` file instead of generating one with seed 0).
//!
//! For each problem: `solve(.., simplify = true, seed = id)` (what `pgvl plan --shortcut` does;
//! `CLI_SEED=s` plans on `derive_seed(s, id)` instead, the seed of `pgvl plan --seed s`; `OURS_*`
//! below pick other planners), and [`reference_path`]: the shortest of a lattice search (spacing `SPACING` rad, then
//! shortcut) and `SEEDS` RRT-Connect runs, every shortcut run with `PATIENCE` failures in a row.
//! The reference is an upper bound of the true optimum, so the ratios printed are lower bounds
//! of the ratios to the optimum. Prints the mean, median, p90 and worst ratio.

use std::time::Instant;

use pgvl_plan::arm::{
    ArmBatchChecker, CheckerKind, ProblemSet, ProblemSetConfig, ShortestConfig, random_problems,
    solve_best_of, solve_shortest,
};
use pgvl_plan::reference::{ReferenceConfig, reference_path};
use pgvl_plan::{Batched, BoxSpace, RrtConnectConfig, path_length, path_valid, rrt_connect, shortcut};
use pgvl_world::{PlanarArm, SplitMix64, derive_seed};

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
    // OURS_SHORTEST=1: our side is `solve_shortest` (what `pgvl plan --shortest` runs), its
    // settings from OURS_RUNS (default 8), OURS_LATTICE (0.3,0.2; 0 for none), OURS_POLISH
    // (500), OURS_LATTICE_SHORTCUTS (4).
    let shortest = std::env::var_os("OURS_SHORTEST").map(|_| {
        let var = |name: &str| std::env::var(name).ok().map(|v| v.parse::<f64>().unwrap());
        let d = ShortestConfig::default();
        ShortestConfig {
            runs: var("OURS_RUNS").map_or(d.runs, |v| v as usize),
            lattice: std::env::var("OURS_LATTICE").map_or(d.lattice.clone(), |v| {
                v.split(',').map(|x| x.parse::<f64>().unwrap()).filter(|&x| x > 0.0).collect()
            }),
            polish: var("OURS_POLISH").map_or(d.polish, |v| v as usize),
            lattice_shortcuts: var("OURS_LATTICE_SHORTCUTS").map_or(d.lattice_shortcuts, |v| v as usize),
        }
    });
    let times = std::sync::Mutex::new(Vec::<f64>::new());
    let cli_seed: Option<u64> = std::env::var("CLI_SEED").ok().map(|v| v.parse().unwrap());
    let seed_of = |id: u64| cli_seed.map_or(id, |s| derive_seed(s, id));
    let ours_patience: Option<usize> = std::env::var("OURS_PATIENCE").ok().map(|v| v.parse().unwrap());
    // REFERENCE=file: the reference lengths are read from it when it exists (lines `id length`),
    // else computed and written to it, so that several variants of ours share one reference.
    let cache_path = std::env::var("REFERENCE").ok();
    let cached: Option<std::collections::HashMap<u64, f64>> =
        cache_path.as_ref().and_then(|p| std::fs::read_to_string(p).ok()).map(|text| {
            text.lines()
                .map(|l| {
                    let mut it = l.split_whitespace();
                    (it.next().unwrap().parse().unwrap(), it.next().unwrap().parse().unwrap())
                })
                .collect()
        });
    let t0 = Instant::now();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rows: Vec<(u64, f64, f64)> = Vec::new();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (arm, space, cfg, reference, cached) = (&arm, &space, &cfg, &reference, &cached);
                let (times, shortest, seed_of) = (&times, &shortest, &seed_of);
                scope.spawn(move || {
                    let mut out = Vec::new();
                    for p in problems.iter().skip(t).step_by(threads) {
                        let ours = match ours_patience {
                            None if shortest.is_some() => {
                                let o = solve_shortest(
                                    arm,
                                    p,
                                    cfg,
                                    seed_of(p.id),
                                    CheckerKind::Certified,
                                    shortest.as_ref().unwrap(),
                                );
                                times.lock().unwrap().push(o.time_ms);
                                o.path_length.expect("solved")
                            }
                            None => {
                                solve_best_of(arm, p, cfg, true, seed_of(p.id), CheckerKind::Certified, runs)
                                    .path_length
                                    .expect("solved")
                            }
                            Some(patience) => {
                                // `solve`'s steps with another shortcut patience.
                                let circles = p.circles().unwrap();
                                let checker = ArmBatchChecker::new(arm, &circles).unwrap();
                                let mut rng = SplitMix64::new(p.id);
                                let mut path =
                                    rrt_connect(space, &Batched(&checker), &p.start, &p.goal, cfg, &mut rng)
                                        .unwrap()
                                        .unwrap()
                                        .path;
                                let res = cfg.resolution;
                                shortcut(space, &Batched(&checker), &mut path, res, patience, &mut rng)
                            }
                        };
                        let best = match cached.as_ref().and_then(|c| c.get(&p.id)) {
                            Some(&len) => len,
                            None => {
                                let circles = p.circles().unwrap();
                                let checker = ArmBatchChecker::new(arm, &circles).unwrap();
                                let best = reference_path(space, &checker, &p.start, &p.goal, reference)
                                    .expect("a reference");
                                assert!(path_valid(space, &checker, &best, reference.resolution));
                                path_length(space, &best)
                            }
                        };
                        out.push((p.id, ours, best));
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
    if let (Some(path), None) = (&cache_path, &cached) {
        let text: String = rows.iter().map(|(id, _, len)| format!("{id} {len:.17}\n")).collect();
        std::fs::write(path, text).unwrap();
    }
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
    let mut ms = times.into_inner().unwrap();
    if !ms.is_empty() {
        ms.sort_by(f64::total_cmp);
        println!(
            "our time_ms (two problems at a time): median {:.1}, max {:.1}",
            ms[ms.len() / 2],
            ms[ms.len() - 1]
        );
    }
    if std::env::var_os("ROWS").is_some() {
        for (id, ours, reference) in &rows {
            println!("{id} {ours:.4} {reference:.4} {:.4}", ours / reference);
        }
    }
}
