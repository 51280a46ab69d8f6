use thiserror::Error;

/// Errors of the planners: a problem they cannot start on.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum PlanError {
    /// A state has the wrong number of coordinates.
    #[error("{what}: expected {expected} coordinates, got {got}")]
    Dimension {
        /// `start` or `goal`.
        what: &'static str,
        /// The space's dimension.
        expected: usize,
        /// The length found.
        got: usize,
    },
    /// The start or goal is outside the bounds or in collision.
    #[error("{what} {state:?} is invalid (outside the joint limits or in collision)")]
    InvalidState {
        /// `start` or `goal`.
        what: &'static str,
        /// The state.
        state: Vec<f64>,
    },
    /// A planner setting the planner cannot use.
    #[error("{field} = {value}: expected {expected}")]
    InvalidConfig {
        /// The setting.
        field: &'static str,
        /// The value found.
        value: String,
        /// What would be accepted.
        expected: &'static str,
    },
    /// The robot or an obstacle of a problem is malformed.
    #[error(transparent)]
    World(#[from] pgvl_world::WorldError),
}

/// The planners' result type.
pub type Result<T> = std::result::Result<T, PlanError>;
