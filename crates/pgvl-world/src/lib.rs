//! The worlds of pgvl (paper Section III): the robot state `x`, the environment state `y`,
//! their dynamics, the goal test and the rendered image `I`, behind one Gymnasium-like
//! interface ([`World`]) that data generation and the rollout engine share.
//!
//! Worlds here are deterministic: all randomness comes from a seed handed to
//! [`World::reset`] or [`World::sample_scene`], through the portable [`SplitMix64`] generator,
//! so the same seed gives the same episode on every machine and thread count.

mod arm;
mod error;
mod grid;
mod rng;
mod world;

pub use arm::{Circle, PlanarArm, segment_point_distance_sq};
pub use error::{Result, WorldError};
pub use grid::{BACKGROUND, GOAL, GridConfig, GridWorld, ROBOT};
pub use rng::{SplitMix64, derive_seed};
pub use world::{Step, World, WorldSpec};
