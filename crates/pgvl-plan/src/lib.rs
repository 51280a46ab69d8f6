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
//! - [`CostToGo`]: Dijkstra from the goal over a joint-space lattice, and the descent on it
//!   that answers from any state.

pub mod arm;
mod arm_batch;
mod astar;
mod cost_to_go;
mod error;
mod greedy;
mod lattice;
pub mod reference;
mod rrt_connect;
mod space;
mod straight;

pub use arm_batch::sin_cos_lanes;
pub use astar::GridAStar;
pub use cost_to_go::{CostToGo, CostToGoConfig};
pub use error::{PlanError, Result};
pub use greedy::GreedyGridPlanner;
pub use rrt_connect::{
    Batched, Certified, MotionCheck, RrtConnectConfig, Solution, reduce_vertices, rrt_connect, shortcut,
};
pub use space::{
    BatchValidityChecker, BoxSpace, MAX_MOTION_STATES, SpanChecker, StateSpace, ValidityChecker,
    check_resolution, motion_valid, motion_valid_batched, motion_valid_certified, path_length, path_valid,
};
pub use straight::StraightLinePlanner;

thread_local! {
    /// Set by [`with_portable_builds`] while it runs.
    static PORTABLE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with the portable builds of the checks whatever the CPU: the checkers made and the
/// planners and shortcutters started inside `f`, on this thread, run none of their AVX2 copies.
/// Their answers are the same bits either way; this is for the tests and benchmarks that compare
/// the builds.
#[doc(hidden)]
pub fn with_portable_builds<R>(f: impl FnOnce() -> R) -> R {
    /// Puts the previous setting back, also when `f` panics.
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            PORTABLE_ONLY.with(|p| p.set(self.0));
        }
    }
    let _restore = Restore(PORTABLE_ONLY.with(|p| p.replace(true)));
    f()
}

/// Whether to run the AVX2 copies of the checks: the CPU has AVX2 (never, off x86-64) and
/// [`with_portable_builds`] is not running on this thread. Checkers outside this crate ask it
/// too, so that one switch picks the builds of all.
pub fn cpu_has_avx2() -> bool {
    if PORTABLE_ONLY.with(std::cell::Cell::get) {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[cfg(test)]
mod tests {
    #[test]
    fn portable_builds_are_forced_within_and_restored_after() {
        let detected = super::cpu_has_avx2();
        super::with_portable_builds(|| {
            assert!(!super::cpu_has_avx2());
            super::with_portable_builds(|| assert!(!super::cpu_has_avx2()));
            assert!(!super::cpu_has_avx2());
        });
        assert_eq!(super::cpu_has_avx2(), detected);
        let _ = std::panic::catch_unwind(|| super::with_portable_builds(|| panic!("inside")));
        assert_eq!(super::cpu_has_avx2(), detected);
    }
}
