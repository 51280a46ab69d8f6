//! The Panda's validity checker for `pgvl-plan`'s planners: a configuration is valid when it is
//! within the joint limits, no sphere of the model overlaps an obstacle, and no two links of a
//! [`SELF_PAIRS`] pair touch: by their spheres, or for the wrist's pairs ([`WRIST_PAIRS`]) by the
//! table of their meshes' contacts.

use pgvl_plan::ValidityChecker;

use crate::kinematics::{DOF, Link, MAX_OPENING, forward_open, within_limits};
use crate::obstacle::{Obstacle, ObstacleError, Shape};
use crate::spheres::{COUNT, SELF_PAIRS, SPHERES, WRIST_PAIRS, placed, wrist};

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

/// The checker of one scene.
#[derive(Debug, Clone)]
pub struct PandaChecker {
    shapes: Vec<Shape>,
    /// Added to every sphere's radius against obstacles.
    margin: f64,
    /// Each finger's distance from the middle.
    opening: f64,
    /// Index ranges of the spheres of each self-pair but the wrist's in [`SPHERES`].
    pairs: Vec<(std::ops::Range<usize>, std::ops::Range<usize>)>,
}

/// The indices of `link`'s spheres in [`SPHERES`] (they are contiguous).
fn range(link: crate::Link) -> std::ops::Range<usize> {
    let first = SPHERES.iter().position(|s| s.link == link).unwrap_or(0);
    let n = SPHERES.iter().filter(|s| s.link == link).count();
    first..first + n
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
        let pairs = SELF_PAIRS
            .iter()
            .filter(|p| !WRIST_PAIRS.contains(p) || (opening > 0.0 && fingers(p.1)))
            .map(|&(a, b)| (range(a), range(b)))
            .collect();
        Ok(Self { shapes: obstacles.iter().map(Obstacle::shape).collect(), margin, opening, pairs })
    }

    /// Every sphere placed at `q`, with this checker's finger opening.
    fn spheres(&self, q: &[f64; DOF]) -> [[f64; 4]; COUNT] {
        placed(&forward_open(q, self.opening))
    }

    /// Whether the model's spheres at `q` (each grown by the margin) overlap an obstacle.
    pub fn hits_obstacle(&self, q: &[f64; DOF]) -> bool {
        self.spheres_hit_obstacle(&self.spheres(q))
    }

    fn spheres_hit_obstacle(&self, spheres: &[[f64; 4]; COUNT]) -> bool {
        spheres.iter().any(|s| self.shapes.iter().any(|o| o.touches([s[0], s[1], s[2]], s[3] + self.margin)))
    }

    /// The least gap at `q` between a sphere of the model and an obstacle (negative where they
    /// overlap; infinite without obstacles), the margin not counted.
    pub fn obstacle_clearance(&self, q: &[f64; DOF]) -> f64 {
        let spheres = self.spheres(q);
        spheres
            .iter()
            .flat_map(|s| self.shapes.iter().map(move |o| o.signed_distance([s[0], s[1], s[2]]) - s[3]))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether two links of a [`SELF_PAIRS`] pair touch at `q`.
    pub fn hits_itself(&self, q: &[f64; DOF]) -> bool {
        wrist::hits(q[5], q[6]) || self.spheres_hit_each_other(&self.spheres(q))
    }

    fn spheres_hit_each_other(&self, s: &[[f64; 4]; COUNT]) -> bool {
        self.pairs.iter().any(|(a, b)| {
            a.clone().any(|i| {
                b.clone().any(|j| {
                    let d = [s[i][0] - s[j][0], s[i][1] - s[j][1], s[i][2] - s[j][2]];
                    let r = s[i][3] + s[j][3];
                    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r * r
                })
            })
        })
    }
}

impl ValidityChecker for PandaChecker {
    fn is_valid(&self, q: &[f64]) -> bool {
        let Ok(q) = <&[f64; DOF]>::try_from(q) else { return false };
        if !within_limits(q) || wrist::hits(q[5], q[6]) {
            return false;
        }
        // The kinematics once for both tests.
        let spheres = self.spheres(q);
        !self.spheres_hit_obstacle(&spheres) && !self.spheres_hit_each_other(&spheres)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A configuration the Panda's documentation shows as its ready pose.
    const READY: [f64; DOF] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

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
}
