//! The errors of experiments.

use std::path::PathBuf;

use thiserror::Error;

/// Errors of generating, evaluating and reproducing an experiment.
///
/// Wrapping variants (`Io`, `Stage`, ...) keep the wrapped error as their `source` and leave it
/// out of their own message, so that a chain printer (`anyhow`'s `{:#}`) prints each cause once:
/// `stage train pi_mp: ...`.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// The caller's input (a config key or value, a file, a flag) is unusable; the message names
    /// it and says what was expected.
    #[error("{message}")]
    Input {
        /// What is wrong and what was expected.
        message: String,
    },
    /// A config key the layers name does not exist, or its value has the wrong type.
    #[error("{origin}key `{key}`: {message}")]
    ConfigKey {
        /// Where the key came from (`"FILE: "`, `"--set k=v: "`, `"config "`).
        origin: String,
        /// The dotted key.
        key: String,
        /// What was expected.
        message: String,
    },
    /// An output path may not be written: it is the working folder, an input, a folder pgvl
    /// did not write or one of another kind, or it is locked by another process.
    #[error("{flag} {}: {why}", path.display())]
    Output {
        /// The flag or argument that named it (`--out`, `out`).
        flag: String,
        /// The path as given.
        path: PathBuf,
        /// Why, and what was expected.
        why: String,
    },
    /// Dataset generation, storage or loading failed.
    #[error(transparent)]
    Data(#[from] pgvl_data::DataError),
    /// Training, a checkpoint or inference failed.
    #[error(transparent)]
    Learn(#[from] pgvl_learn::LearnError),
    /// A world rejected its config, a state or an action.
    #[error(transparent)]
    World(#[from] pgvl_world::WorldError),
    /// A planner rejected its config.
    #[error(transparent)]
    Plan(#[from] pgvl_plan::PlanError),
    /// Rolling a policy out failed.
    #[error(transparent)]
    Eval(#[from] pgvl_eval::EvalError),
    /// A file or folder could not be read, written, created, moved or removed.
    #[error("{action} {}", path.display())]
    Io {
        /// What was being done (`"writing"`, `"creating"`, ...).
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// JSON could not be written or parsed.
    #[error("{what}")]
    Json {
        /// The document (`"results.json"`, `"metadata world_config"`, ...).
        what: String,
        /// The parser's error.
        #[source]
        source: serde_json::Error,
    },
    /// A figure could not be rendered.
    #[error("rendering {file}: {message}")]
    Render {
        /// The figure's file name.
        file: String,
        /// The renderer's message.
        message: String,
    },
    /// A stage of a pipeline failed.
    #[error("stage {stage}")]
    Stage {
        /// The stage's name (`"train pi_mp"`).
        stage: String,
        /// What failed.
        #[source]
        source: Box<ExperimentError>,
    },
    /// A stage panicked; the other stages finished.
    #[error("a stage panicked")]
    Panicked,
    /// The stage scheduler could not start a thread pool.
    #[error("creating a worker thread pool: {message}")]
    ThreadPool {
        /// rayon's message.
        message: String,
    },
    /// A result the pipeline needs is missing (e.g. no image policy was evaluated).
    #[error("{what}")]
    Missing {
        /// What is missing.
        what: String,
    },
}

/// The result type of this crate.
pub type Result<T, E = ExperimentError> = std::result::Result<T, E>;

impl ExperimentError {
    /// An [`ExperimentError::Input`] error.
    pub fn input(message: impl Into<String>) -> Self {
        Self::Input { message: message.into() }
    }

    /// Wraps an I/O error with what was being done and the path it concerns.
    pub fn io(action: &'static str, path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { action, path, source }
    }

    /// Wraps a JSON error with the document it concerns.
    pub fn json(what: impl Into<String>) -> impl FnOnce(serde_json::Error) -> Self {
        let what = what.into();
        move |source| Self::Json { what, source }
    }

    /// Whether the error comes from the caller's input (a config, flag or file) rather than from
    /// a failure while running; the CLI maps these to exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            Self::Input { .. }
            | Self::ConfigKey { .. }
            | Self::Output { .. }
            | Self::World(_)
            | Self::Plan(_)
            | Self::Json { .. } => true,
            Self::Data(e) => e.is_bad_input(),
            Self::Learn(e) => e.is_bad_input(),
            Self::Stage { source, .. } => source.is_bad_input(),
            Self::Eval(_)
            | Self::Io { .. }
            | Self::Render { .. }
            | Self::Panicked
            | Self::ThreadPool { .. }
            | Self::Missing { .. } => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stage_error_is_bad_input_when_its_cause_is() {
        let bad = ExperimentError::Stage {
            stage: "generate".into(),
            source: Box::new(ExperimentError::input("x")),
        };
        assert!(bad.is_bad_input());
        let io = ExperimentError::io("writing", "/x")(std::io::Error::other("disk full"));
        let failed = ExperimentError::Stage { stage: "generate".into(), source: Box::new(io) };
        assert!(!failed.is_bad_input());
        assert_eq!(failed.to_string(), "stage generate");
        assert_eq!(std::error::Error::source(&failed).map(|s| s.to_string()).as_deref(), Some("writing /x"));
    }
}
