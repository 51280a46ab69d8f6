//! The geometry of a planar arm of revolute joints among circular obstacles: forward kinematics
//! and the capsule-against-circle collision test that planners and the obstacle worlds share.

use serde::{Deserialize, Serialize};

use crate::{Result, WorldError};

/// A planar serial arm. Joint `i` turns link `i` by `q[i]` relative to link `i - 1` (link 0
/// relative to the x axis), so link `i` points along `q[0] + ... + q[i]`. Each link is a capsule:
/// the segment between its two joints, inflated by `link_radius`. Links do not collide with each
/// other (a planar arm's links lie in one plane and pass over each other), only with obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanarArm {
    /// Length of each link, base first.
    pub link_lengths: Vec<f64>,
    /// The capsule radius of every link.
    pub link_radius: f64,
    /// Where joint 0 sits in the plane.
    pub base: [f64; 2],
    /// `[lo, hi]` of each joint angle, radians.
    pub joint_limits: Vec<[f64; 2]>,
}

/// A circular obstacle in the arm's plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Circle {
    /// The centre.
    pub center: [f64; 2],
    /// The radius (non-negative).
    pub radius: f64,
}

impl Circle {
    /// Checks that the circle is finite with a non-negative radius; `what` names it in the error.
    pub fn validate(&self, what: &'static str) -> Result<()> {
        if !(self.center[0].is_finite() && self.center[1].is_finite()) {
            return Err(bad(what, format!("{:?}", self.center), "a finite centre"));
        }
        if !(self.radius.is_finite() && self.radius >= 0.0) {
            return Err(bad(what, self.radius.to_string(), "a finite radius >= 0"));
        }
        Ok(())
    }
}

fn bad(field: &'static str, value: String, expected: &str) -> WorldError {
    WorldError::InvalidConfig { world: "arm", field, value, expected: expected.into() }
}

impl PlanarArm {
    /// The default arm of the reacher experiments: three links of 1.0, 0.8 and 0.6, radius 0.05,
    /// based at the origin; joint 0 within ±π, joints 1 and 2 within ±2.5 rad.
    pub fn three_link() -> Self {
        let pi = std::f64::consts::PI;
        Self {
            link_lengths: vec![1.0, 0.8, 0.6],
            link_radius: 0.05,
            base: [0.0, 0.0],
            joint_limits: vec![[-pi, pi], [-2.5, 2.5], [-2.5, 2.5]],
        }
    }

    /// Checks the arm: at least one link, finite positive lengths, a finite non-negative radius,
    /// a finite base, and one `lo < hi` limit per joint.
    pub fn validate(&self) -> Result<()> {
        if self.link_lengths.is_empty() {
            return Err(bad("link_lengths", "[]".into(), "at least one link"));
        }
        if let Some(l) = self.link_lengths.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
            return Err(bad("link_lengths", l.to_string(), "finite lengths > 0"));
        }
        if !(self.link_radius.is_finite() && self.link_radius >= 0.0) {
            return Err(bad("link_radius", self.link_radius.to_string(), "a finite radius >= 0"));
        }
        if !(self.base[0].is_finite() && self.base[1].is_finite()) {
            return Err(bad("base", format!("{:?}", self.base), "a finite point"));
        }
        if self.joint_limits.len() != self.link_lengths.len() {
            return Err(bad(
                "joint_limits",
                format!("{} limits", self.joint_limits.len()),
                &format!("one [lo, hi] per link ({})", self.link_lengths.len()),
            ));
        }
        if let Some(l) =
            self.joint_limits.iter().find(|[lo, hi]| !(lo.is_finite() && hi.is_finite() && lo < hi))
        {
            return Err(bad("joint_limits", format!("{l:?}"), "finite [lo, hi] with lo < hi"));
        }
        Ok(())
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.link_lengths.len()
    }

    /// The links of configuration `q` as segments `(from, to)`, base first, computed on the fly.
    pub fn links<'a>(&'a self, q: &'a [f64]) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + 'a {
        let mut at = self.base;
        let mut angle = 0.0;
        self.link_lengths.iter().zip(q).map(move |(l, qi)| {
            angle += qi;
            let from = at;
            at = [at[0] + l * angle.cos(), at[1] + l * angle.sin()];
            (from, at)
        })
    }

    /// The joint positions for configuration `q`: the base, then the end of each link
    /// (`dof + 1` points, the last one the end effector), written into `out`.
    pub fn joints_into(&self, q: &[f64], out: &mut Vec<[f64; 2]>) {
        out.clear();
        out.push(self.base);
        out.extend(self.links(q).map(|(_, to)| to));
    }

    /// Whether every joint of `q` lies within its limits (and `q` has one angle per joint).
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof() && q.iter().zip(&self.joint_limits).all(|(&v, &[lo, hi])| v >= lo && v <= hi)
    }

    /// Whether any link of configuration `q` touches any of `circles` (distance from the link's
    /// segment to the centre at most `radius + link_radius`).
    pub fn collides(&self, q: &[f64], circles: &[Circle]) -> bool {
        !circles.is_empty()
            && self.links(q).any(|(from, to)| {
                circles.iter().any(|c| {
                    let reach = c.radius + self.link_radius;
                    segment_point_distance_sq(from, to, c.center) <= reach * reach
                })
            })
    }

    /// Within the limits and free of collision.
    pub fn is_valid(&self, q: &[f64], circles: &[Circle]) -> bool {
        self.within_limits(q) && !self.collides(q, circles)
    }
}

/// Squared distance from point `p` to the segment `a`-`b`.
pub fn segment_point_distance_sq(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (px, py) = (p[0] - a[0], p[1] - a[1]);
    let len_sq = dx * dx + dy * dy;
    let t = if len_sq > 0.0 { ((px * dx + py * dy) / len_sq).clamp(0.0, 1.0) } else { 0.0 };
    let (ex, ey) = (px - t * dx, py - t * dy);
    ex * ex + ey * ey
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_kinematics_and_collision_by_hand() {
        let arm = PlanarArm {
            link_lengths: vec![1.0, 1.0],
            link_radius: 0.1,
            base: [0.0, 0.0],
            joint_limits: vec![[-3.0, 3.0], [-3.0, 3.0]],
        };
        arm.validate().unwrap();
        let mut j = Vec::new();
        arm.joints_into(&[std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2], &mut j);
        assert!((j[1][0]).abs() < 1e-12 && (j[1][1] - 1.0).abs() < 1e-12, "{j:?}");
        assert!((j[2][0] - 1.0).abs() < 1e-12 && (j[2][1] - 1.0).abs() < 1e-12, "{j:?}");
        // Straight along x: a circle at (1.5, 0.25) of radius 0.1 is 0.25 from the link, which
        // is more than 0.1 + 0.1; one of radius 0.2 touches it.
        let small = Circle { center: [1.5, 0.25], radius: 0.1 };
        let big = Circle { center: [1.5, 0.25], radius: 0.2 };
        assert!(!arm.collides(&[0.0, 0.0], &[small]));
        assert!(arm.collides(&[0.0, 0.0], &[big]));
        assert!(!arm.within_limits(&[0.0, 3.5]));
        assert!(!arm.within_limits(&[0.0]));
        assert!(arm.is_valid(&[0.0, 0.0], &[small]));
    }

    #[test]
    fn bad_arms_name_the_field() {
        let mut arm = PlanarArm::three_link();
        arm.link_radius = -1.0;
        assert!(arm.validate().unwrap_err().to_string().contains("link_radius"));
        let mut arm = PlanarArm::three_link();
        arm.joint_limits.pop();
        assert!(arm.validate().unwrap_err().to_string().contains("joint_limits"));
        let c = Circle { center: [0.0, 0.0], radius: -0.5 };
        assert!(c.validate("obstacles").unwrap_err().to_string().contains("radius >= 0"));
    }
}
