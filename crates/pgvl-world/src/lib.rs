//! The worlds of pgvl (paper Section III): the robot state `x`, the environment state `y`,
//! their dynamics, the goal test and the rendered image `I`, behind one Gymnasium-like
//! interface ([`World`]) that data generation and the rollout engine share.
//!
//! Worlds here are deterministic: all randomness comes from a seed handed to
//! [`World::reset`] or [`World::sample_scene`], through the portable [`SplitMix64`] generator,
//! so the same seed gives the same episode on every machine and thread count.

mod any;
mod arm;
mod dynamics;
mod error;
mod grid;
mod reacher;
mod render;
mod rng;
mod world;

pub use any::{AnyWorld, WorldBuilder, register_world};
pub use arm::{Circle, PlanarArm, segment_point_distance_sq};
pub use dynamics::{ArmDynamics, KinematicArm};
pub use error::{Result, WorldError};
pub use grid::{
    BACKGROUND, BLOCKED, GOAL, GridConfig, GridObstacleConfig, GridWorld, MAX_GRID_OBSTACLES, ROBOT,
};
pub use reacher::{
    ArmObstacleConfig, MAX_ARM_OBSTACLES, REACHER_IMAGE_SIZES, ReacherConfig, ReacherTask, ReacherWorld,
    SimConfig, SimKind,
};
pub use render::{ARM, GHOST, GOAL_MARKER, GOAL_MARKER_RADIUS, OBSTACLE};
pub use rng::{SplitMix64, derive_seed};
pub use world::{Bounds, DynWorld, Layout, Step, World, WorldSpec};
