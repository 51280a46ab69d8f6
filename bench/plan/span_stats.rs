//! How many states `motion_valid_certified` tests per motion, against the states it answers for
//! (`cargo run --release -p pgvl-plan-bench --bin span_stats -- [PROBLEMS.json]`): RRT-Connect on
//! every problem of the set, with a counting wrapper around the arm's checker.

use std::cell::Cell;

use pgvl_plan::arm::{ArmBatchChecker, ProblemSet, ProblemSetConfig, random_problems};
use pgvl_plan::{
    BoxSpace, Certified, RrtConnectConfig, SpanChecker, StateSpace, ValidityChecker, rrt_connect,
};
use pgvl_world::{PlanarArm, SplitMix64};

struct Counting<'a> {
    inner: &'a ArmBatchChecker,
    calls: Cell<usize>,
    lanes: Cell<usize>,
    motions: Cell<usize>,
    first_invalid: Cell<usize>,
    last_step: Cell<[u64; 3]>,
}

impl ValidityChecker for Counting<'_> {
    fn is_valid(&self, q: &[f64]) -> bool {
        self.inner.is_valid(q)
    }
}

impl SpanChecker for Counting<'_> {
    fn valid_spans<const N: usize>(&self, states: [&[f64]; N], step: &[f64]) -> [Option<f64>; N] {
        self.calls.set(self.calls.get() + 1);
        self.lanes.set(self.lanes.get() + N);
        let key = [step[0].to_bits(), step[1].to_bits(), step[2].to_bits()];
        let out = self.inner.valid_spans(states, step);
        if key != self.last_step.get() {
            self.motions.set(self.motions.get() + 1);
            self.last_step.set(key);
            if out[0].is_none() {
                self.first_invalid.set(self.first_invalid.get() + 1);
            }
        }
        out
    }
    fn certificate_len(&self) -> usize {
        self.inner.certificate_len()
    }
    fn certify(&self, q: &[f64], step: &[f64], certificate: &mut [f64]) -> Option<f64> {
        self.calls.set(self.calls.get() + 1);
        self.lanes.set(self.lanes.get() + 1);
        self.motions.set(self.motions.get() + 1);
        self.last_step.set([step[0].to_bits(), step[1].to_bits(), step[2].to_bits()]);
        let out = self.inner.certify(q, step, certificate);
        if out.is_none() {
            self.first_invalid.set(self.first_invalid.get() + 1);
        }
        out
    }
    fn span_of(&self, certificate: &[f64], step: &[f64]) -> Option<f64> {
        self.inner.span_of(certificate, step)
    }
}

fn main() {
    let arm = PlanarArm::three_link();
    let set = match std::env::args().nth(1) {
        Some(path) => serde_json::from_str::<ProblemSet>(&std::fs::read_to_string(path).unwrap()).unwrap(),
        None => random_problems(&arm, &ProblemSetConfig::default()).unwrap(),
    };
    let space = BoxSpace::new(&arm.joint_limits);
    let cfg = RrtConnectConfig { resolution: set.motion_resolution, ..RrtConnectConfig::default() };
    let (mut calls, mut lanes, mut iterations, mut motions, mut end_invalid) = (0, 0, 0, 0, 0);
    for p in &set.problems {
        let circles = p.circles().unwrap();
        let inner = ArmBatchChecker::new(&arm, &circles).unwrap();
        let c = Counting {
            inner: &inner,
            calls: Cell::new(0),
            lanes: Cell::new(0),
            motions: Cell::new(0),
            first_invalid: Cell::new(0),
            last_step: Cell::new([0; 3]),
        };
        let mut rng = SplitMix64::new(0);
        let s = rrt_connect(&space, &Certified::new(&c), &p.start, &p.goal, &cfg, &mut rng).unwrap().unwrap();
        calls += c.calls.get();
        lanes += c.lanes.get();
        iterations += s.iterations;
        motions += c.motions.get();
        end_invalid += c.first_invalid.get();
    }
    let n = set.problems.len() as f64;
    println!(
        "per problem: {:.1} samples, {:.1} motions ({:.1} with an invalid end), {:.1} valid_spans calls, {:.1} lanes; dim {}",
        iterations as f64 / n,
        motions as f64 / n,
        end_invalid as f64 / n,
        calls as f64 / n,
        lanes as f64 / n,
        space.dim()
    );
}
