//! Nanoseconds per state of each arm checker on random states of the generated problems
//! (`cargo run --release -p pgvl-plan --example check_cost`), and how many states and motions
//! RRT-Connect checks per problem.

use std::cell::Cell;
use std::hint::black_box;
use std::time::Instant;

use pgvl_plan::arm::{ArmBatchChecker, ArmChecker, ProblemSetConfig, random_problems};
use pgvl_plan::{BatchValidityChecker, BoxSpace, RrtConnectConfig, StateSpace, ValidityChecker, rrt_connect};
use pgvl_world::{PlanarArm, SplitMix64};

struct Counting<'a>(&'a ArmBatchChecker, Cell<usize>);
impl ValidityChecker for Counting<'_> {
    fn is_valid(&self, q: &[f64]) -> bool {
        self.1.set(self.1.get() + 1);
        self.0.is_valid(q)
    }
}

fn main() {
    let arm = PlanarArm::three_link();
    let set = random_problems(&arm, &ProblemSetConfig { count: 200, ..ProblemSetConfig::default() }).unwrap();
    let space = BoxSpace::new(&arm.joint_limits);
    let mut rng = SplitMix64::new(0);
    let mut states = vec![0.0; 3 * 4096];
    for s in states.chunks_mut(3) {
        space.sample(&mut rng, s);
    }
    let (mut t_world, mut t_fast, mut t_batch, mut n) = (0.0, 0.0, 0.0, 0usize);
    let mut checks = Vec::new();
    for p in &set.problems {
        let circles = p.circles().unwrap();
        let world = ArmChecker { arm: &arm, circles: &circles };
        let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
        let t0 = Instant::now();
        let a = states.chunks(3).filter(|s| world.is_valid(black_box(s))).count();
        t_world += t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let b = states.chunks(3).filter(|s| fast.is_valid(black_box(s))).count();
        t_fast += t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let mut c = 0;
        for chunk in states.chunks(3 * pgvl_plan::arm::LANES) {
            c += fast.first_invalid(black_box(chunk)).is_none() as usize;
        }
        t_batch += t0.elapsed().as_secs_f64();
        black_box((a, b, c));
        n += states.len() / 3;
        let counting = Counting(&fast, Cell::new(0));
        let cfg = RrtConnectConfig::default();
        let mut rng = SplitMix64::new(0);
        rrt_connect(&space, &counting, &p.start, &p.goal, &cfg, &mut rng).unwrap().unwrap();
        checks.push(counting.1.get());
    }
    checks.sort();
    println!(
        "ns per state: ArmChecker {:.1}, ArmBatchChecker one by one {:.1}, first_invalid on groups of LANES {:.1}",
        t_world / n as f64 * 1e9,
        t_fast / n as f64 * 1e9,
        t_batch / n as f64 * 1e9
    );
    println!(
        "validity checks per problem: median {}, mean {}",
        checks[100],
        checks.iter().sum::<usize>() / 200
    );
}
