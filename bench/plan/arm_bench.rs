//! Times RRT-Connect on a generated set of arm problems with each way of checking motions
//! (`cargo run --release -p pgvl-plan-bench --bin arm_bench -- [COUNT] [REPEATS]`): the median over
//! problems of the planning time, per repeat, for `ArmChecker` (the world's `PlanarArm::is_valid`),
//! and `solve_with` scalar and batched. Runs interleave, so machine load hits them alike.
//! `ONLY=scalar|batched|certified` times one checker; `ONLY=isa` the batched and certified
//! planners' portable builds against the ones picked for this CPU. `PORTABLE=1` runs the portable
//! builds only (valgrind 3.19 cannot decode some of the AVX2 build's instructions, so instruction
//! counts with `cachegrind` need it).

use std::time::Instant;

use pgvl_plan::arm::{
    ArmBatchChecker, ArmChecker, CheckerKind, ProblemSet, ProblemSetConfig, random_problems, solve_with,
};
use pgvl_plan::{Batched, BoxSpace, Certified, RrtConnectConfig, rrt_connect};
use pgvl_world::{PlanarArm, SplitMix64};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    if std::env::var("PORTABLE").is_ok_and(|v| v == "1") {
        pgvl_plan::with_portable_builds(run)
    } else {
        run()
    }
}

fn run() {
    let mut args = std::env::args().skip(1).map(|a| a.parse::<usize>().expect("a number"));
    let count = args.next().unwrap_or(200);
    let repeats = args.next().unwrap_or(3);
    let arm = PlanarArm::three_link();
    // PROBLEMS=file.json reads a `pgvl problems` file instead of generating the set.
    let set = match std::env::var("PROBLEMS") {
        Ok(path) => serde_json::from_str::<ProblemSet>(&std::fs::read_to_string(path).unwrap()).unwrap(),
        Err(_) => random_problems(&arm, &ProblemSetConfig { count, ..ProblemSetConfig::default() }).unwrap(),
    };
    let cfg = RrtConnectConfig { resolution: set.motion_resolution, ..RrtConnectConfig::default() };
    let space = BoxSpace::new(&arm.joint_limits);
    if std::env::var("ONLY").as_deref() == Ok("isa") {
        // The batched and the certified planner's portable builds against the ones picked for
        // this CPU (AVX2 where it has it: the checker's `first_invalid`, the certified motion
        // check; the scalar planner has one build), alternating problem by problem in one
        // process, so that the machine's drifting speed hits both alike.
        for kind in [CheckerKind::Batched, CheckerKind::Certified] {
            let (mut portable, mut dispatched) = (Vec::new(), Vec::new());
            for r in 0..repeats as u64 {
                for p in &set.problems {
                    let circles = p.circles().unwrap();
                    // Which build goes first alternates with the seed.
                    for portable_run in [r % 2 == 0, r % 2 == 1] {
                        let time_one = || {
                            let c = ArmBatchChecker::new(&arm, &circles).unwrap();
                            let mut rng = SplitMix64::new(r);
                            let (s, g) = (&p.start, &p.goal);
                            let t0 = Instant::now();
                            let found = match kind {
                                CheckerKind::Batched => {
                                    rrt_connect(&space, &Batched(&c), s, g, &cfg, &mut rng)
                                }
                                _ => rrt_connect(&space, &Certified::new(&c), s, g, &cfg, &mut rng),
                            };
                            let t = t0.elapsed().as_secs_f64() * 1e3;
                            found.unwrap().unwrap();
                            t
                        };
                        if portable_run {
                            portable.push(pgvl_plan::with_portable_builds(time_one))
                        } else {
                            dispatched.push(time_one())
                        }
                    }
                }
            }
            let (a, b) = (median(portable), median(dispatched));
            println!(
                "{kind:?} planner, median over problems and {repeats} seeds: portable {a:.4} ms, dispatched {b:.4} ms ({:.3}x)",
                b / a
            );
        }
        return;
    }
    if let Ok(kind) = std::env::var("ONLY") {
        // For profiling and A/B runs: one checker, the raw planner; each problem on seeds
        // 0..repeats (a problem planned twice on one seed lets the branch predictor learn it, which
        // a benchmark must not), the median over all runs.
        let kind = match kind.as_str() {
            "scalar" => CheckerKind::Scalar,
            "batched" => CheckerKind::Batched,
            _ => CheckerKind::Certified,
        };
        let t: Vec<f64> = (0..repeats as u64)
            .flat_map(|r| set.problems.iter().map(move |p| (r, p)))
            .map(|(r, p)| solve_with(&arm, p, &cfg, false, r, kind).time_ms)
            .collect();
        println!("{kind:?}: median over problems and {repeats} seeds {:.4} ms", median(t));
        return;
    }
    for r in 0..repeats as u64 {
        let mut world = Vec::new();
        for p in &set.problems {
            let t0 = Instant::now();
            let circles = p.circles().unwrap();
            let checker = ArmChecker { arm: &arm, circles: &circles };
            let mut rng = SplitMix64::new(r);
            rrt_connect(&space, &checker, &p.start, &p.goal, &cfg, &mut rng).unwrap().unwrap();
            world.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let mut line = format!("repeat {r}: ArmChecker {:.4} ms", median(world));
        for kind in [CheckerKind::Scalar, CheckerKind::Batched, CheckerKind::Certified] {
            for simplify in [false, true] {
                let t: Vec<f64> = set
                    .problems
                    .iter()
                    .map(|p| solve_with(&arm, p, &cfg, simplify, r, kind).time_ms)
                    .collect();
                line += &format!(", {kind:?}{} {:.4} ms", if simplify { "+shortcut" } else { "" }, median(t));
            }
        }
        println!("{line}");
    }
}
