use std::path::PathBuf;

use thiserror::Error;

/// Errors of dataset generation, storage and inspection.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DataError {
    // --- files ---
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A file is not a valid safetensors file (truncated, wrong header, bad offsets).
    #[error("{}: not a valid safetensors file ({reason})", path.display())]
    NotSafetensors {
        /// The file.
        path: PathBuf,
        /// What the parser found wrong.
        reason: String,
    },

    // --- dataset contents ---
    /// A tensor the caller needs is absent.
    #[error("{}: no tensor named `{name}`", path.display())]
    MissingTensor {
        /// The file.
        path: PathBuf,
        /// The tensor's name.
        name: String,
    },
    /// A tensor has another dtype or shape than the schema says.
    #[error("{}: tensor `{name}`: expected {expected}, found {found}", path.display())]
    BadTensor {
        /// The file.
        path: PathBuf,
        /// The tensor's name.
        name: String,
        /// What the schema requires.
        expected: String,
        /// What the file holds.
        found: String,
    },
    /// A metadata entry is absent or unusable.
    #[error("{}: metadata `{key}`: {reason}", path.display())]
    BadMetadata {
        /// The file.
        path: PathBuf,
        /// The metadata key.
        key: String,
        /// What is wrong with it.
        reason: String,
    },

    // --- configuration and generation ---
    /// A dataset configuration field holds an unusable value.
    #[error("{field} = {value}: {expected}")]
    InvalidConfig {
        /// The dotted config key, e.g. `splits.plan.episodes`.
        field: String,
        /// The value found.
        value: String,
        /// What would have been accepted.
        expected: String,
    },
    /// The splits would need more memory than the machine has.
    #[error(
        "split `{split}` needs at least {} of memory, more than the {} available (set by {keys})",
        crate::memory::show_bytes(*needed),
        crate::memory::show_bytes(*available)
    )]
    TooLarge {
        /// The split.
        split: &'static str,
        /// The config keys that set its size.
        keys: String,
        /// The lower bound of its size in memory, in bytes.
        needed: u128,
        /// The memory available, in bytes.
        available: u128,
    },
    /// The world rejected a state, an action or its configuration.
    #[error(transparent)]
    World(#[from] pgvl_world::WorldError),
    /// The expert produced a plan the world refused to execute: a planner bug.
    #[error("episode {episode}, step {step}: the world refused the {expert} expert's action")]
    ExpertRefused {
        /// The expert's name.
        expert: &'static str,
        /// Episode index within its split.
        episode: usize,
        /// Step within the episode.
        step: usize,
    },
    /// The expert did not reach the goal within the step budget.
    #[error("episode {episode}: the {expert} expert did not reach the goal in {steps} steps")]
    ExpertStuck {
        /// The expert's name.
        expert: &'static str,
        /// Episode index within its split.
        episode: usize,
        /// The step budget.
        steps: usize,
    },
    /// The expert could not plan an episode (a randomised planner out of budget).
    #[error("episode {episode}: the {expert} expert found no plan ({reason})")]
    ExpertFailed {
        /// The expert's name.
        expert: &'static str,
        /// Episode index within its split.
        episode: usize,
        /// The planner's message.
        reason: String,
    },
    /// Encoding an image failed.
    #[error("{}: cannot encode PNG ({reason})", path.display())]
    Png {
        /// The output file.
        path: PathBuf,
        /// The encoder's message.
        reason: String,
    },
}

impl DataError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, source }
    }

    /// Whether the error comes from the caller's input (a malformed file or config) rather
    /// than from a failure while running; the CLI maps these to exit code 2.
    pub fn is_bad_input(&self) -> bool {
        if let Self::Io { source, .. } = self {
            // A path that names nothing, or something that is not a readable file of its size.
            use std::io::ErrorKind as K;
            return matches!(
                source.kind(),
                K::NotFound | K::PermissionDenied | K::InvalidInput | K::InvalidData | K::OutOfMemory
            );
        }
        !matches!(
            self,
            Self::ExpertRefused { .. }
                | Self::ExpertStuck { .. }
                | Self::ExpertFailed { .. }
                | Self::Png { .. }
        )
    }
}

/// The crate-wide result type.
pub type Result<T, E = DataError> = std::result::Result<T, E>;
