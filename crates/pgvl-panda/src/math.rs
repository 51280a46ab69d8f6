//! The little 3-D algebra the Panda needs: vectors and rigid transforms (a rotation matrix and a
//! translation), in `f64`.

/// A point or a direction.
pub type Vec3 = [f64; 3];

/// `a + b`.
#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a · b`.
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `s a`.
#[inline]
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `|a|`.
#[inline]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// A rigid transform: `p ↦ rot · p + pos`. `rot` is row-major.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iso {
    /// The rotation, row by row.
    pub rot: [[f64; 3]; 3],
    /// The translation.
    pub pos: Vec3,
}

impl Iso {
    /// The identity.
    pub const IDENTITY: Self =
        Self { rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], pos: [0.0; 3] };

    /// A translation.
    pub fn translation(pos: Vec3) -> Self {
        Self { pos, ..Self::IDENTITY }
    }

    /// A rotation by `angle` about `x`.
    pub fn rot_x(angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Self { rot: [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], pos: [0.0; 3] }
    }

    /// A rotation by `angle` about `z`.
    pub fn rot_z(angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Self { rot: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], pos: [0.0; 3] }
    }

    /// `self ∘ other`: `other` first, then `self`.
    pub fn then(&self, other: &Self) -> Self {
        let mut rot = [[0.0; 3]; 3];
        for (i, row) in rot.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.rot[i][k] * other.rot[k][j]).sum();
            }
        }
        Self { rot, pos: self.apply(other.pos) }
    }

    /// The image of point `p`.
    #[inline]
    pub fn apply(&self, p: Vec3) -> Vec3 {
        add(self.rotate(p), self.pos)
    }

    /// The image of direction `v` (the rotation alone).
    #[inline]
    pub fn rotate(&self, v: Vec3) -> Vec3 {
        [dot(self.rot[0], v), dot(self.rot[1], v), dot(self.rot[2], v)]
    }

    /// The preimage of direction `v` (the inverse rotation).
    #[inline]
    pub fn unrotate(&self, v: Vec3) -> Vec3 {
        let r = &self.rot;
        [
            r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
            r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
            r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
        ]
    }

    /// The preimage of point `p`.
    #[inline]
    pub fn unapply(&self, p: Vec3) -> Vec3 {
        self.unrotate(sub(p, self.pos))
    }

    /// The rotation from roll, pitch and yaw (URDF's `rpy`: `Rz(yaw) · Ry(pitch) · Rx(roll)`).
    pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> Self {
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sy, cy) = yaw.sin_cos();
        Self {
            rot: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
            pos: [0.0; 3],
        }
    }

    /// The rotation from a unit quaternion `(x, y, z, w)` (normalised here).
    pub fn from_quaternion([x, y, z, w]: [f64; 4]) -> Self {
        let n = (x * x + y * y + z * z + w * w).sqrt();
        let (x, y, z, w) = (x / n, y / n, z / n, w / n);
        Self {
            rot: [
                [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
                [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
                [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
            ],
            pos: [0.0; 3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        norm(sub(a, b)) < 1e-12
    }

    #[test]
    fn transforms_compose_and_invert() {
        let t = Iso::translation([1.0, 2.0, 3.0]).then(&Iso::rot_z(0.7)).then(&Iso::rot_x(-1.1));
        let p = [0.3, -0.2, 0.9];
        assert!(close(t.unapply(t.apply(p)), p));
        assert!(close(Iso::rot_z(std::f64::consts::FRAC_PI_2).apply([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        assert!(close(Iso::rot_x(std::f64::consts::FRAC_PI_2).apply([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]));
        let q = Iso::from_quaternion([0.0, 0.0, (0.35f64).sin(), (0.35f64).cos()]);
        let r = Iso::rot_z(0.7);
        for i in 0..3 {
            assert!(close(q.rot[i], r.rot[i]));
        }
        let e = Iso::from_rpy(0.0, 0.0, 0.7);
        for i in 0..3 {
            assert!(close(e.rot[i], r.rot[i]));
        }
    }
}
