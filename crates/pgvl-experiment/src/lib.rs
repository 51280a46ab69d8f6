//! pgvl's worlds as experiments: one entry per world ([`WorldEntry`]: its `generate` config and
//! expert, its `reproduce` presets, how its report reads), evaluation by rollouts
//! ([`evaluate`]), layered configs ([`config`]) and the whole `reproduce` pipeline
//! ([`reproduce::run`]), so that a Rust program runs what the `pgvl` command line runs.
//!
//! ```no_run
//! use pgvl_experiment::{GridGenerateConfig, WorldEntry};
//!
//! // The paper's grid datasets, smaller.
//! let mut cfg = GridGenerateConfig::default();
//! cfg.splits.plan.episodes = 200;
//! cfg.validate()?;
//! std::fs::create_dir_all("runs/grid").unwrap();
//! let report = cfg.generate("runs/grid".as_ref(), &())?;
//! println!("{} splits in {:.1} s", report.splits.len(), report.seconds);
//! # Ok::<(), pgvl_experiment::ExperimentError>(())
//! ```

// `generate_config!` names serde through this crate by its name (`#[serde(crate = "...")]` takes
// no `$crate`), here as in the crates that declare worlds.
extern crate self as pgvl_experiment;

pub mod config;
pub mod dagger;
mod error;
pub mod evaluate;
pub mod fs;
pub mod out;
pub mod registry;
pub mod reproduce;
mod settings;
pub mod worlds;

pub use dagger::{
    DaggerConfig, DaggerRound, DaggerRunConfig, DatasetSource, dagger, expert_action, state_seed,
};
pub use error::{ExperimentError, Result};
pub use evaluate::{EvalReport, Trained, evaluate, summary_line};
pub use settings::PaperTable;

/// What [`generate_config!`] expands to refers to, so that a crate that declares a world needs
/// no dependencies of its own for it.
#[doc(hidden)]
pub mod __private {
    pub use pgvl_data::{DatasetConfig, SplitsConfig};
    pub use serde;
}
pub use registry::{
    ReproduceRun, Studied, Study, WorldConfig, WorldInfo, WorldPlugin, check_dataset_config, dataset_source,
    plugin, plugins, register, register_built_in, worlds,
};
pub use worlds::{
    ArmObstaclesGenerateConfig, Envelope, GridGenerateConfig, GridObstaclesGenerateConfig, PandaData,
    PandaExpert, PandaFollow, ReacherGenerateConfig, WorldEntry, WorldExpert,
};
