//! Motion planners that act as the expert of the paper's planner dataset `D_plan`
//! (Section II-A). Planners work on the low-dimensional world only (robot state, goal,
//! obstacles) and know nothing of images or learning.
//!
//! - [`GreedyGridPlanner`]: the paper's grid expert.
//! - [`StraightLinePlanner`]: the paper's reacher expert, straight lines in joint space.
//! - [`GridAStar`]: shortest eight-connected paths around blocked grid cells.
//! - [`rrt_connect`] and [`shortcut`]: a sampling-based planner with OMPL's semantics, generic
//!   over a [`StateSpace`] and a [`ValidityChecker`]; [`arm`] applies it to a planar arm among
//!   circles.

pub mod arm;
mod arm_batch;
mod astar;
mod error;
mod greedy;
pub mod reference;
mod rrt_connect;
mod space;
mod straight;

pub use astar::GridAStar;
pub use error::{PlanError, Result};
pub use greedy::GreedyGridPlanner;
pub use rrt_connect::{
    RrtConnectConfig, Solution, rrt_connect, rrt_connect_batched, rrt_connect_certified,
    rrt_connect_certified_portable, shortcut, shortcut_batched, shortcut_certified,
    shortcut_certified_portable,
};
pub use space::{
    BatchValidityChecker, BoxSpace, SpanChecker, StateSpace, ValidityChecker, motion_valid,
    motion_valid_batched, motion_valid_certified, path_length, path_valid,
};
pub use straight::StraightLinePlanner;

/// Whether the CPU runs AVX2 code (never, off x86-64): the motion and validity checks then run
/// builds of themselves for AVX2.
fn cpu_has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}
