//! Obstacles for the Panda: boxes and cylinders in any orientation, and spheres, with their
//! signed distances (negative inside), which the collision model tests its spheres against.

use serde::{Deserialize, Serialize};

use crate::math::{Iso, Vec3, norm, sub};

/// A malformed obstacle: the field and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("obstacle {index}: `{field}` = {value}: expected {expected}")]
pub struct ObstacleError {
    /// The obstacle's index in its list.
    pub index: usize,
    /// The field.
    pub field: &'static str,
    /// Its value as written.
    pub value: String,
    /// What it must be.
    pub expected: &'static str,
}

/// An obstacle as a scene file writes it. `orientation` is a unit quaternion `[x, y, z, w]` (it
/// is normalised; the identity when left out); a cylinder's axis is its local `z`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Obstacle {
    /// A box of half sides `half_extents` about `centre`.
    Cuboid {
        /// The centre.
        centre: Vec3,
        /// Half of each side, along the box's local axes.
        half_extents: Vec3,
        /// The box's rotation.
        #[serde(default = "identity")]
        orientation: [f64; 4],
    },
    /// A solid cylinder of `radius` whose axis runs `half_length` either side of `centre`.
    Cylinder {
        /// The centre.
        centre: Vec3,
        /// The radius.
        radius: f64,
        /// Half of the length along the axis.
        half_length: f64,
        /// The cylinder's rotation (its axis is the rotated `z`).
        #[serde(default = "identity")]
        orientation: [f64; 4],
    },
    /// A ball.
    Sphere {
        /// The centre.
        centre: Vec3,
        /// The radius.
        radius: f64,
    },
}

fn identity() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

/// An obstacle ready for distance queries: its pose as a transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape {
    /// Local frame → base frame.
    pub pose: Iso,
    /// What it is in its local frame.
    pub kind: ShapeKind,
}

/// A [`Shape`]'s geometry in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    /// Half sides.
    Cuboid(Vec3),
    /// Radius and half length along `z`.
    Cylinder(f64, f64),
    /// Radius.
    Sphere(f64),
}

impl Obstacle {
    /// Checks the obstacle (`index`: its place in its list, for the message): finite values,
    /// sizes > 0, a non-zero quaternion.
    pub fn validate(&self, index: usize) -> Result<(), ObstacleError> {
        let bad = |field, value: String, expected| Err(ObstacleError { index, field, value, expected });
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let positive = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x > 0.0);
        let (centre, orientation) = match self {
            Obstacle::Cuboid { centre, half_extents, orientation } => {
                if !positive(half_extents) {
                    return bad(
                        "half_extents",
                        format!("{half_extents:?}"),
                        "three finite sizes > 0 (metres)",
                    );
                }
                (centre, Some(orientation))
            }
            Obstacle::Cylinder { centre, radius, half_length, orientation } => {
                if !positive(&[*radius]) {
                    return bad("radius", radius.to_string(), "a finite radius > 0 (metres)");
                }
                if !positive(&[*half_length]) {
                    return bad("half_length", half_length.to_string(), "a finite half length > 0 (metres)");
                }
                (centre, Some(orientation))
            }
            Obstacle::Sphere { centre, radius } => {
                if !positive(&[*radius]) {
                    return bad("radius", radius.to_string(), "a finite radius > 0 (metres)");
                }
                (centre, None)
            }
        };
        if !finite(centre) {
            return bad("centre", format!("{centre:?}"), "three finite coordinates (metres)");
        }
        if let Some(q) = orientation
            && (!finite(q) || q.iter().map(|v| v * v).sum::<f64>() < 1e-12)
        {
            return bad("orientation", format!("{q:?}"), "a quaternion [x, y, z, w], finite and not zero");
        }
        Ok(())
    }

    /// The obstacle ready for distance queries (call [`Obstacle::validate`] first).
    pub fn shape(&self) -> Shape {
        let placed = |centre: &Vec3, q: &[f64; 4]| Iso { pos: *centre, ..Iso::from_quaternion(*q) };
        match self {
            Obstacle::Cuboid { centre, half_extents, orientation } => {
                Shape { pose: placed(centre, orientation), kind: ShapeKind::Cuboid(*half_extents) }
            }
            Obstacle::Cylinder { centre, radius, half_length, orientation } => {
                Shape { pose: placed(centre, orientation), kind: ShapeKind::Cylinder(*radius, *half_length) }
            }
            Obstacle::Sphere { centre, radius } => {
                Shape { pose: Iso::translation(*centre), kind: ShapeKind::Sphere(*radius) }
            }
        }
    }
}

impl Shape {
    /// The signed distance from point `p` to the shape: positive outside, negative inside (the
    /// depth to the nearest surface).
    #[inline]
    pub fn signed_distance(&self, p: Vec3) -> f64 {
        let l = self.pose.unapply(p);
        match self.kind {
            ShapeKind::Sphere(r) => norm(l) - r,
            ShapeKind::Cuboid(h) => {
                let q = [l[0].abs() - h[0], l[1].abs() - h[1], l[2].abs() - h[2]];
                let outside = norm([q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)]);
                outside + q[0].max(q[1]).max(q[2]).min(0.0)
            }
            ShapeKind::Cylinder(r, h) => {
                let d = [(l[0] * l[0] + l[1] * l[1]).sqrt() - r, l[2].abs() - h];
                let outside = (d[0].max(0.0).powi(2) + d[1].max(0.0).powi(2)).sqrt();
                outside + d[0].max(d[1]).min(0.0)
            }
        }
    }

    /// The radius of the smallest ball about the shape's centre that holds the shape.
    pub fn bounding_radius(&self) -> f64 {
        match self.kind {
            ShapeKind::Sphere(r) => r,
            ShapeKind::Cuboid(h) => norm(h),
            ShapeKind::Cylinder(r, h) => (r * r + h * h).sqrt(),
        }
    }

    /// Whether a ball of radius `r` about `c` overlaps the shape.
    #[inline]
    pub fn touches(&self, c: Vec3, r: f64) -> bool {
        self.signed_distance(c) < r
    }
}

/// The distance between two points.
pub fn distance(a: Vec3, b: Vec3) -> f64 {
    norm(sub(a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn signed_distances_of_each_shape() {
        let cube = Obstacle::Cuboid {
            centre: [1.0, 0.0, 0.0],
            half_extents: [0.5, 0.2, 0.1],
            orientation: identity(),
        };
        let s = cube.shape();
        assert!(close(s.signed_distance([2.0, 0.0, 0.0]), 0.5));
        assert!(close(s.signed_distance([1.0, 0.0, 0.0]), -0.1), "inside: to the nearest face");
        assert!(close(s.signed_distance([1.5 + 0.3, 0.2 + 0.4, 0.0]), 0.5), "to the edge");
        // Turned a quarter about z: its long side now runs along y.
        let h = std::f64::consts::FRAC_PI_4;
        let turned = Obstacle::Cuboid {
            centre: [0.0; 3],
            half_extents: [0.5, 0.2, 0.1],
            orientation: [0.0, 0.0, h.sin(), h.cos()],
        };
        assert!(close(turned.shape().signed_distance([0.0, 0.9, 0.0]), 0.4));
        let cyl =
            Obstacle::Cylinder { centre: [0.0; 3], radius: 0.1, half_length: 0.5, orientation: identity() };
        let c = cyl.shape();
        assert!(close(c.signed_distance([0.3, 0.0, 0.0]), 0.2));
        assert!(close(c.signed_distance([0.0, 0.0, 0.7]), 0.2));
        assert!(close(c.signed_distance([0.0, 0.0, 0.0]), -0.1));
        assert!(close(c.signed_distance([0.4, 0.0, 0.9]), 0.5), "to the rim");
        let ball = Obstacle::Sphere { centre: [0.0, 0.0, 1.0], radius: 0.25 };
        assert!(ball.shape().touches([0.0, 0.0, 1.5], 0.26) && !ball.shape().touches([0.0, 0.0, 1.5], 0.24));
    }

    #[test]
    fn malformed_obstacles_name_their_field() {
        let e = Obstacle::Sphere { centre: [0.0; 3], radius: -1.0 }.validate(3).unwrap_err();
        assert_eq!((e.index, e.field), (3, "radius"));
        let e = Obstacle::Cuboid {
            centre: [f64::NAN, 0.0, 0.0],
            half_extents: [1.0; 3],
            orientation: identity(),
        }
        .validate(0)
        .unwrap_err();
        assert_eq!(e.field, "centre");
        let e = Obstacle::Cylinder { centre: [0.0; 3], radius: 0.1, half_length: 0.2, orientation: [0.0; 4] }
            .validate(0)
            .unwrap_err();
        assert_eq!(e.field, "orientation");
        let json = r#"{"type": "cuboid", "centre": [0, 0, 0], "half_extents": [1, 1, 1], "colour": 1}"#;
        assert!(serde_json::from_str::<Obstacle>(json).unwrap_err().to_string().contains("colour"));
    }
}
