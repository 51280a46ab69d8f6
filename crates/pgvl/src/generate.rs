//! `pgvl generate <world>`: the datasets of one world.

use std::path::Path;

use anyhow::Context;
use pgvl_data::{DatasetConfig, GenerateReport, GreedyGridExpert, SplitsConfig, generate_all};
use pgvl_world::{GridConfig, GridWorld};
use serde::{Deserialize, Serialize};

use crate::output::{Staging, write_atomic};
use crate::progress::Bar;
use crate::{BadInput, GenerateArgs, WorldName, config};

/// The full, resolved configuration of `pgvl generate grid`, saved as `config.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct GridGenerateConfig {
    /// Always `grid`; present so that a saved `config.json` says what it configures.
    pub(crate) world: String,
    /// The master seed.
    pub(crate) seed: u64,
    /// "Stay" steps appended at the goal to every trajectory (see `DatasetConfig::stay_steps`).
    pub(crate) stay_steps: usize,
    /// The world's parameters.
    pub(crate) grid: GridConfig,
    /// The split sizes.
    pub(crate) splits: SplitsConfig,
}

impl Default for GridGenerateConfig {
    fn default() -> Self {
        Self {
            world: "grid".into(),
            seed: 0,
            stay_steps: 0,
            grid: GridConfig::default(),
            splits: SplitsConfig::default(),
        }
    }
}

impl GridGenerateConfig {
    /// Resolves and validates the config from the command line's layers.
    pub(crate) fn resolve(
        file: Option<&Path>,
        sets: &[String],
        seed: Option<u64>,
    ) -> Result<Self, anyhow::Error> {
        let cfg: Self = config::resolve(file, sets, seed)?;
        if cfg.world != "grid" {
            return Err(BadInput(format!(
                "config key `world` = \"{}\": expected \"grid\" for `pgvl generate grid`",
                cfg.world
            ))
            .into());
        }
        cfg.grid.validate()?;
        cfg.dataset().validate()?;
        Ok(cfg)
    }

    /// The dataset part of the config.
    pub(crate) fn dataset(&self) -> DatasetConfig {
        DatasetConfig { seed: self.seed, stay_steps: self.stay_steps, splits: self.splits.clone() }
    }

    /// Generates every split into `dir` (which must exist).
    pub(crate) fn generate(
        &self,
        dir: &Path,
        progress: &dyn pgvl_data::Progress,
    ) -> anyhow::Result<GenerateReport> {
        let world = GridWorld::new(self.grid.clone())?;
        let world_meta = serde_json::to_string(&self.grid)?;
        Ok(generate_all(&world, &GreedyGridExpert, &world_meta, &self.dataset(), dir, progress)?)
    }
}

/// Runs `pgvl generate`.
pub(crate) fn run(args: GenerateArgs, quiet: bool) -> anyhow::Result<()> {
    let WorldName::Grid = args.world;
    let cfg = GridGenerateConfig::resolve(args.layers.config.as_deref(), &args.layers.sets, args.seed)?;
    if args.print_config {
        print!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let staging = Staging::new(&args.out, args.force)?;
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
                "  {:<5} {:>7} episodes {:>8} {} {:>8.1} MB {:>7.3} s",
                s.split,
                s.episodes,
                s.steps,
                if s.episodes == 0 { "images" } else { "steps " },
                s.bytes as f64 / 1e6,
                s.seconds
            );
        }
    }
    let episodes: usize = report.splits.iter().map(|s| s.episodes).sum();
    let steps: usize = report.splits.iter().filter(|s| s.episodes > 0).map(|s| s.steps).sum();
    let images: usize = report.splits.iter().filter(|s| s.episodes == 0).map(|s| s.steps).sum();
    let bytes: u64 = report.splits.iter().map(|s| s.bytes).sum();
    println!(
        "generated grid datasets in {}: {episodes} episodes, {steps} steps, {images} autoencoder images; {} files ({:.1} MB) in {:.2} s",
        args.out.display(),
        report.splits.len() + 1,
        bytes as f64 / 1e6,
        report.seconds
    );
    Ok(())
}
