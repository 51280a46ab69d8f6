//! Time per validity check of `PandaChecker` on MotionBenchMaker's scenes (as
//! `scripts/mbm_to_json.py` converts them): 512 states about the straight line from each of the
//! first 20 problems' start to its goal (each joint jittered by up to ±0.15 rad), checked one at a
//! time (`is_valid`) and eight at a time (`first_invalid`), and the same states without the
//! scene's obstacles; and 100,000 states uniform within VAMP's limits without obstacles.
//!
//! `cargo run --release -p pgvl-panda --example check_speed -- MBM.json`

use std::time::Instant;

use pgvl_panda::PandaChecker;
use pgvl_panda::kinematics::{DOF, VAMP_LIMITS};
use pgvl_plan::{BatchValidityChecker, ValidityChecker};
use pgvl_world::SplitMix64;

#[path = "common/mbm.rs"]
mod mbm;

/// Microseconds per state of `check` over `states`.
fn per_state(states: &[f64], mut check: impl FnMut(&[f64])) -> f64 {
    let t = Instant::now();
    check(states);
    t.elapsed().as_secs_f64() * 1e6 / (states.len() / DOF) as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: check_speed MBM.json")?;
    let file = mbm::read(&path)?;
    let bare = PandaChecker::with_hand(&[], 0.0, 0.065)?.with_limits(VAMP_LIMITS)?;
    let mut rng = SplitMix64::new(3);
    let uniform: Vec<f64> = (0..100_000 * DOF)
        .map(|i| {
            let [lo, hi] = VAMP_LIMITS[i % DOF];
            lo + rng.uniform() * (hi - lo)
        })
        .collect();
    let mut valid = 0;
    let t = per_state(&uniform, |s| s.chunks(DOF).for_each(|q| valid += usize::from(bare.is_valid(q))));
    println!("uniform states, no obstacles: {t:.3} µs per state one at a time ({valid} of 100000 valid)");
    println!(
        "| set | one at a time (µs) | eight at a time (µs) | no obstacles, one at a time (µs) | valid |"
    );
    println!("|---|---|---|---|---|");
    for (name, problems) in &file.sets {
        let mut rng = SplitMix64::new(1);
        let (mut t1, mut t8, mut t0, mut valid, mut n) = (0.0, 0.0, 0.0, 0usize, 0usize);
        for p in problems.iter().take(20) {
            let checker = PandaChecker::with_hand(&p.obstacles, 0.0, 0.065)?.with_limits(VAMP_LIMITS)?;
            let mut states = Vec::with_capacity(512 * DOF);
            for k in 0..512 {
                let t = k as f64 / 511.0;
                for j in 0..DOF {
                    states.push(p.start[j] + t * (p.goal[j] - p.start[j]) + 0.3 * (rng.uniform() - 0.5));
                }
            }
            t1 +=
                per_state(&states, |s| s.chunks(DOF).for_each(|q| valid += usize::from(checker.is_valid(q))));
            let mut found = 0;
            t8 += per_state(&states, |s| {
                s.chunks(8 * DOF).for_each(|g| found += usize::from(checker.first_invalid(g).is_some()))
            });
            std::hint::black_box(found);
            t0 += per_state(&states, |s| {
                s.chunks(DOF).for_each(|q| _ = std::hint::black_box(bare.is_valid(q)))
            });
            n += 1;
        }
        let k = n as f64;
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} | {:.0} % |",
            t1 / k,
            t8 / k,
            t0 / k,
            100.0 * valid as f64 / (512 * n) as f64
        );
    }
    Ok(())
}
