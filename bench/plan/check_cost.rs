//! Nanoseconds per state of each arm checker on random states of the generated problems
//! (`cargo run --release -p pgvl-plan-bench --bin check_cost`), the span checks also in their
//! AVX2 build (on a CPU with AVX2), and how many states and motions RRT-Connect checks per
//! problem.

use std::cell::Cell;
use std::hint::black_box;
use std::time::Instant;

use pgvl_plan::arm::{ArmBatchChecker, ArmChecker, ProblemSetConfig, random_problems};
use pgvl_plan::{
    BatchValidityChecker, BoxSpace, RrtConnectConfig, SpanChecker, StateSpace, ValidityChecker, rrt_connect,
};
use pgvl_world::{PlanarArm, SplitMix64};

/// Seconds for `valid_spans` over `states` one, two and four at a time.
#[inline(always)]
fn span_times(fast: &ArmBatchChecker, states: &[f64], step: &[f64]) -> [f64; 3] {
    let t0 = Instant::now();
    let mut d = 0.0;
    for s in states.chunks(3) {
        let [x] = fast.valid_spans([black_box(s)], step);
        d += x.unwrap_or(0.0);
    }
    let t1 = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    for s in states.chunks(6) {
        let [x, y] = fast.valid_spans([black_box(&s[..3]), black_box(&s[3..])], step);
        d += x.unwrap_or(0.0) + y.unwrap_or(0.0);
    }
    let t2 = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    for s in states.chunks(12) {
        let r = fast.valid_spans([black_box(&s[..3]), &s[3..6], &s[6..9], &s[9..]], step);
        d += r.iter().map(|x| x.unwrap_or(0.0)).sum::<f64>();
    }
    black_box(d);
    [t1, t2, t0.elapsed().as_secs_f64()]
}

/// Seconds for `valid_spans` over `states` one and two at a time, each call waiting for the
/// last one's answer (as the calls of one motion check do): latency rather than throughput.
#[inline(always)]
fn span_latencies(fast: &ArmBatchChecker, states: &[f64], step: &[f64]) -> [f64; 2] {
    // Adding 1e-300 × the last span changes no coordinate, but the CPU cannot know that.
    let t0 = Instant::now();
    let mut dep = 0.0;
    for s in states.chunks(3) {
        let q = [s[0] + dep, s[1], s[2]];
        let [x] = fast.valid_spans([&q], step);
        dep = x.unwrap_or(1.0) * 1e-300;
    }
    let t1 = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    for s in states.chunks(6) {
        let (q, r) = ([s[0] + dep, s[1], s[2]], [s[3] + dep, s[4], s[5]]);
        let [x, y] = fast.valid_spans([&q, &r], step);
        dep = (x.unwrap_or(1.0) + y.unwrap_or(1.0)) * 1e-300;
    }
    black_box(dep);
    [t1, t0.elapsed().as_secs_f64()]
}

/// [`span_latencies`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn span_latencies_avx2(fast: &ArmBatchChecker, states: &[f64], step: &[f64]) -> [f64; 2] {
    span_latencies(fast, states, step)
}

/// [`span_times`] compiled for AVX2, as the certified planner's motion checks are.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn span_times_avx2(fast: &ArmBatchChecker, states: &[f64], step: &[f64]) -> [f64; 3] {
    span_times(fast, states, step)
}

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
    let mut t_span = [0.0; 3];
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))]
    let mut t_span_avx2 = [0.0; 3];
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))]
    let mut t_latency_avx2 = [0.0; 2];
    let step = [0.012, -0.009, 0.011];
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
        for (k, t) in span_times(&fast, &states, &step).iter().enumerate() {
            t_span[k] += t;
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            for (k, t) in unsafe { span_times_avx2(&fast, &states, &step) }.iter().enumerate() {
                t_span_avx2[k] += t;
            }
            // SAFETY: the CPU has AVX2.
            for (k, t) in unsafe { span_latencies_avx2(&fast, &states, &step) }.iter().enumerate() {
                t_latency_avx2[k] += t;
            }
        }
        black_box((a, b, c));
        n += states.len() / 3;
        let counting = Counting(&fast, Cell::new(0));
        let cfg = RrtConnectConfig::default();
        let mut rng = SplitMix64::new(0);
        rrt_connect(&space, &counting, &p.start, &p.goal, &cfg, &mut rng).unwrap().unwrap();
        checks.push(counting.1.get());
    }
    checks.sort();
    for (build, t) in [("portable", t_span), ("AVX2", t_span_avx2)] {
        if t[0] > 0.0 {
            println!(
                "ns per valid_spans call ({build} build): one state {:.1}, two states {:.1}, four states {:.1}",
                t[0] / n as f64 * 1e9,
                t[1] / n as f64 * 2e9,
                t[2] / n as f64 * 4e9
            );
        }
    }
    if t_latency_avx2[0] > 0.0 {
        println!(
            "ns per valid_spans call waiting for the last one (AVX2 build): one state {:.1}, two states {:.1}",
            t_latency_avx2[0] / n as f64 * 1e9,
            t_latency_avx2[1] / n as f64 * 2e9
        );
    }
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
