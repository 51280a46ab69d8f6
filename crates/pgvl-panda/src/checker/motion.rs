//! [`PandaChecker`]'s motions checked eight states at a time, a batch stopping at the first
//! contact in any of its states: the answer of [`pgvl_plan::motion_valid`] (the same states, each
//! with the same verdict), in less time than one state at a time or
//! [`pgvl_plan::Batched`]'s first-invalid search.

use pgvl_plan::{MotionCheck, StateSpace, ValidityChecker};

use super::{LANES, PandaChecker};
use crate::kinematics::DOF;
use crate::spheres::wrist;

/// A [`MotionCheck`] for `pgvl-plan`'s planners: `rrt_connect(&space, &Motions(&checker), ..)`.
/// States are valid exactly when [`PandaChecker::is_valid`](ValidityChecker::is_valid) says so;
/// a motion from `a` to `b` is valid when `b` and the `n - 1` states between (`n` = the distance
/// over the resolution, rounded up; `a` is assumed valid) are, as [`pgvl_plan::motion_valid`]
/// checks them, and when no configuration of the motion makes the wrist touch itself (joints 6
/// and 7 move along a straight segment, which [`wrist::segment_hits`] checks whole, so that no
/// contact between the checked states is missed there). The states are checked in batches of [`LANES`] spread evenly along the motion (counted
/// back from `b`, batch `k` of `B` holds the states `k`, `k + B`, `k + 2B`, ... steps from it; `b`
/// itself goes first), so that a contact anywhere is found within a few batches.
#[derive(Debug, Clone, Copy)]
pub struct Motions<'a>(pub &'a PandaChecker);

impl<S: StateSpace + ?Sized> MotionCheck<S> for Motions<'_> {
    fn state(&self, q: &[f64]) -> bool {
        self.0.is_valid(q)
    }

    fn motion(&self, space: &S, a: &[f64], b: &[f64], resolution: f64) -> bool {
        if a.len() != DOF || b.len() != DOF {
            return false;
        }
        // States `i / n` of the way for `i` in `1..=n`: `b` and the `n - 1` between.
        let n = ((space.distance(a, b) / resolution).ceil() as usize).max(1);
        let batches = n.div_ceil(LANES);
        let mut q = [0.0; DOF];
        for k in 0..batches {
            let mut lanes = [[0.0; LANES]; DOF];
            for l in 0..LANES {
                // Counted from `b` (state `n`, the first batch's first lane); a last, short
                // column repeats the batch's last state in the unused lanes.
                let from_b = (k + l * batches).min(k + (n - 1 - k) / batches * batches);
                if from_b == 0 {
                    q.copy_from_slice(b);
                } else {
                    space.interpolate(a, b, (n - from_b) as f64 / n as f64, &mut q);
                }
                for (lane, v) in lanes.iter_mut().zip(q) {
                    lane[l] = v;
                }
            }
            if self.0.any_invalid_batch(&lanes) {
                return false;
            }
        }
        // Last: most motions a planner tries fail on their states, and this one's answer is the
        // same in either order.
        !wrist::segment_hits([a[5], a[6]], [b[5], b[6]])
    }
}

impl PandaChecker {
    /// Whether any of [`LANES`] configurations (`q[joint][lane]`) is invalid, in the AVX2 build
    /// where the CPU has it.
    pub(crate) fn any_invalid_batch(&self, q: &[[f64; LANES]; DOF]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU has AVX2, all that `any_invalid_avx2` needs.
            return unsafe { any_invalid_avx2(self, q) };
        }
        self.any_invalid(q)
    }
}

/// [`PandaChecker::any_invalid`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn any_invalid_avx2(checker: &PandaChecker, q: &[[f64; LANES]; DOF]) -> bool {
    checker.any_invalid(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Obstacle;
    use crate::kinematics::VAMP_LIMITS;
    use pgvl_plan::{BoxSpace, motion_valid};

    #[test]
    fn motions_get_the_one_by_one_answer_and_the_wrist_segment_in_both_builds() {
        let mut rng = pgvl_world::SplitMix64::new(21);
        let mut u = |lo: f64, hi: f64| lo + rng.uniform() * (hi - lo);
        let obstacles: Vec<Obstacle> = (0..10)
            .map(|k| {
                let centre = [u(-0.7, 0.7), u(-0.7, 0.7), u(0.0, 1.1)];
                if k % 2 == 0 {
                    Obstacle::Cuboid {
                        centre,
                        half_extents: [u(0.05, 0.15); 3],
                        orientation: [0.0, 0.0, 0.0, 1.0],
                    }
                } else {
                    Obstacle::Sphere { centre, radius: u(0.05, 0.12) }
                }
            })
            .collect();
        let make =
            || PandaChecker::with_hand(&obstacles, 0.0, 0.065).unwrap().with_limits(VAMP_LIMITS).unwrap();
        let (checker, portable) = (make(), pgvl_plan::with_portable_builds(make));
        let space = BoxSpace::new(&VAMP_LIMITS);
        let (mut valid, mut checked) = (0, 0);
        while checked < 600 {
            let a: Vec<f64> = VAMP_LIMITS.iter().map(|&[lo, hi]| u(lo, hi)).collect();
            if !checker.is_valid(&a) {
                continue;
            }
            // Short and long motions: 1 to about 100 states.
            let reach = [0.01, 0.2, 1.0, 3.0][checked % 4];
            let b: Vec<f64> = a.iter().map(|v| v + u(-reach, reach)).collect();
            let want = motion_valid(&space, &checker, &a, &b, 1.0 / 32.0)
                && !wrist::segment_hits([a[5], a[6]], [b[5], b[6]]);
            assert_eq!(Motions(&checker).motion(&space, &a, &b, 1.0 / 32.0), want, "{a:?} -> {b:?}");
            assert_eq!(Motions(&portable).motion(&space, &a, &b, 1.0 / 32.0), want);
            valid += usize::from(want);
            checked += 1;
        }
        assert!(valid > 100 && valid < 500, "{valid} of 600 motions valid");
    }
}
