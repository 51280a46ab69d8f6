use std::path::PathBuf;

use thiserror::Error;

/// Errors of training, checkpoints and the learning data.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LearnError {
    // --- data ---
    /// The dataset could not be read or does not follow the schema.
    #[error(transparent)]
    Data(#[from] pgvl_data::DataError),
    /// A dataset does not fit the stage: wrong world, image size, missing tensor or split.
    #[error("{}: {reason}", path.display())]
    DatasetMismatch {
        /// The dataset file or folder.
        path: PathBuf,
        /// What does not fit.
        reason: String,
    },

    // --- checkpoints ---
    /// A checkpoint folder is missing a file or holds an unreadable one.
    #[error("checkpoint {}: {reason}", path.display())]
    BadCheckpoint {
        /// The checkpoint folder or file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A checkpoint's weights do not fit the network they are loaded into.
    #[error("checkpoint {}: tensor `{name}`: expected shape {expected:?}, found {found:?}", path.display())]
    ShapeMismatch {
        /// The weights file.
        path: PathBuf,
        /// The tensor's name.
        name: String,
        /// The shape the network needs.
        expected: Vec<usize>,
        /// The shape in the file (empty if absent).
        found: Vec<usize>,
    },

    // --- training ---
    /// A training configuration value is unusable.
    #[error("{field} = {value}: {expected}")]
    InvalidConfig {
        /// The dotted config key.
        field: String,
        /// The value found.
        value: String,
        /// What would have been accepted.
        expected: String,
    },
    /// `--resume` was asked to continue a run with other inputs than it started with.
    #[error(
        "{}: `{key}` was {was} when this run started, now {now}; resume with the same data and \
         config, or start afresh without --resume",
        path.display()
    )]
    ResumeMismatch {
        /// The file of the unfinished run that disagrees.
        path: PathBuf,
        /// The dotted key that differs.
        key: String,
        /// Its value in the unfinished run.
        was: String,
        /// Its value now.
        now: String,
    },
    /// A network or data set would need more memory than the machine has.
    #[error(
        "{what} needs about {} of memory, more than the {} available (set by {keys})",
        pgvl_data::show_bytes(*needed),
        pgvl_data::show_bytes(*available)
    )]
    TooLarge {
        /// What would be built.
        what: String,
        /// The config keys that set its size.
        keys: String,
        /// The estimate, in bytes.
        needed: u128,
        /// The memory available, in bytes.
        available: u128,
    },
    /// The loss became NaN or infinite.
    #[error("{stage}: the loss became {value} at epoch {epoch}, batch {batch} (try a lower learning rate)")]
    NonFiniteLoss {
        /// The training stage.
        stage: String,
        /// Epoch (1-based).
        epoch: usize,
        /// Batch within the epoch (0-based).
        batch: usize,
        /// The value.
        value: f32,
    },
    /// Writing outputs failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl LearnError {
    /// Wraps an I/O error with its path.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, source }
    }

    /// Whether the error comes from the caller's input (the CLI maps these to exit code 2).
    pub fn is_bad_input(&self) -> bool {
        match self {
            Self::Data(d) => d.is_bad_input(),
            Self::DatasetMismatch { .. }
            | Self::BadCheckpoint { .. }
            | Self::ShapeMismatch { .. }
            | Self::InvalidConfig { .. }
            | Self::TooLarge { .. }
            | Self::ResumeMismatch { .. } => true,
            Self::NonFiniteLoss { .. } | Self::Io { .. } => false,
        }
    }
}

/// The crate-wide result type.
pub type Result<T, E = LearnError> = std::result::Result<T, E>;
