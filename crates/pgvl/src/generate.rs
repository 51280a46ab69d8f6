//! `pgvl generate <world>`: the datasets of one world, from its entry in `pgvl_experiment`.

use crate::stdout::{errln, out, outln};
use anyhow::Context;
use pgvl_experiment::fs::write_atomic;

use crate::output::{FolderKind, OutKind, OutPath, Staging};
use crate::progress::Bar;
use crate::{BadInput, GenerateArgs, MergeArgs};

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
    let plugin = pgvl_experiment::plugin(&args.world)?;
    let mut sets = args.layers.sets.clone();
    if let Some(sim) = args.sim {
        sets.push(plugin.sim_set(sim.name(), "")?);
    }
    let cfg = plugin.resolve(args.layers.config.as_deref(), &sets, args.seed)?;
    if args.print_config {
        out!("{}", cfg.to_toml()?);
        return Ok(());
    }
    let config_input = args.layers.config.as_deref().map(|c| ("--config", c));
    let out = OutPath::claim(
        "--out",
        &args.out,
        OutKind::Folder(FolderKind::Dataset),
        config_input.as_slice(),
        args.force,
    )?;
    let staging = Staging::new(&out)?;
    let shard = args.shard.unwrap_or(pgvl_data::Shard::WHOLE);
    let report = {
        let bar = Bar::new(quiet);
        cfg.generate_shard(staging.path(), shard, &bar)?
    };
    let json = cfg.to_json(true)?;
    write_atomic(&staging.path().join("config.json"), json.as_bytes()).context("writing config.json")?;
    staging.commit().with_context(|| format!("moving the outputs into {}", args.out.display()))?;

    if !quiet {
        for s in &report.splits {
            errln!(
                "  {:<5} {:>7} episodes {:>8} {} {:>8.1} MB {:>7.3} s{}",
                s.split,
                s.episodes,
                s.steps,
                if s.split == "auto" { "images" } else { "steps " },
                s.bytes as f64 / 1e6,
                s.seconds,
                split_notes(s)
            );
        }
    }
    let episodes: usize = report.splits.iter().map(|s| s.episodes).sum();
    let steps: usize = report.splits.iter().filter(|s| s.split != "auto").map(|s| s.steps).sum();
    let images: usize = report.splits.iter().filter(|s| s.split == "auto").map(|s| s.steps).sum();
    let bytes: u64 = report.splits.iter().map(|s| s.bytes).sum();
    let what = if shard.is_part() { format!("shard {shard} of the ") } else { String::new() };
    outln!(
        "generated {what}{} datasets in {}: {episodes} episodes, {steps} steps, {images} autoencoder images; {} files ({:.1} MB) in {:.2} s",
        cfg.info().name,
        args.out.display(),
        report.splits.len() + 1,
        bytes as f64 / 1e6,
        report.seconds
    );
    Ok(())
}

/// Runs `pgvl merge`: the shards' split files joined, and their (identical) `config.json`.
pub(crate) fn merge(args: MergeArgs) -> anyhow::Result<()> {
    let mut config: Option<(Vec<u8>, &std::path::Path)> = None;
    for dir in &args.shards {
        let path = dir.join("config.json");
        let bytes = pgvl_data::read_file(&path).map_err(|e| {
            BadInput(format!(
                "{}: {e} (expected a folder made by `pgvl generate ... --shard I/N`)",
                path.display()
            ))
        })?;
        match &config {
            None => config = Some((bytes, dir)),
            Some((first, first_dir)) if *first != bytes => {
                return Err(BadInput(format!(
                    "{}: config.json differs from {}'s: shards of different runs",
                    dir.display(),
                    first_dir.display()
                ))
                .into());
            }
            Some(_) => {}
        }
    }
    let Some((config, _)) = config else { unreachable!("clap requires a shard folder") };
    for dir in &args.shards {
        pgvl_experiment::check_dataset_config(dir)?;
    }
    let inputs: Vec<(&str, &std::path::Path)> =
        args.shards.iter().map(|d| ("SHARD_DIR", d.as_path())).collect();
    let out = OutPath::claim("--out", &args.out, OutKind::Folder(FolderKind::Dataset), &inputs, args.force)?;
    let staging = Staging::new(&out)?;
    let report = pgvl_data::merge_shards(&args.shards, staging.path())?;
    write_atomic(&staging.path().join("config.json"), &config).context("writing config.json")?;
    staging.commit().with_context(|| format!("moving the outputs into {}", args.out.display()))?;
    let episodes: usize = report.splits.iter().map(|s| s.episodes).sum();
    let steps: usize =
        report.splits.iter().filter(|s| s.split != pgvl_data::Split::Auto).map(|s| s.rows).sum();
    outln!(
        "merged {} shards into {}: {episodes} episodes, {steps} steps, {} files",
        args.shards.len(),
        args.out.display(),
        report.splits.len() + 1
    );
    Ok(())
}
