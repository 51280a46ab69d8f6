//! The Panda's validity checker for `pgvl-plan`'s planners: a configuration is valid when it is
//! within the joint limits, no sphere of the model overlaps an obstacle, and no two links of a
//! [`SELF_PAIRS`] pair touch: by their spheres, or for the wrist's pairs ([`WRIST_PAIRS`]) by the
//! table of their meshes' contacts.

use pgvl_plan::ValidityChecker;

use crate::kinematics::{DOF, within_limits};
use crate::obstacle::{Obstacle, ObstacleError, Shape};
use crate::spheres::{SELF_PAIRS, SPHERES, WRIST_PAIRS, world_spheres, wrist};

/// The checker of one scene.
#[derive(Debug, Clone)]
pub struct PandaChecker {
    shapes: Vec<Shape>,
    /// Added to every sphere's radius against obstacles.
    margin: f64,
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
    pub fn new(obstacles: &[Obstacle]) -> Result<Self, ObstacleError> {
        Self::with_margin(obstacles, 0.0)
    }

    /// [`PandaChecker::new`] keeping `margin` (metres, ≥ 0) between the spheres and the
    /// obstacles.
    pub fn with_margin(obstacles: &[Obstacle], margin: f64) -> Result<Self, ObstacleError> {
        for (i, o) in obstacles.iter().enumerate() {
            o.validate(i)?;
        }
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(ObstacleError {
                index: 0,
                field: "margin",
                value: margin.to_string(),
                expected: "a finite margin >= 0 (metres)",
            });
        }
        let pairs = SELF_PAIRS
            .iter()
            .filter(|p| !WRIST_PAIRS.contains(p))
            .map(|&(a, b)| (range(a), range(b)))
            .collect();
        Ok(Self { shapes: obstacles.iter().map(Obstacle::shape).collect(), margin, pairs })
    }

    /// Whether the model's spheres at `q` (each grown by the margin) overlap an obstacle.
    pub fn hits_obstacle(&self, q: &[f64; DOF]) -> bool {
        let spheres = world_spheres(q);
        spheres.iter().any(|s| self.shapes.iter().any(|o| o.touches([s[0], s[1], s[2]], s[3] + self.margin)))
    }

    /// The least gap at `q` between a sphere of the model and an obstacle (negative where they
    /// overlap; infinite without obstacles), the margin not counted.
    pub fn obstacle_clearance(&self, q: &[f64; DOF]) -> f64 {
        let spheres = world_spheres(q);
        spheres
            .iter()
            .flat_map(|s| self.shapes.iter().map(move |o| o.signed_distance([s[0], s[1], s[2]]) - s[3]))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether two links of a [`SELF_PAIRS`] pair touch at `q`.
    pub fn hits_itself(&self, q: &[f64; DOF]) -> bool {
        if wrist::hits(q[5], q[6]) {
            return true;
        }
        let s = world_spheres(q);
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
        within_limits(q) && !self.hits_obstacle(q) && !self.hits_itself(q)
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
    fn the_hand_folded_onto_the_base_collides_with_itself() {
        let free = PandaChecker::new(&[]).unwrap();
        // Shoulder and elbow folded down: the hand reaches the base.
        let folded = [0.0, 1.76, 0.0, -3.07, 0.0, 0.2, 0.0];
        assert!(free.hits_itself(&folded), "{:?}", crate::tcp(&folded).pos);
        assert!(!free.hits_itself(&READY));
    }
}
