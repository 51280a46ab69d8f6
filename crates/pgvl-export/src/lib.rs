//! pgvl's datasets in the formats robot learners' tools read: a LeRobot v3.0 dataset
//! ([`write_lerobot`]): parquet data and episode files, `meta/info.json`, `meta/stats.json` and
//! `meta/tasks.parquet`, images embedded as PNG.
//!
//! The source is one episode split, given as columns ([`Episodes`]), so that this crate needs
//! neither the training stack nor a particular reader.

mod lerobot;

use std::path::PathBuf;

pub use lerobot::{CODEBASE_VERSION, LeRobotReport, write_lerobot};

/// One episode split, row-major, N steps over E episodes.
#[derive(Debug, Clone, Copy)]
pub struct Episodes<'a> {
    /// The world's name (`grid`, `reacher`, ...).
    pub world: &'a str,
    /// Robot states, [N, dx].
    pub x: &'a [f32],
    /// Expert actions, [N, du].
    pub u: &'a [f32],
    /// Environment states (goal, obstacle slots), [N, dy].
    pub y: &'a [f32],
    /// `(dx, du, dy)`.
    pub dims: (usize, usize, usize),
    /// Grey images, [N, H, W], and `(H, W)`, where the split has them.
    pub images: Option<(&'a [u8], (usize, usize))>,
    /// Episode boundaries, [E + 1], from 0 to N.
    pub offsets: &'a [usize],
}

/// Settings of an export.
#[derive(Debug, Clone)]
pub struct ExportConfig {
    /// Frames per second: `timestamp` = `frame_index / fps`.
    pub fps: u32,
    /// The one task every episode performs (LeRobot's `tasks.parquet`).
    pub task: String,
}

/// Errors of exporting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    /// The columns do not agree with each other.
    #[error("the split's columns disagree: {reason}")]
    Inconsistent {
        /// What disagrees.
        reason: String,
    },
    /// A setting is unusable.
    #[error("{field} = {value}: {expected}")]
    InvalidConfig {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: String,
        /// What was expected.
        expected: &'static str,
    },
    /// A file could not be written.
    #[error("writing {}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The parquet writer failed.
    #[error("writing {}", path.display())]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// An arrow array could not be built.
    #[error("building the `{column}` column")]
    Arrow {
        /// The column.
        column: String,
        /// Arrow's error.
        #[source]
        source: arrow_schema::ArrowError,
    },
    /// An image could not be encoded as PNG.
    #[error("encoding image {row} as PNG: {message}")]
    Png {
        /// The row.
        row: usize,
        /// The encoder's message.
        message: String,
    },
}

impl ExportError {
    /// Whether the error comes from the caller's input rather than a failure while writing.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::Inconsistent { .. } | Self::InvalidConfig { .. })
    }
}

/// The result type of this crate.
pub type Result<T, E = ExportError> = std::result::Result<T, E>;
