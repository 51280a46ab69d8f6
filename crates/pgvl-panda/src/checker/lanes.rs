//! The checks of `N` configurations at once, in fixed-size structure-of-arrays lanes
//! (`[f32; N]`, one value per configuration) that LLVM vectorises, eight to an AVX2 register:
//! forward kinematics with `pgvl-plan`'s table-and-polynomial `sin`/`cos` (in `f64`, then
//! rounded), the sphere tree against the obstacles and against itself. One configuration is
//! lanes of one, with the very same operations, so that [`PandaChecker`]'s one-by-one and batched
//! answers are identical, bit for bit, and so are those of its AVX2 build (no fused
//! multiply-add).
//!
//! `f32` rounding moves a computed sphere centre or distance by well under [`PAD`] within the
//! Panda's reach, so every fine sphere is tested grown by `PAD`, and each level above it by `PAD`
//! more than the level below (a coarse sphere by `2 · PAD`, a mid one by `3 · PAD`, a link's by
//! `4 · PAD`): a sphere that truly touches is found touching, and so is every sphere above it.

// Lane loops index several arrays by the lane at once.
#![allow(clippy::needless_range_loop)]

use pgvl_plan::sin_cos_lanes;

use super::PandaChecker;
use crate::kinematics::{DH, DOF, FINGER_OFFSET, HAND_YAW};
use crate::math::Vec3;
use crate::obstacle::{Shape, ShapeKind};
use crate::spheres::{COARSE, FINE, LINK_NODES, MID, Node, Sphere, wrist};

/// A point per lane: `p[axis][lane]`.
pub(crate) type Points<const N: usize> = [[f32; N]; 3];

/// What every fine sphere grows by in the tests (metres), for `f32` rounding; each level above
/// grows by as much again.
pub(crate) const PAD: f32 = 5e-5;

/// The growth of a fine sphere, a coarse one, a mid one and a link's, in the tests.
const PADS: [f32; 4] = [PAD, 2.0 * PAD, 3.0 * PAD, 4.0 * PAD];

/// An obstacle in `f32`, as the lanes test it: its centre, its rotation (local → base, row by
/// row), its shape and the radius of the ball about its centre that holds it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LaneShape {
    centre: [f32; 3],
    rot: [[f32; 3]; 3],
    kind: LaneKind,
    bound: f32,
}

#[derive(Debug, Clone, Copy)]
enum LaneKind {
    Sphere,
    Cuboid([f32; 3]),
    Cylinder(f32, f32),
}

impl LaneShape {
    /// `shape` in `f32`, `bound` the radius of its bounding ball (rounded up).
    pub(crate) fn of(shape: &Shape, bound: f64) -> Self {
        let kind = match shape.kind {
            ShapeKind::Sphere(_) => LaneKind::Sphere,
            ShapeKind::Cuboid(h) => LaneKind::Cuboid(h.map(|v| v as f32)),
            ShapeKind::Cylinder(r, h) => LaneKind::Cylinder(r as f32, h as f32),
        };
        Self {
            centre: shape.pose.pos.map(|v| v as f32),
            rot: shape.pose.rot.map(|row| row.map(|v| v as f32)),
            kind,
            bound: (bound as f32) * (1.0 + 1e-6),
        }
    }
}

/// A rigid transform per lane: `p ↦ r · p + t`, the rotation by columns, `r[column][row][lane]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame<const N: usize> {
    r: [Points<N>; 3],
    t: Points<N>,
}

impl<const N: usize> Frame<N> {
    const IDENTITY: Self = {
        let mut r = [[[0.0; N]; 3]; 3];
        r[0][0] = [1.0; N];
        r[1][1] = [1.0; N];
        r[2][2] = [1.0; N];
        Self { r, t: [[0.0; N]; 3] }
    };

    /// The image of the fixed point `p` in each lane.
    #[inline(always)]
    fn apply(&self, p: Vec3) -> Points<N> {
        let p = p.map(|v| v as f32);
        let mut out = [[0.0; N]; 3];
        for (i, o) in out.iter_mut().enumerate() {
            for l in 0..N {
                o[l] =
                    self.r[0][i][l] * p[0] + self.r[1][i][l] * p[1] + self.r[2][i][l] * p[2] + self.t[i][l];
            }
        }
        out
    }

    /// `self ∘ Rz(θ)`, `θ` per lane by its sine and cosine: columns 0 and 1 turn.
    #[inline(always)]
    fn turn_z(&mut self, s: &[f32; N], c: &[f32; N]) {
        let [c0, c1, _] = self.r;
        for i in 0..3 {
            for l in 0..N {
                self.r[0][i][l] = c[l] * c0[i][l] + s[l] * c1[i][l];
                self.r[1][i][l] = c[l] * c1[i][l] - s[l] * c0[i][l];
            }
        }
    }

    /// `self ∘ (a translation by `k` along the frame's axis `axis`)`.
    #[inline(always)]
    fn shift(&mut self, axis: usize, k: f64) {
        let k = k as f32;
        for i in 0..3 {
            for l in 0..N {
                self.t[i][l] += k * self.r[axis][i][l];
            }
        }
    }
}

/// A Denavit-Hartenberg twist α of the Panda: 0 or ±π/2 ([`DH`]), so that `Rx(α)` only swaps
/// and negates columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Twist {
    Zero,
    HalfTurnUp,
    HalfTurnDown,
}

/// Each joint's twist (then the flange's), from [`DH`].
pub(crate) const TWISTS: [Twist; DOF + 1] = {
    let mut out = [Twist::Zero; DOF + 1];
    let mut i = 0;
    while i < DOF + 1 {
        let alpha = DH[i].2;
        out[i] = if alpha == 0.0 {
            Twist::Zero
        } else if alpha > 0.0 {
            Twist::HalfTurnUp
        } else {
            Twist::HalfTurnDown
        };
        i += 1;
    }
    out
};

/// The frames of the 11 links with spheres ([`LINKS`](crate::spheres::LINKS)' order), per lane.
pub(crate) type LinkFrames<const N: usize> = [Frame<N>; 11];

/// Forward kinematics per lane (`q[joint][lane]`), each finger `opening` from the middle: the
/// modified Denavit-Hartenberg chain of [`forward_open`](crate::kinematics::forward_open),
/// `Rx(α) · Tx(a) · Rz(q) · Tz(d)` per joint, by columns (`Rx(±π/2)` swaps two columns and
/// negates one, `Rz` turns two).
#[inline(always)]
pub(crate) fn link_frames<const N: usize>(q: &[[f64; N]; DOF], opening: f64) -> LinkFrames<N> {
    let mut out = [Frame::IDENTITY; 11];
    let mut t = Frame::<N>::IDENTITY;
    for (i, &(a, d, _)) in DH.iter().enumerate() {
        if a != 0.0 {
            t.shift(0, a);
        }
        let [_, c1, c2] = t.r;
        match TWISTS[i] {
            Twist::Zero => {}
            Twist::HalfTurnUp => {
                t.r[1] = c2;
                t.r[2] = c1.map(|row| row.map(|v| -v));
            }
            Twist::HalfTurnDown => {
                t.r[1] = c2.map(|row| row.map(|v| -v));
                t.r[2] = c1;
            }
        }
        if i < DOF {
            let (s, c) = sin_cos_lanes(q[i]);
            t.turn_z(&s.map(|v| v as f32), &c.map(|v| v as f32));
        }
        if d != 0.0 {
            t.shift(2, d);
        }
        if i < DOF {
            out[i + 1] = t;
        }
    }
    // The hand: the flange turned by HAND_YAW about its z; the fingers along its ±y.
    let (s, c) = HAND_YAW.sin_cos();
    t.turn_z(&[s as f32; N], &[c as f32; N]);
    out[8] = t;
    let mut left = t;
    left.shift(1, opening);
    left.shift(2, FINGER_OFFSET);
    out[9] = left;
    let mut right = t;
    right.shift(1, -opening);
    right.shift(2, FINGER_OFFSET);
    out[10] = right;
    out
}

/// Whether a ball of radius `r` about each lane's `c` overlaps obstacle `o`: its bounding ball
/// first, then the shape (the ball's centre inside, or its distance to the shape below `r`).
#[inline(always)]
fn touches<const N: usize>(o: &LaneShape, c: &Points<N>, r: f32) -> [bool; N] {
    let mut out = [false; N];
    let reach = (r + o.bound) * (r + o.bound);
    let mut near = false;
    for l in 0..N {
        let d = [c[0][l] - o.centre[0], c[1][l] - o.centre[1], c[2][l] - o.centre[2]];
        out[l] = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach;
        near |= out[l];
    }
    if !near {
        return out;
    }
    let rot = &o.rot;
    let rr = r * r;
    // The centre in the obstacle's frame, per lane.
    let local = |l: usize| {
        let d = [c[0][l] - o.centre[0], c[1][l] - o.centre[1], c[2][l] - o.centre[2]];
        [
            rot[0][0] * d[0] + rot[1][0] * d[1] + rot[2][0] * d[2],
            rot[0][1] * d[0] + rot[1][1] * d[1] + rot[2][1] * d[2],
            rot[0][2] * d[0] + rot[1][2] * d[1] + rot[2][2] * d[2],
        ]
    };
    match o.kind {
        LaneKind::Sphere => {} // the bounding ball is the sphere
        LaneKind::Cuboid(h) => {
            for l in 0..N {
                let p = local(l);
                let q = [p[0].abs() - h[0], p[1].abs() - h[1], p[2].abs() - h[2]];
                let (x, y, z) = (q[0].max(0.0), q[1].max(0.0), q[2].max(0.0));
                let inside = q[0].max(q[1]).max(q[2]) <= 0.0;
                out[l] &= inside | (x * x + y * y + z * z < rr);
            }
        }
        LaneKind::Cylinder(radius, half) => {
            for l in 0..N {
                let p = local(l);
                let q = [(p[0] * p[0] + p[1] * p[1]).sqrt() - radius, p[2].abs() - half];
                let (x, y) = (q[0].max(0.0), q[1].max(0.0));
                let inside = q[0].max(q[1]) <= 0.0;
                out[l] &= inside | (x * x + y * y < rr);
            }
        }
    }
    out
}

#[inline(always)]
fn any<const N: usize>(m: &[bool; N]) -> bool {
    m.iter().any(|&b| b)
}

/// Whether sphere `s` of `frame`, grown by `grow`, touches `o` in any lane.
#[inline(always)]
fn test<const N: usize>(frame: &Frame<N>, s: &Sphere, grow: f32, o: &LaneShape) -> bool {
    any(&touches(o, &frame.apply(s.centre), s.radius as f32 + grow))
}

/// Sphere `s` of link `k` placed by the frames `f`: its centre per lane and its radius grown
/// by `grow`.
#[inline(always)]
fn at<const N: usize>(f: &LinkFrames<N>, k: usize, s: &Sphere, grow: f32) -> (Points<N>, f32) {
    (f[k].apply(s.centre), s.radius as f32 + grow)
}

/// Whether two placed spheres overlap in any lane.
#[inline(always)]
fn meet<const N: usize>(x: &(Points<N>, f32), y: &(Points<N>, f32)) -> bool {
    any(&overlap(&x.0, x.1, &y.0, y.1))
}

/// Whether two balls overlap in each lane.
#[inline(always)]
fn overlap<const N: usize>(a: &Points<N>, ra: f32, b: &Points<N>, rb: f32) -> [bool; N] {
    let r = (ra + rb) * (ra + rb);
    std::array::from_fn(|l| {
        let d = [a[0][l] - b[0][l], a[1][l] - b[1][l], a[2][l] - b[2][l]];
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r
    })
}

impl PandaChecker {
    /// Whether any lane's configuration is invalid: outside the joint limits, the wrist's table
    /// marked, an obstacle touched or a pair touching. Each lane's tests are the same arithmetic
    /// whatever `N` is, so a batch's answer is its lanes' one-by-one answers or-ed together. A
    /// node is descended into when it touches in any lane (a lane it misses cannot touch its
    /// children, which it encloses), and the check stops at the first contact in any lane.
    #[inline(always)]
    pub(crate) fn any_invalid<const N: usize>(&self, q: &[[f64; N]; DOF]) -> bool {
        for l in 0..N {
            let mut inside = true;
            for j in 0..DOF {
                let [lo, hi] = self.limits[j];
                inside &= q[j][l] >= lo && q[j][l] <= hi;
            }
            if !inside || wrist::hits(q[5][l], q[6][l]) {
                return true;
            }
        }
        let f = link_frames(q, self.opening);
        self.any_obstacle_hit(&f) || self.any_self_hit(&f)
    }

    /// Whether a fine sphere (grown by the margin) overlaps an obstacle in any lane.
    #[inline(always)]
    pub(crate) fn any_obstacle_hit<const N: usize>(&self, f: &LinkFrames<N>) -> bool {
        let m = self.margin as f32;
        // The hand's end first: it is where the arm meets objects most.
        for k in (0..LINK_NODES.len()).rev() {
            let (link, frame) = (&LINK_NODES[k], &f[k]);
            let c = frame.apply(link.sphere.centre);
            for o in self.obstacles.iter().map(|o| &o.lane) {
                if !any(&touches(o, &c, link.sphere.radius as f32 + m + PADS[3])) {
                    continue;
                }
                for mid in &MID[link.children.clone()] {
                    if !test(frame, &mid.sphere, m + PADS[2], o) {
                        continue;
                    }
                    for coarse in &COARSE[mid.children.clone()] {
                        if !test(frame, &coarse.sphere, m + PADS[1], o) {
                            continue;
                        }
                        for s in &FINE[coarse.children.clone()] {
                            if test(frame, s, m + PADS[0], o) {
                                return true;
                            }
                        }
                    }
                }
            }
        }
        false
    }

    /// Whether two fine spheres of a pair checked by spheres overlap in any lane: each level of
    /// one link's tree tested against the node of the other's it must meet.
    #[inline(always)]
    pub(crate) fn any_self_hit<const N: usize>(&self, f: &LinkFrames<N>) -> bool {
        for &(a, b) in &self.pairs {
            let (la, lb): (&Node, &Node) = (&LINK_NODES[a], &LINK_NODES[b]);
            let pb = at(f, b, &lb.sphere, PADS[3]);
            if !meet(&at(f, a, &la.sphere, PADS[3]), &pb) {
                continue;
            }
            for ma in &MID[la.children.clone()] {
                let qa = at(f, a, &ma.sphere, PADS[2]);
                if !meet(&qa, &pb) {
                    continue;
                }
                for mb in &MID[lb.children.clone()] {
                    let qb = at(f, b, &mb.sphere, PADS[2]);
                    if !meet(&qa, &qb) {
                        continue;
                    }
                    for ca in &COARSE[ma.children.clone()] {
                        let ra = at(f, a, &ca.sphere, PADS[1]);
                        if !meet(&ra, &qb) {
                            continue;
                        }
                        for cb in &COARSE[mb.children.clone()] {
                            let rb = at(f, b, &cb.sphere, PADS[1]);
                            if !meet(&ra, &rb) {
                                continue;
                            }
                            for sa in &FINE[ca.children.clone()] {
                                let ta = at(f, a, sa, PADS[0]);
                                if !meet(&ta, &rb) {
                                    continue;
                                }
                                for sb in &FINE[cb.children.clone()] {
                                    if meet(&ta, &at(f, b, sb, PADS[0])) {
                                        return true;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{JOINT_LIMITS, Link, forward_open};
    use crate::spheres::LINKS;

    #[test]
    fn the_twists_are_quarter_turns_and_the_lanes_kinematics_match_forward_open() {
        use std::f64::consts::FRAC_PI_2;
        for (i, t) in TWISTS.iter().enumerate() {
            let alpha = DH[i].2;
            let want = match t {
                Twist::Zero => 0.0,
                Twist::HalfTurnUp => FRAC_PI_2,
                Twist::HalfTurnDown => -FRAC_PI_2,
            };
            assert_eq!(alpha, want, "joint {}", i + 1);
        }
        let mut rng = pgvl_world::SplitMix64::new(5);
        for _ in 0..200 {
            let q: [f64; DOF] = std::array::from_fn(|j| {
                let [lo, hi] = JOINT_LIMITS[j];
                lo + rng.uniform() * (hi - lo)
            });
            let opening = 0.08 * rng.uniform();
            let want = forward_open(&q, opening);
            let got = link_frames(&q.map(|v| [v]), opening);
            for (k, link) in LINKS.iter().enumerate() {
                let w = &want[*link as usize];
                for i in 0..3 {
                    assert!((f64::from(got[k].t[i][0]) - w.pos[i]).abs() < 2e-6, "{link:?}");
                    for j in 0..3 {
                        assert!((f64::from(got[k].r[j][i][0]) - w.rot[i][j]).abs() < 2e-6, "{link:?}");
                    }
                }
            }
            assert_eq!(LINKS[8], Link::Hand);
        }
    }
}
