//! Planning for a planar arm among circles: the problem-file format of `pgvl plan`
//! (`problem.rs`), solving one problem with RRT-Connect and shortcutting, or the shortest of
//! several runs and lattice searches (`solve.rs`), and random problem sets whose straight-line
//! motion collides (`random.rs`).

use std::time::{Duration, Instant};

use pgvl_world::{Circle, PlanarArm, SplitMix64, derive_seed};
use serde::{Deserialize, Serialize};

pub use crate::arm_batch::{ArmBatchChecker, LANES, SPAN_MARGIN, sin_cos_lanes};
pub use crate::lattice::{MAX_LATTICE_DOF, MAX_LATTICE_POINTS};
use crate::rrt_connect::{Batched, Certified, shortcut_until};
use crate::space::{BoxSpace, StateSpace, ValidityChecker, check_resolution, motion_valid};
use crate::{PlanError, Result, RrtConnectConfig, rrt_connect};

mod problem;
mod random;
mod solve;

pub use problem::*;
pub use random::*;
pub use solve::*;

/// The validity of an arm configuration: within the joint limits and touching no circle.
#[derive(Debug, Clone, Copy)]
pub struct ArmChecker<'a> {
    /// The arm.
    pub arm: &'a PlanarArm,
    /// The obstacles.
    pub circles: &'a [Circle],
}

impl ValidityChecker for ArmChecker<'_> {
    fn is_valid(&self, q: &[f64]) -> bool {
        self.arm.is_valid(q, self.circles)
    }
}

/// How `solve` shortens a found path: attempts in a row without gain before it stops.
pub const SHORTCUT_PATIENCE: usize = 100;

/// How [`solve_with`] checks motions. Both use [`ArmBatchChecker`] and check the same states
/// with bit-identical answers, so they find the same paths; only the time differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CheckerKind {
    /// One state at a time ([`rrt_connect`], [`shortcut`](crate::shortcut), [`motion_valid`]).
    Scalar,
    /// [`LANES`] states at a time ([`Batched`](crate::Batched),
    /// [`motion_valid_batched`](crate::motion_valid_batched)).
    Batched,
    /// Each tested state also certifies its neighbours along the motion, by its clearance
    /// ([`Certified`](crate::Certified), [`motion_valid_certified`](crate::motion_valid_certified)):
    /// the same states get the same
    /// answers, most of them without being tested. The fastest, so the default.
    #[default]
    Certified,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(count: usize) -> ProblemSet {
        random_problems(&PlanarArm::three_link(), &ProblemSetConfig { count, seed: 1, ..Default::default() })
            .unwrap()
    }

    #[test]
    fn resolutions_too_fine_for_the_joint_box_are_refused() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let min = space.max_extent() / crate::MAX_MOTION_STATES as f64;
        assert!(check_resolution(&space, "r", min).is_ok());
        assert!(check_resolution(&space, "r", 0.02).is_ok());
        for bad in [min / 2.0, 1e-300, 0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = check_resolution(&space, "r", bad).unwrap_err();
            assert!(matches!(e, PlanError::Resolution { field: "r", .. }), "{bad}: {e}");
        }
        let wide = BoxSpace::new(&[[-1e300, 1e300]; 3]);
        assert!(matches!(check_resolution(&wide, "r", 0.02), Err(PlanError::InvalidConfig { .. })));
        let p = &set(1).problems[0];
        let cfg = RrtConnectConfig { resolution: 1e-300, ..RrtConnectConfig::default() };
        let o = solve(&arm, p, &cfg, true, 0);
        assert!(!o.solved && o.error.as_deref().unwrap().contains("resolution = 1e-300"), "{o:?}");
        let cfg = ProblemSetConfig { count: 1, motion_resolution: 1e-300, ..Default::default() };
        assert!(matches!(random_problems(&arm, &cfg), Err(PlanError::Resolution { .. })));
    }

    #[test]
    fn many_runs_and_long_polish_stop_at_the_time_limit() {
        let arm = PlanarArm::three_link();
        let p = &set(1).problems[0];
        let cfg = RrtConnectConfig { max_time: Duration::from_millis(200), ..RrtConnectConfig::default() };
        let t0 = Instant::now();
        let o = solve_best_of(&arm, p, &cfg, true, 3, CheckerKind::Certified, usize::MAX);
        assert!(o.solved && t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
        let shortest =
            ShortestConfig { runs: 1, lattice: vec![0.3], polish: usize::MAX, ..Default::default() };
        let t0 = Instant::now();
        let o = solve_shortest(&arm, p, &cfg, 3, CheckerKind::Certified, &shortest);
        assert!(o.solved && t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
        let space = BoxSpace::new(&arm.joint_limits);
        let checker = ArmBatchChecker::new(&arm, &p.circles().unwrap()).unwrap();
        assert!(crate::path_valid(&space, &checker, &o.path, cfg.resolution));
        // Without the limit in reach, the same paths as before: many runs still give the best.
        let roomy = RrtConnectConfig::default();
        let a = solve_best_of(&arm, p, &roomy, true, 3, CheckerKind::Certified, 4);
        let b = solve_best_of(&arm, p, &roomy, true, 3, CheckerKind::Certified, 4);
        assert_eq!(a.path, b.path);
    }

    #[test]
    fn settings_that_leave_no_problem_fail_after_a_bounded_number_of_draws() {
        let arm = PlanarArm::three_link();
        let cfg = ProblemSetConfig { count: 2, obstacles: [5, 5], radius: [3.0, 3.0], ..Default::default() };
        match random_problems(&arm, &cfg) {
            Err(PlanError::NoProblem { index: 0, draws: MAX_DRAWS, obstacles: [5, 5], .. }) => {}
            other => panic!("{other:?}"),
        }
        let beyond = ProblemSetConfig { count: 1, distance: [1.5, 2.0], ..Default::default() };
        assert!(matches!(random_problems(&arm, &beyond), Err(PlanError::NoProblem { .. })));
        for bad in [
            ProblemSetConfig { count: MAX_PROBLEMS + 1, ..Default::default() },
            ProblemSetConfig { obstacles: [1, MAX_OBSTACLES + 1], ..Default::default() },
        ] {
            assert!(matches!(bad.validate(), Err(PlanError::InvalidConfig { .. })), "{bad:?}");
        }
    }

    #[test]
    fn lattices_over_many_joints_are_refused() {
        let arm = PlanarArm {
            link_lengths: vec![0.1; MAX_LATTICE_DOF + 1],
            joint_limits: vec![[-3.0, 3.0]; MAX_LATTICE_DOF + 1],
            ..PlanarArm::three_link()
        };
        let sh = ShortestConfig { lattice: vec![100.0], ..Default::default() };
        assert!(matches!(sh.validate(&arm), Err(PlanError::InvalidConfig { field: "lattice", .. })));
        let space = BoxSpace::new(&arm.joint_limits);
        let checker = ArmBatchChecker::new(&arm, &[]).unwrap();
        let (a, b) = (vec![0.0; arm.dof()], vec![0.5; arm.dof()]);
        assert_eq!(crate::reference::lattice_path(&space, &checker, &a, &b, 100.0, 0.02), None);
    }
}
