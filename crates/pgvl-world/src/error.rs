use thiserror::Error;

/// Errors raised by a world: bad configuration or a call that does not fit the world's shapes.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum WorldError {
    // --- configuration ---
    /// A configuration field holds a value the world cannot use.
    #[error("{world}.{field} = {value}: {expected}")]
    InvalidConfig {
        /// The world's name, e.g. `grid`.
        world: &'static str,
        /// The offending field.
        field: &'static str,
        /// The value found, printed.
        value: String,
        /// What would have been accepted.
        expected: String,
    },

    // --- calls ---
    /// A slice handed to the world has the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Shape {
        /// Which argument (`x`, `y`, `u`, `image buffer`).
        what: &'static str,
        /// The length the world needs.
        expected: usize,
        /// The length received.
        got: usize,
    },
    /// A state or action value is outside what the world accepts.
    #[error("{what}[{index}] = {value}: {expected}")]
    OutOfRange {
        /// Which argument (`x`, `y`, `u`).
        what: &'static str,
        /// The component index.
        index: usize,
        /// The value found.
        value: f32,
        /// What would have been accepted.
        expected: String,
    },
}

/// The crate-wide result type.
pub type Result<T, E = WorldError> = std::result::Result<T, E>;
