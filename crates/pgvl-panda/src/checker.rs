//! The Panda's validity checker for `pgvl-plan`'s planners: a configuration is valid when it is
//! within the joint limits (Franka's by default), no fine sphere of the model overlaps an obstacle, and no two links of a
//! [`SELF_PAIRS`] pair touch: by their spheres, or for the wrist's pairs ([`WRIST_PAIRS`]) by the
//! table of their meshes' contacts.

use pgvl_plan::ValidityChecker;

use crate::kinematics::{DOF, Frames, JOINT_LIMITS, Link, MAX_OPENING, forward_open, within};
use crate::math::{Vec3, dot, sub};
use crate::obstacle::{Obstacle, ObstacleError, Shape};
use crate::spheres::{COARSE, FINE, LINK_NODES, LINKS, Node, SELF_PAIRS, Sphere, WRIST_PAIRS, wrist};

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
    centre: Vec3,
    bound: f64,
}

impl Placed {
    /// Whether a ball of radius `r` about `c` overlaps the obstacle: the bounding ball first.
    #[inline]
    fn touches(&self, c: Vec3, r: f64) -> bool {
        let d = sub(c, self.centre);
        let reach = r + self.bound;
        dot(d, d) < reach * reach && self.shape.touches(c, r)
    }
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
}

/// `sphere` placed by `frame`: its centre in the base frame and its radius.
#[inline]
fn place(frames: &Frames, s: &Sphere) -> (Vec3, f64) {
    (frames[s.link as usize].apply(s.centre), s.radius)
}

#[inline]
fn overlap(a: (Vec3, f64), b: (Vec3, f64)) -> bool {
    let d = sub(a.0, b.0);
    let r = a.1 + b.1;
    dot(d, d) < r * r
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
                Placed { shape, centre: shape.pose.pos, bound: shape.bounding_radius() }
            })
            .collect();
        Ok(Self { obstacles, margin, opening, pairs, limits: JOINT_LIMITS })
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

    /// Whether the model's spheres at `q` (each grown by the margin) overlap an obstacle.
    pub fn hits_obstacle(&self, q: &[f64; DOF]) -> bool {
        self.frames_hit_obstacle(&self.frames(q))
    }

    /// Whether a fine sphere (grown by the margin) overlaps an obstacle, the tree descended only
    /// under nodes that do.
    fn frames_hit_obstacle(&self, frames: &Frames) -> bool {
        let m = self.margin;
        LINK_NODES.iter().any(|link| {
            let (c, r) = place(frames, &link.sphere);
            self.obstacles.iter().filter(|o| o.touches(c, r + m)).any(|o| {
                COARSE[link.children.clone()].iter().any(|coarse| {
                    let (c, r) = place(frames, &coarse.sphere);
                    o.touches(c, r + m)
                        && FINE[coarse.children.clone()].iter().any(|f| {
                            let (c, r) = place(frames, f);
                            o.touches(c, r + m)
                        })
                })
            })
        })
    }

    /// The least gap at `q` between a fine sphere of the model and an obstacle (negative where
    /// they overlap; infinite without obstacles), the margin not counted.
    pub fn obstacle_clearance(&self, q: &[f64; DOF]) -> f64 {
        let frames = self.frames(q);
        FINE.iter()
            .map(|s| place(&frames, s))
            .flat_map(|(c, r)| self.obstacles.iter().map(move |o| o.shape.signed_distance(c) - r))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether two links of a [`SELF_PAIRS`] pair touch at `q`.
    pub fn hits_itself(&self, q: &[f64; DOF]) -> bool {
        wrist::hits(q[5], q[6]) || self.frames_hit_each_other(&self.frames(q))
    }

    /// Whether two fine spheres of a pair checked by spheres overlap.
    fn frames_hit_each_other(&self, frames: &Frames) -> bool {
        let children = |n: &Node| COARSE[n.children.clone()].iter().map(|c| (c, place(frames, &c.sphere)));
        self.pairs.iter().any(|&(a, b)| {
            let (la, lb) = (&LINK_NODES[a], &LINK_NODES[b]);
            overlap(place(frames, &la.sphere), place(frames, &lb.sphere))
                && children(la).any(|(ca, pa)| {
                    children(lb).any(|(cb, pb)| {
                        overlap(pa, pb)
                            && FINE[ca.children.clone()].iter().any(|fa| {
                                let pa = place(frames, fa);
                                FINE[cb.children.clone()].iter().any(|fb| overlap(pa, place(frames, fb)))
                            })
                    })
                })
        })
    }
}

impl ValidityChecker for PandaChecker {
    fn is_valid(&self, q: &[f64]) -> bool {
        let Ok(q) = <&[f64; DOF]>::try_from(q) else { return false };
        if !within(q, &self.limits) || wrist::hits(q[5], q[6]) {
            return false;
        }
        // The kinematics once for both tests.
        let frames = self.frames(q);
        !self.frames_hit_obstacle(&frames) && !self.frames_hit_each_other(&frames)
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
