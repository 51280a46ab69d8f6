//! `pgvl generate <world>`: the datasets of one world, from its entry in `pgvl_experiment`.

use anyhow::Context;
use pgvl_experiment::fs::write_atomic;
use pgvl_experiment::{WorldEntry, WorldVisitor};

use crate::GenerateArgs;
use crate::output::{OutKind, OutPath, Staging};
use crate::progress::Bar;

/// What is worth saying about a split beyond its sizes: expert steps that touched an obstacle,
/// episodes redrawn because the planner found no path.
fn split_notes(s: &pgvl_data::SplitReport) -> String {
    let mut notes = Vec::new();
    if s.redraws > 0 {
        notes.push(format!("{} episodes redrawn, the planner finding no path", s.redraws));
    }
    if s.collisions > 0 {
        notes.push(format!("{} expert steps touched an obstacle", s.collisions));
    }
    if notes.is_empty() { String::new() } else { format!("  ({})", notes.join("; ")) }
}

/// Runs `pgvl generate`.
pub(crate) fn run(args: GenerateArgs, quiet: bool) -> anyhow::Result<()> {
    struct Run(GenerateArgs, bool);
    impl WorldVisitor for Run {
        type Output = anyhow::Result<()>;
        fn visit<W: WorldEntry>(self) -> Self::Output {
            run_world::<W>(self.0, self.1)
        }
    }
    let world = args.world.clone();
    pgvl_experiment::visit(&world, Run(args, quiet))?
}

fn run_world<C: WorldEntry>(args: GenerateArgs, quiet: bool) -> anyhow::Result<()> {
    let mut sets = args.layers.sets.clone();
    if let Some(sim) = args.sim {
        sets.push(C::sim_set(sim.name(), "")?);
    }
    let cfg = C::resolve(args.layers.config.as_deref(), &sets, args.seed)?;
    if args.print_config {
        print!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let config_input = args.layers.config.as_deref().map(|c| ("--config", c));
    let out = OutPath::claim("--out", &args.out, OutKind::Folder, config_input.as_slice(), args.force)?;
    let staging = Staging::new(&out)?;
    let report = {
        let bar = Bar::new(quiet);
        cfg.generate(staging.path(), &bar)?
    };
    let json = serde_json::to_string_pretty(&cfg)? + "\n";
    write_atomic(&staging.path().join("config.json"), json.as_bytes()).context("writing config.json")?;
    staging.commit().with_context(|| format!("moving the outputs into {}", args.out.display()))?;

    if !quiet {
        for s in &report.splits {
            eprintln!(
                "  {:<5} {:>7} episodes {:>8} {} {:>8.1} MB {:>7.3} s{}",
                s.split,
                s.episodes,
                s.steps,
                if s.episodes == 0 { "images" } else { "steps " },
                s.bytes as f64 / 1e6,
                s.seconds,
                split_notes(s)
            );
        }
    }
    let episodes: usize = report.splits.iter().map(|s| s.episodes).sum();
    let steps: usize = report.splits.iter().filter(|s| s.episodes > 0).map(|s| s.steps).sum();
    let images: usize = report.splits.iter().filter(|s| s.episodes == 0).map(|s| s.steps).sum();
    let bytes: u64 = report.splits.iter().map(|s| s.bytes).sum();
    println!(
        "generated {} datasets in {}: {episodes} episodes, {steps} steps, {images} autoencoder images; {} files ({:.1} MB) in {:.2} s",
        C::NAME,
        args.out.display(),
        report.splits.len() + 1,
        bytes as f64 / 1e6,
        report.seconds
    );
    Ok(())
}
