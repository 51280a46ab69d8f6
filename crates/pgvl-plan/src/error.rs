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
    /// A motion-check resolution that is not a number > 0, or so fine that a motion across the
    /// space would be checked at more than `states` states
    /// ([`MAX_MOTION_STATES`](crate::MAX_MOTION_STATES): a finer one would take hours or never
    /// end).
    #[error(
        "{field} = {}: expected a number >= {min:.3e} (the space's extent {extent:.4} / {states} states, the most checked along one motion)",
        show(*.value)
    )]
    Resolution {
        /// The setting's name.
        field: &'static str,
        /// The value found.
        value: f64,
        /// The finest resolution accepted.
        min: f64,
        /// The space's largest distance between two states.
        extent: f64,
        /// The most states checked along one motion.
        states: usize,
    },
    /// [`random_problems`](crate::arm::random_problems) drew no problem that it could keep
    /// within its budget of draws: the circles leave no valid start and goal, never block the
    /// straight motion between them, or leave no path between them.
    #[error(
        "problem {index}: none of {draws} draws kept with obstacles = {obstacles:?}, radius = {radius:?}, distance = {distance:?}: expected circles that leave room for a start and a goal, block the straight motion between them, and leave a way around (fewer or smaller circles, or a distance within the arm's reach)"
    )]
    NoProblem {
        /// The problem's index in the set.
        index: usize,
        /// The draws made.
        draws: usize,
        /// The `obstacles` setting (circles per problem).
        obstacles: [usize; 2],
        /// The `radius` setting.
        radius: [f64; 2],
        /// The `distance` setting.
        distance: [f64; 2],
    },
    /// The robot or an obstacle of a problem is malformed.
    #[error(transparent)]
    World(#[from] pgvl_world::WorldError),
}

/// `v` as `Display` writes it, or in exponent notation where that would take dozens of digits.
pub(crate) fn show(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e9).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// The planners' result type.
pub type Result<T> = std::result::Result<T, PlanError>;
