//! The Panda's validity checker for `pgvl-plan`'s planners: a configuration is valid when it is
//! within the joint limits (Franka's by default), no fine sphere of the model overlaps an obstacle, and no two links of a
//! [`SELF_PAIRS`] pair touch: by their spheres, or for the wrist's pairs ([`WRIST_PAIRS`]) by the
//! table of their meshes' contacts.

use pgvl_plan::{BatchValidityChecker, ValidityChecker};

use crate::kinematics::{DOF, Frames, JOINT_LIMITS, Link, MAX_OPENING, forward_open};
use crate::obstacle::{Obstacle, ObstacleError, Shape};
use crate::spheres::{FINE, LINKS, SELF_PAIRS, WRIST_PAIRS, wrist};

mod lanes;
mod motion;

pub use motion::Motions;

/// A checker that cannot be built: a malformed obstacle or setting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckerError {
    /// An obstacle's field.
    #[error(transparent)]
    Obstacle(#[from] ObstacleError),
    /// One of the checker's own settings.
    #[error("`{field}` = {value}: expected {expected}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
}

/// An obstacle as the checker tests it: its shape and a ball about its centre that holds it.
#[derive(Debug, Clone, Copy)]
struct Placed {
    shape: Shape,
    /// The same in `f32`, for the lanes.
    lane: lanes::LaneShape,
}

/// The checker of one scene.
#[derive(Debug, Clone)]
pub struct PandaChecker {
    obstacles: Vec<Placed>,
    /// Added to every sphere's radius against obstacles.
    margin: f64,
    /// Each finger's distance from the middle.
    opening: f64,
    /// The self-pairs checked by spheres, as indices into [`LINK_NODES`].
    pairs: Vec<(usize, usize)>,
    /// Each joint's `[min, max]`.
    limits: [[f64; 2]; DOF],
    /// Whether [`first_invalid`](BatchValidityChecker::first_invalid) runs its AVX2 build.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    avx2: bool,
}

impl PandaChecker {
    /// The checker of `obstacles`, each checked ([`Obstacle::validate`]).
    pub fn new(obstacles: &[Obstacle]) -> Result<Self, CheckerError> {
        Self::with_margin(obstacles, 0.0)
    }

    /// [`PandaChecker::new`] keeping `margin` (metres, ≥ 0) between the spheres and the
    /// obstacles.
    pub fn with_margin(obstacles: &[Obstacle], margin: f64) -> Result<Self, CheckerError> {
        Self::with_hand(obstacles, margin, 0.0)
    }

    /// [`PandaChecker::with_margin`] with the fingers `opening` apart from the middle each
    /// (metres, 0 to [`MAX_OPENING`]; see [`forward_open`]). With the fingers open, link 5 is
    /// checked against them by spheres (the wrist's table holds the closed fingers, so it stays
    /// conservative for link 7 and the hand).
    pub fn with_hand(obstacles: &[Obstacle], margin: f64, opening: f64) -> Result<Self, CheckerError> {
        for (i, o) in obstacles.iter().enumerate() {
            o.validate(i)?;
        }
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(CheckerError::Setting {
                field: "margin",
                value: margin.to_string(),
                expected: "a finite margin >= 0 (metres)",
            });
        }
        if !(0.0..=MAX_OPENING).contains(&opening) {
            return Err(CheckerError::Setting {
                field: "opening",
                value: opening.to_string(),
                expected: "a finger opening from 0 to 0.08 (metres)",
            });
        }
        let fingers = |l: Link| matches!(l, Link::LeftFinger | Link::RightFinger);
        let index = |l: Link| LINKS.iter().position(|&k| k == l).unwrap_or(0);
        let pairs = SELF_PAIRS
            .iter()
            .filter(|p| !WRIST_PAIRS.contains(p) || (opening > 0.0 && fingers(p.1)))
            .map(|&(a, b)| (index(a), index(b)))
            .collect();
        let obstacles = obstacles
            .iter()
            .map(|o| {
                let shape = o.shape();
                Placed { shape, lane: lanes::LaneShape::of(&shape, shape.bounding_radius()) }
            })
            .collect();
        Ok(Self { obstacles, margin, opening, pairs, limits: JOINT_LIMITS, avx2: pgvl_plan::cpu_has_avx2() })
    }

    /// The checker with joint limits `limits` (`[min, max]` per joint, radians) instead of
    /// [`JOINT_LIMITS`]: [`VAMP_LIMITS`](crate::kinematics::VAMP_LIMITS), for instance. Joints 6
    /// and 7 must stay within the wrist's table, which spans `VAMP_LIMITS`.
    pub fn with_limits(mut self, limits: [[f64; 2]; DOF]) -> Result<Self, CheckerError> {
        let table = wrist::RANGE;
        for (j, &[lo, hi]) in limits.iter().enumerate() {
            let inside = match j {
                5 | 6 => lo >= table[j - 5][0] && hi <= table[j - 5][1],
                _ => true,
            };
            if !(lo.is_finite() && hi.is_finite() && lo < hi && inside) {
                return Err(CheckerError::Setting {
                    field: "limits",
                    value: format!("joint {}: [{lo}, {hi}]", j + 1),
                    expected: "a finite min below the max, joints 6 and 7 within the wrist's table (VAMP_LIMITS)",
                });
            }
        }
        self.limits = limits;
        Ok(self)
    }

    /// The joint limits it checks.
    pub fn limits(&self) -> &[[f64; 2]; DOF] {
        &self.limits
    }

    /// Every frame at `q`, with this checker's finger opening.
    fn frames(&self, q: &[f64; DOF]) -> Frames {
        forward_open(q, self.opening)
    }

    /// Whether the model's fine spheres at `q` (each grown by the margin) overlap an obstacle.
    pub fn hits_obstacle(&self, q: &[f64; DOF]) -> bool {
        let f = lanes::link_frames(&q.map(|v| [v]), self.opening);
        self.any_obstacle_hit::<1>(&f)
    }

    /// The least gap at `q` between a fine sphere of the model and an obstacle (negative where
    /// they overlap; infinite without obstacles), the margin not counted.
    pub fn obstacle_clearance(&self, q: &[f64; DOF]) -> f64 {
        let frames = self.frames(q);
        FINE.iter()
            .map(|s| (frames[s.link as usize].apply(s.centre), s.radius))
            .flat_map(|(c, r)| self.obstacles.iter().map(move |o| o.shape.signed_distance(c) - r))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether two links of a [`SELF_PAIRS`] pair touch at `q`.
    pub fn hits_itself(&self, q: &[f64; DOF]) -> bool {
        let f = lanes::link_frames(&q.map(|v| [v]), self.opening);
        wrist::hits(q[5], q[6]) || self.any_self_hit::<1>(&f)
    }

    /// The check of a batch, for the portable build (inlined into
    /// [`first_invalid`](BatchValidityChecker::first_invalid)) and for the AVX2 build
    /// ([`first_invalid_avx2`]): the same operations, so the same answers.
    #[inline(always)]
    fn first_invalid_in(&self, states: &[f64]) -> Option<usize> {
        assert!(states.len().is_multiple_of(DOF), "{} values are not whole 7-joint states", states.len());
        let count = states.len() / DOF;
        for group in (0..count).step_by(LANES) {
            // A last, short group repeats its last state in the unused lanes.
            let at = |l: usize| (group + l).min(count - 1) * DOF;
            let lanes: [[f64; LANES]; DOF] =
                std::array::from_fn(|j| std::array::from_fn(|l| states[at(l) + j]));
            // The batch first; where it fails, its states one by one (the same verdicts).
            if self.any_invalid(&lanes) {
                let first = (0..LANES.min(count - group)).find(|&l| self.any_invalid(&lanes.map(|j| [j[l]])));
                if let Some(l) = first {
                    return Some(group + l);
                }
            }
        }
        None
    }
}

/// Configurations checked together by [`PandaChecker::first_invalid`](BatchValidityChecker::first_invalid).
pub const LANES: usize = 8;

/// [`PandaChecker::first_invalid_in`] compiled for AVX2: four lanes of `f64` per instruction.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn first_invalid_avx2(checker: &PandaChecker, states: &[f64]) -> Option<usize> {
    checker.first_invalid_in(states)
}

impl ValidityChecker for PandaChecker {
    fn is_valid(&self, q: &[f64]) -> bool {
        let Ok(q) = <&[f64; DOF]>::try_from(q) else { return false };
        !self.any_invalid(&q.map(|v| [v]))
    }
}

impl BatchValidityChecker for PandaChecker {
    /// On an x86-64 CPU with AVX2, a build of the check for AVX2 (chosen when the checker is
    /// made, [`pgvl_plan::cpu_has_avx2`]), with the same answers as the portable build and as
    /// [`is_valid`](ValidityChecker::is_valid) one state at a time.
    ///
    /// # Panics
    /// When `states.len()` is not a multiple of 7.
    fn first_invalid(&self, states: &[f64]) -> Option<usize> {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU has AVX2, all that `first_invalid_avx2`
            // needs.
            return unsafe { first_invalid_avx2(self, states) };
        }
        self.first_invalid_in(states)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::VAMP_LIMITS;

    use crate::scene::READY;

    #[test]
    fn the_ready_pose_is_free_and_a_box_at_the_hand_blocks_it() {
        let free = PandaChecker::new(&[]).unwrap();
        assert!(free.is_valid(&READY));
        let hand = crate::tcp(&READY).pos;
        let block =
            Obstacle::Cuboid { centre: hand, half_extents: [0.05; 3], orientation: [0.0, 0.0, 0.0, 1.0] };
        let blocked = PandaChecker::new(&[block]).unwrap();
        assert!(!blocked.is_valid(&READY) && blocked.hits_obstacle(&READY));
        // Out of the limits, or the wrong length: invalid.
        let mut q = READY;
        q[3] = 0.0;
        assert!(!free.is_valid(&q));
        assert!(!free.is_valid(&READY[..6]));
    }

    #[test]
    fn bad_settings_name_their_field() {
        let e = PandaChecker::with_hand(&[], 0.0, 0.1).unwrap_err();
        assert!(matches!(e, CheckerError::Setting { field: "opening", .. }), "{e}");
        let e = PandaChecker::with_margin(&[], -1.0).unwrap_err();
        assert!(matches!(e, CheckerError::Setting { field: "margin", .. }), "{e}");
        let bad = Obstacle::Sphere { centre: [0.0; 3], radius: 0.0 };
        assert!(matches!(PandaChecker::new(&[bad]).unwrap_err(), CheckerError::Obstacle(_)));
    }

    #[test]
    fn the_hand_folded_onto_the_base_collides_with_itself() {
        let free = PandaChecker::new(&[]).unwrap();
        // Shoulder and elbow folded down: the hand reaches the base.
        let folded = [0.0, 1.76, 0.0, -3.07, 0.0, 0.2, 0.0];
        assert!(free.hits_itself(&folded), "{:?}", crate::tcp(&folded).pos);
        assert!(!free.hits_itself(&READY));
    }

    #[test]
    fn eight_at_a_time_agrees_with_one_at_a_time_in_both_builds() {
        // A cluttered scene about the arm: boxes, cylinders and balls of 5-20 cm.
        let mut rng = pgvl_world::SplitMix64::new(11);
        let mut u = |lo: f64, hi: f64| lo + rng.uniform() * (hi - lo);
        let mut obstacles = Vec::new();
        for k in 0..12 {
            let centre = [u(-0.7, 0.7), u(-0.7, 0.7), u(0.0, 1.1)];
            let h = std::f64::consts::FRAC_PI_8 * k as f64;
            let orientation = [0.0, h.sin(), 0.0, h.cos()];
            obstacles.push(match k % 3 {
                0 => Obstacle::Cuboid {
                    centre,
                    half_extents: [u(0.05, 0.2), u(0.05, 0.2), u(0.05, 0.2)],
                    orientation,
                },
                1 => Obstacle::Cylinder {
                    centre,
                    radius: u(0.05, 0.15),
                    half_length: u(0.05, 0.2),
                    orientation,
                },
                _ => Obstacle::Sphere { centre, radius: u(0.05, 0.15) },
            });
        }
        let make =
            || PandaChecker::with_hand(&obstacles, 0.0, 0.065).unwrap().with_limits(VAMP_LIMITS).unwrap();
        let checker = make();
        let portable = pgvl_plan::with_portable_builds(make);
        assert!(!portable.avx2);
        let states: Vec<f64> = (0..4000 * DOF)
            .map(|i| {
                let [lo, hi] = VAMP_LIMITS[i % DOF];
                // A little past the limits too.
                u(lo - 0.1, hi + 0.1)
            })
            .collect();
        let one: Vec<bool> = states.chunks(DOF).map(|q| checker.is_valid(q)).collect();
        let valid = one.iter().filter(|&&v| v).count();
        assert!(valid > 400 && valid < 3600, "{valid} of 4000 valid: the scene should make both common");
        for size in [1, 3, 8, 16] {
            for (g, group) in states.chunks(size * DOF).enumerate() {
                let want = one[g * size..].iter().take(group.len() / DOF).position(|&v| !v);
                assert_eq!(checker.first_invalid(group), want, "groups of {size}, group {g}");
                assert_eq!(
                    portable.first_invalid(group),
                    want,
                    "portable build, groups of {size}, group {g}"
                );
            }
        }
    }
}
