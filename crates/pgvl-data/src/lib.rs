//! pgvl's datasets (paper Section II-A): the planner dataset `D_plan`, the demonstration
//! dataset `D_demo`, the autoencoder's unlabelled images `D_auto`, and a test split, each one
//! safetensors file that Python reads with `safetensors.numpy.load_file` alone.
//!
//! Tensors of an episode split, N steps over E episodes (`docs/datasets.md`):
//! `x` f32 [N, dx], `u` f32 [N, du], `y` f32 [N, dy], `x_next` f32 [N, dx], `image` u8
//! [N, H, W] (where the split has images), `episode_index` i64 `[N]`, `frame_index` i64 `[N]`,
//! `episode_offsets` i64 `[E + 1]`. The autoencoder split holds `image` only.

mod error;
mod expert;
mod generate;
mod inspect;
mod memory;
mod shard;
mod sheet;
mod split;
mod store;

pub use error::{DataError, Result};
pub use expert::{
    ArmPlan, ArmPlannerConfig, ArmPlannerExpert, ArmPlannerKind, Expert, GreedyGridExpert, GridAStarExpert,
    GridPlan, GridPlannerConfig, LatticeField, StraightLineExpert,
};
pub use generate::{
    DatasetConfig, EpisodeSplitConfig, GenerateReport, ImageSplitConfig, Progress, SplitReport, SplitsConfig,
    StartError, generate_all, generate_shard, render_steps, start_episode,
};
pub use inspect::{InspectReport, TensorSummary, inspect};
pub use memory::{available_memory, peak_memory, read_file, read_text, show_bytes};
pub use shard::{MAX_SHARDS, MergeReport, MergedSplit, SHARD, Shard, merge_shards};
pub use sheet::{SheetConfig, write_contact_sheet};
pub use split::Split;
pub use store::{Dtype, SafetensorsFile, TensorInfo, TensorRef, write_safetensors};

/// Format name written into every dataset file's metadata (`format`).
pub const FORMAT: &str = "pgvl-dataset";
/// Version of the dataset layout, bumped whenever the schema changes (`format_version`).
pub const FORMAT_VERSION: &str = "1";
