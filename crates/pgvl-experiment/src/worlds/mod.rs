//! One entry per world: its `generate` config (saved as `config.json`), its expert, its
//! `reproduce` presets, and how its report reads. The registry
//! ([`crate::registry`]) lists them: the one place where world names are matched.

use std::path::Path;

use pgvl_data::GenerateReport;
use pgvl_world::AnyWorld;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::settings::{PaperTable, ReproduceConfig, Scale};
use crate::{ExperimentError, Result};

mod envelope;
mod expert;
mod grid;
mod panda;
mod reacher;
mod sim;

pub use envelope::Envelope;
pub use expert::{ExpertEpisode, WorldExpert};

pub use grid::{GridData, GridGenerateConfig, GridObstaclesGenerateConfig};
pub use panda::{PandaData, PandaExpert, PandaFollow, PandaPlan};
pub use reacher::{ArmObstaclesGenerateConfig, ReacherData, ReacherGenerateConfig};
pub use sim::{of_dataset, reacher as reacher_world};

/// Which of a world's two presets a config is: the paper's world, or the same world with
/// obstacles by default (beyond the paper).
pub trait Preset: std::fmt::Debug + Clone + Send + Sync + 'static {
    /// Whether obstacles are on by default.
    const OBSTACLES: bool;
}

/// The paper's world, no obstacles.
#[derive(Debug, Clone)]
pub struct Paper;
impl Preset for Paper {
    const OBSTACLES: bool = false;
}

/// The world with obstacles.
#[derive(Debug, Clone)]
pub struct WithObstacles;
impl Preset for WithObstacles {
    const OBSTACLES: bool = true;
}

/// A world as an experiment: what `pgvl generate <world>` and `pgvl reproduce <world>` need.
/// The value is the world's full `generate` config; its `Default` is the paper's settings.
///
/// A world outside this crate declares its config with [`generate_config!`](crate::generate_config),
/// implements this trait and registers it with one line, [`register`].
pub trait WorldEntry:
    Envelope + Serialize + DeserializeOwned + Default + Clone + std::fmt::Debug + Send + Sync + 'static
{
    /// The world's name on the command line and in configs.
    const NAME: &'static str;
    /// One line for `--help`.
    const ABOUT: &'static str;
    /// Whether the world's actions and goal deviations are continuous (the reacher: Table III,
    /// radians) rather than grid moves and cells (Table II).
    const CONTINUOUS: bool;
    /// The config table of the world's own parameters (`grid`, `reacher`): what a program's
    /// world keywords (the Python package's environments) set.
    const PARAMS: &'static str;
    /// The config key that `--sim` sets, for worlds with a choice of simulator.
    const SIM_KEY: Option<&'static str>;
    /// Whether the world has obstacles (reports then lead with the collision rate).
    const OBSTACLES: bool = false;
    /// Images `pgvl bench generate` renders to time the renderer.
    const BENCH_IMAGES: usize = 100_000;
    /// Steps before an episode of the world's Gymnasium environment is truncated (several times
    /// the longest expert episode).
    const EPISODE_STEPS: usize = 200;
    /// The paper's table that the world's `reproduce` report holds its figures against, if any.
    const PAPER: Option<PaperTable> = None;

    /// The Gymnasium environment id: `pgvl/` and the name in camel case, `-v0`
    /// (`grid-obstacles`: `pgvl/GridObstacles-v0`).
    fn env_id() -> String {
        let camel: String = Self::NAME
            .split(['-', '_'])
            .map(|w| {
                let mut c = w.chars();
                c.next().map(|f| f.to_uppercase().chain(c).collect::<String>()).unwrap_or_default()
            })
            .collect();
        format!("pgvl/{camel}-v0")
    }

    /// The first sentence of the `reproduce` report: what the experiment is, given a description
    /// of the expert (`A* (eight-connected paths, no corner cutting)`).
    fn report_intro(expert: &str) -> String {
        format!(
            "Beyond the paper: the `{}` world ({}). The expert is {expert}. Compare the image policies with \
             `pi_mp` (the true y) and `image_bc`; the paper's columns do not apply",
            Self::NAME,
            Self::ABOUT
        )
    }

    /// Checks the world's own parameters.
    fn validate_world(&self) -> Result<()>;
    /// The side of the world's square images, in pixels.
    fn image_side(&self) -> usize;
    /// The world the config describes.
    fn world(&self) -> Result<AnyWorld>;
    /// The expert that labels the world's datasets: the paper's planners without obstacles, A*
    /// or RRT-Connect among them, with the config's planner settings.
    fn expert(&self) -> WorldExpert;
    /// The world's own parameters (the [`WorldEntry::PARAMS`] table) as JSON, the datasets'
    /// `world_config` metadata that [`AnyWorld::from_meta`] rebuilds the world from.
    fn world_config_json(&self) -> Result<String>;
    /// Generates shard `shard` of every split into `dir` (which must exist) with the world's
    /// expert (see `pgvl_data::generate_shard`).
    fn generate_shard(
        &self,
        dir: &Path,
        shard: pgvl_data::Shard,
        progress: &dyn pgvl_data::Progress,
    ) -> Result<GenerateReport> {
        let (world, expert, meta) = (self.world()?, self.expert(), self.world_config_json()?);
        Ok(pgvl_data::generate_shard(&world, &expert, &meta, &self.dataset(), shard, dir, progress)?)
    }
    /// `pgvl reproduce`'s settings at `scale`: the paper's sizes and our epochs, or a small run.
    fn reproduce_defaults(scale: Scale) -> ReproduceConfig<Self>;

    /// `--sim`'s `key=value` override under `prefix` (`""` or `"data."`), or an error for a
    /// world without a choice of simulator.
    fn sim_set(sim: &str, prefix: &str) -> Result<String> {
        match Self::SIM_KEY {
            Some(key) => Ok(format!("{prefix}{key}=\"{sim}\"")),
            None => Err(ExperimentError::input(format!(
                "--sim: only the reacher has a choice of simulator, not `{}`",
                Self::NAME
            ))),
        }
    }

    /// Generates every split into `dir` (which must exist) with the world's expert.
    fn generate(&self, dir: &Path, progress: &dyn pgvl_data::Progress) -> Result<GenerateReport> {
        self.generate_shard(dir, pgvl_data::Shard::WHOLE, progress)
    }

    /// Resolves and validates the config from its layers: the defaults, a file, `--set`
    /// overrides and a seed (see [`crate::config`]).
    fn resolve(file: Option<&Path>, sets: &[String], seed: Option<u64>) -> Result<Self> {
        let cfg: Self = crate::config::resolve(file, sets, seed)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Resolves and validates the config from keywords, as a program passes them (the Python
    /// package's `make(world, **kwargs)` and `generate`): a key of the world's own parameters
    /// ([`WorldEntry::PARAMS`], e.g. `size` for `grid.size`) goes there, any other top-level key
    /// (`seed`, `splits`, `planner`) to the top, every key checked as `--set`'s are. `origin`
    /// starts each error message.
    fn resolve_keywords(keywords: toml::Table, origin: &str) -> Result<Self> {
        let defaults = toml::Table::try_from(Self::default()).expect("a config serialises to TOML");
        let params = defaults.get(Self::PARAMS).and_then(toml::Value::as_table);
        let (mut top, mut world) = (toml::Table::new(), toml::Table::new());
        for (key, value) in keywords {
            if defaults.contains_key(&key) && params.is_none_or(|p| !p.contains_key(&key)) {
                top.insert(key, value);
            } else {
                world.insert(key, value);
            }
        }
        if !world.is_empty() {
            if top.contains_key(Self::PARAMS) {
                return Err(ExperimentError::input(format!(
                    "{origin}the world's parameters come as keywords or as `{}=`, not both",
                    Self::PARAMS
                )));
            }
            top.insert(Self::PARAMS.into(), toml::Value::Table(world));
        }
        let cfg: Self = crate::config::resolve_table(Self::default(), top, origin)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks the `world` key, the world and the dataset sizes.
    fn validate(&self) -> Result<()> {
        if self.world_key() != Self::NAME {
            return Err(ExperimentError::input(format!(
                "config key `world` = \"{}\": expected \"{}\" for `pgvl generate {}`",
                self.world_key(),
                Self::NAME,
                Self::NAME
            )));
        }
        self.validate_world()?;
        self.dataset().validate()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keywords(json: &str) -> toml::Table {
        toml::Table::try_from(serde_json::from_str::<serde_json::Value>(json).unwrap()).unwrap()
    }

    #[test]
    fn keywords_go_to_the_world_or_the_top_and_bad_ones_are_named() {
        let c =
            GridGenerateConfig::resolve_keywords(keywords(r#"{"size": 16, "seed": 3}"#), "make: ").unwrap();
        assert_eq!((c.grid.size, c.seed), (16, 3));
        let c =
            GridGenerateConfig::resolve_keywords(keywords(r#"{"grid": {"size": 24}}"#), "make: ").unwrap();
        assert_eq!(c.grid.size, 24);
        let c = ArmObstaclesGenerateConfig::resolve_keywords(
            keywords(r#"{"max_step": 0.05, "planner": {"attempts": 2}}"#),
            "",
        )
        .unwrap();
        assert_eq!((c.reacher.max_step, c.planner.attempts), (0.05, 2));
        let e =
            GridGenerateConfig::resolve_keywords(keywords(r#"{"sise": 16}"#), "make(grid): ").unwrap_err();
        let text = e.to_string();
        assert!(e.is_bad_input() && text.starts_with("make(grid): ") && text.contains("grid.sise"), "{text}");
        let e = GridGenerateConfig::resolve_keywords(keywords(r#"{"size": "big"}"#), "").unwrap_err();
        assert!(e.to_string().contains("grid.size"), "{e}");
        let e =
            GridGenerateConfig::resolve_keywords(keywords(r#"{"size": 16, "grid": {}}"#), "").unwrap_err();
        assert!(e.to_string().contains("not both"), "{e}");
    }
}
