//! RRT-Connect on MotionBenchMaker's Panda problems (as `scripts/mbm_to_json.py` converts VAMP's
//! copy of them), one thread: per problem the planning time, the path, and the path shortcut,
//! written as JSON; per set the solved count and the median and 95th percentile of the times.
//!
//! `cargo run --release -p pgvl-panda --example mbm_plan -- MBM.json OUT.json [REPEATS]`
//!
//! The problems are planned as VAMP plans them: in VAMP's joint limits
//! ([`VAMP_LIMITS`](pgvl_panda::kinematics::VAMP_LIMITS)), the fingers at 0.065 m as the requests
//! hold them, motions checked 1/32 rad apart, 8 states at a time ([`Motions`]), a range of
//! 1 rad; each problem `REPEATS` times
//! (default 1) with seeds 0, 1, ..., the median time kept. The simplification is
//! [`reduce_vertices`] and then [`shortcut`] until `PATIENCE` (default 20) attempts in a row gain
//! nothing. `ONE_BY_ONE=1` checks motions one state at a time instead of in batches.

use std::collections::BTreeMap;
use std::time::Instant;

use pgvl_panda::kinematics::VAMP_LIMITS;
use pgvl_panda::{Motions, PandaChecker};
use pgvl_plan::{
    BoxSpace, RrtConnectConfig, StateSpace, path_length, reduce_vertices, rrt_connect, shortcut,
};
use pgvl_world::SplitMix64;
use serde::Serialize;

#[path = "common/mbm.rs"]
mod mbm;

#[derive(Serialize)]
struct Planned {
    id: usize,
    solved: bool,
    /// Why it was not planned (a start or goal the model refuses), if so.
    refused: Option<String>,
    plan_ns: u64,
    simplify_ns: u64,
    iterations: usize,
    /// Joint-space lengths (radians) of the path as planned and as simplified.
    raw_length: f64,
    length: f64,
    path: Vec<Vec<f64>>,
    raw_path: Vec<Vec<f64>>,
}

/// Random shortcuts in a row without gain that end the simplification, after the greedy
/// vertex reduction.
const PATIENCE: usize = 20;

/// The `p` quantile (0-1) of `v`, by the nearest rank.
fn quantile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

fn median(v: &mut [u64]) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: mbm_plan MBM.json OUT.json [REPEATS] (MBM.json from scripts/mbm_to_json.py)";
    let input = args.next().ok_or(usage)?;
    let output = args.next().ok_or(usage)?;
    let repeats: u64 = args.next().map_or(Ok(1), |a| a.parse())?;
    // `ONE_BY_ONE=1`: motions checked one state at a time, for the comparison.
    let batched = std::env::var_os("ONE_BY_ONE").is_none();
    // Random shortcuts tried in a row without gain before the simplification stops.
    let patience: usize = std::env::var("PATIENCE").map_or(Ok(PATIENCE), |v| v.parse())?;
    let file = mbm::read(&input)?;
    let space = BoxSpace::new(&VAMP_LIMITS);
    let resolution = 1.0 / 32.0;
    let cfg = RrtConnectConfig { range: Some(1.0), resolution, ..RrtConnectConfig::default() };
    let mut out = BTreeMap::new();
    println!(
        "| set | solved | plan median (µs) | plan p95 (µs) | plan + shortcut median (µs) | plan + shortcut p95 (µs) |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, problems) in &file.sets {
        let mut rows = Vec::new();
        for p in problems {
            let checker = PandaChecker::with_hand(&p.obstacles, 0.0, 0.065)?.with_limits(VAMP_LIMITS)?;
            let (mut plan, mut simplify) = (Vec::new(), Vec::new());
            let mut kept = None;
            let mut refused = None;
            for seed in 0..repeats {
                let mut rng = SplitMix64::new(seed);
                let t0 = Instant::now();
                let found = if batched {
                    rrt_connect(&space, &Motions(&checker), &p.start, &p.goal, &cfg, &mut rng)
                } else {
                    rrt_connect(&space, &checker, &p.start, &p.goal, &cfg, &mut rng)
                };
                let t_plan = t0.elapsed().as_nanos() as u64;
                let solution = match found {
                    Ok(s) => s,
                    Err(e) => {
                        refused = Some(e.to_string());
                        break;
                    }
                };
                let Some(solution) = solution else { break };
                let raw = solution.path.clone();
                let mut path = solution.path;
                let t1 = Instant::now();
                if batched {
                    reduce_vertices(&space, &Motions(&checker), &mut path, resolution);
                    shortcut(&space, &Motions(&checker), &mut path, resolution, patience, &mut rng);
                } else {
                    reduce_vertices(&space, &checker, &mut path, resolution);
                    shortcut(&space, &checker, &mut path, resolution, patience, &mut rng);
                }
                simplify.push(t1.elapsed().as_nanos() as u64);
                plan.push(t_plan);
                if kept.is_none() {
                    kept = Some((solution.iterations, raw, path));
                }
            }
            let solved = plan.len() as u64 == repeats;
            let (iterations, raw_path, path) = kept.unwrap_or_default();
            rows.push(Planned {
                id: p.id,
                solved,
                refused,
                plan_ns: if solved { median(&mut plan) } else { 0 },
                simplify_ns: if solved { median(&mut simplify) } else { 0 },
                iterations,
                raw_length: path_length(&space, &raw_path),
                length: path_length(&space, &path),
                path,
                raw_path,
            });
        }
        let solved: Vec<&Planned> = rows.iter().filter(|r| r.solved).collect();
        let mut plan: Vec<f64> = solved.iter().map(|r| r.plan_ns as f64 / 1e3).collect();
        let mut both: Vec<f64> = solved.iter().map(|r| (r.plan_ns + r.simplify_ns) as f64 / 1e3).collect();
        println!(
            "| {name} | {}/{} | {:.1} | {:.1} | {:.1} | {:.1} |",
            solved.len(),
            rows.len(),
            quantile(&mut plan, 0.5),
            quantile(&mut plan, 0.95),
            quantile(&mut both, 0.5),
            quantile(&mut both, 0.95)
        );
        out.insert(name.clone(), rows);
    }
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    let json = serde_json::json!({
        "planner": "pgvl rrt_connect",
        "cpu": cpu,
        "repeats": repeats,
        "resolution": resolution,
        "range": 1.0,
        "dim": space.dim(),
        "sets": out,
    });
    std::fs::write(&output, serde_json::to_string(&json)?)?;
    Ok(())
}
