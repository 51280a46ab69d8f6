//! `pgvl bench`: speed, measured and printed as a table.

use crate::stdout::{errln, outln};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use pgvl_experiment::WorldConfig;
use pgvl_world::{ReacherConfig, World};
use rayon::prelude::*;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Images per second of `world`'s renderer over `n` random scenes: one thread, or all of
/// rayon's threads.
fn render_rate<W: World>(world: &W, n: usize, threads_all: bool) -> anyhow::Result<f64> {
    let hw = world.spec().image_len();
    let t0 = Instant::now();
    let checksum: u64 = if threads_all {
        (0..n)
            .into_par_iter()
            .with_min_len(1024)
            .map_init(
                || (world.clone(), vec![0u8; hw]),
                |(w, img), i| {
                    w.sample_scene(i as u64);
                    w.render(img).map(|()| u64::from(img[hw / 2]))
                },
            )
            .try_reduce(|| 0, |a, b| Ok(a + b))?
    } else {
        let (mut w, mut img) = (world.clone(), vec![0u8; hw]);
        let mut sum = 0u64;
        for i in 0..n {
            w.sample_scene(i as u64);
            w.render(&mut img)?;
            sum += u64::from(img[hw / 2]);
        }
        sum
    };
    std::hint::black_box(checksum);
    Ok(n as f64 / t0.elapsed().as_secs_f64())
}

/// Runs `pgvl bench generate`.
pub(crate) fn generate(
    world: String,
    repeats: usize,
    dir: Option<PathBuf>,
    quiet: bool,
) -> anyhow::Result<()> {
    let plugin = pgvl_experiment::plugin(&world)?;
    generate_world(&*plugin.default_config(), repeats, dir, quiet)?;
    if plugin.info().sim_key.is_some() { simulators() } else { Ok(()) }
}

/// The reacher's simulators: control steps per second, one thread.
fn simulators() -> anyhow::Result<()> {
    let cfg = ReacherConfig::default();
    let w = pgvl_experiment::worlds::reacher_world(&cfg)?;
    outln!("| simulator (1 thread, 2000 episodes × 50 control steps) | control steps/s |");
    outln!("|---|---|");
    outln!("| kinematic | {:.0} |", step_rate(&w, 2000, 50)?);
    if pgvl_mujoco::AVAILABLE {
        let mut cfg = cfg;
        cfg.sim.kind = pgvl_world::SimKind::Mujoco;
        let m = pgvl_experiment::worlds::reacher_world(&cfg)?;
        outln!("| mujoco ({} physics steps each) | {:.0} |", cfg.sim.substeps, step_rate(&m, 2000, 50)?);
    } else {
        outln!("| mujoco | (build with --features mujoco) |");
    }
    Ok(())
}

/// Control steps per second of `world` on one thread: `episodes` random starts, each given
/// `steps` actions of a fixed pseudo-random sequence within the step limit.
fn step_rate<W: World>(world: &W, episodes: usize, steps: usize) -> anyhow::Result<f64> {
    let mut w = world.clone();
    let du = w.spec().action_dim;
    let mut rng = pgvl_world::SplitMix64::new(1);
    let actions: Vec<f32> = (0..steps * du).map(|_| (rng.uniform() * 0.3 - 0.15) as f32).collect();
    let t0 = Instant::now();
    let mut checksum = 0.0f64;
    for e in 0..episodes {
        w.reset(e as u64)?;
        for u in actions.chunks(du) {
            checksum += f64::from(w.step(u)?.x[0]);
        }
    }
    std::hint::black_box(checksum);
    Ok((episodes * steps) as f64 / t0.elapsed().as_secs_f64())
}

fn generate_world(
    cfg: &dyn WorldConfig,
    repeats: usize,
    dir: Option<PathBuf>,
    quiet: bool,
) -> anyhow::Result<()> {
    let repeats = repeats.max(1);
    let name = cfg.info().name;
    let world = cfg.world()?;
    let side = cfg.image_side();
    let base = dir.unwrap_or_else(std::env::temp_dir).join(format!("pgvl-bench-{}", std::process::id()));
    let splits = cfg.dataset().splits;
    outln!(
        "pgvl bench generate {}: paper scale (plan {} + demo {} episodes, auto {} images, test {} episodes), {} threads",
        name,
        splits.plan.episodes,
        splits.demo.episodes,
        splits.auto.images,
        splits.test.episodes,
        rayon::current_num_threads()
    );
    outln!("| run | plan s | demo s | auto s | test s | total wall s | MB written |");
    outln!("|---|---|---|---|---|---|---|");
    let mut totals = Vec::new();
    for r in 0..repeats {
        std::fs::create_dir_all(&base).with_context(|| format!("creating {}", base.display()))?;
        let t0 = Instant::now();
        let report = cfg.generate_shard(&base, pgvl_data::Shard::WHOLE, &crate::progress::Bar::new(true))?;
        let wall = t0.elapsed().as_secs_f64();
        let mb: u64 = report.splits.iter().map(|s| s.bytes).sum();
        let s: Vec<String> = report.splits.iter().map(|s| format!("{:.3}", s.seconds)).collect();
        outln!("| {} | {} | {wall:.3} | {:.1} |", r + 1, s.join(" | "), mb as f64 / 1e6);
        totals.push(wall);
        std::fs::remove_dir_all(&base).ok();
    }
    outln!("median total wall time: {:.3} s over {repeats} runs", median(totals));
    if !quiet {
        errln!("measuring the renderer...");
    }
    let images = cfg.bench_images();
    outln!("| renderer ({name} {side}×{side}) | images/s |");
    outln!("|---|---|");
    outln!("| 1 thread | {:.0} |", render_rate(&world, images, false)?);
    outln!("| {} threads | {:.0} |", rayon::current_num_threads(), render_rate(&world, images, true)?);
    Ok(())
}

/// Runs `pgvl bench train`: one JSON line per world, network and thread count. Without `--data`
/// it generates a small grid and a small reacher dataset in a temporary folder and measures both.
pub(crate) fn train(
    data: Option<PathBuf>,
    threads: Option<usize>,
    alternate: Option<usize>,
    warmup: usize,
    steps: usize,
    nets: &[pgvl_learn::BenchNet],
) -> anyhow::Result<()> {
    let tmp = std::env::temp_dir().join(format!("pgvl-bench-train-{}", std::process::id()));
    let folders = match data {
        Some(d) => vec![d],
        None => {
            let (grid, reacher) = (tmp.join("grid"), tmp.join("reacher"));
            for dir in [&grid, &reacher] {
                std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            }
            // (world, plan, demo, auto, test): small datasets of the paper's two worlds.
            for (dir, (world, plan, demo, auto, test)) in
                [(&grid, ("grid", 2000, 500, 5000, 10)), (&reacher, ("reacher", 300, 200, 3000, 10))]
            {
                let mut cfg = pgvl_experiment::plugin(world)?.default_config();
                let s = cfg.splits_mut();
                (s.plan.episodes, s.demo.episodes, s.auto.images, s.test.episodes) = (plan, demo, auto, test);
                cfg.generate_shard(dir, pgvl_data::Shard::WHOLE, &crate::progress::Bar::new(true))?;
            }
            vec![grid, reacher]
        }
    };
    let counts = match threads {
        Some(n) => vec![n],
        None => vec![1, 2],
    };
    let result = (|| -> anyhow::Result<()> {
        for data in &folders {
            for line in pgvl_learn::bench_train(data, &counts, alternate, warmup, steps.max(1), nets)? {
                outln!("{}", serde_json::to_string(&line)?);
            }
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&tmp);
    result
}
