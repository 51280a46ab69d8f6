//! The checks of `N` configurations at once, in fixed-size structure-of-arrays lanes
//! (`[f64; N]`, one value per configuration) that LLVM vectorises: forward kinematics with
//! `pgvl-plan`'s table-and-polynomial `sin`/`cos`, the sphere tree against the obstacles and
//! against itself. One configuration is lanes of one, with the very same operations, so that
//! [`PandaChecker`]'s one-by-one and batched answers are identical, bit for bit, and so are those
//! of its AVX2 build (no fused multiply-add).

// Lane loops index several arrays by the lane at once.
#![allow(clippy::needless_range_loop)]

use pgvl_plan::sin_cos_lanes;

use super::{PandaChecker, Placed};
use crate::kinematics::{DH, DOF, FINGER_OFFSET, HAND_YAW};
use crate::math::Vec3;
use crate::obstacle::ShapeKind;
use crate::spheres::{COARSE, FINE, LINK_NODES, MID, Node, Sphere, wrist};

/// A point per lane: `p[axis][lane]`.
pub(crate) type Points<const N: usize> = [[f64; N]; 3];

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
    fn turn_z(&mut self, s: &[f64; N], c: &[f64; N]) {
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
            t.turn_z(&s, &c);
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
    t.turn_z(&[s; N], &[c; N]);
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
fn touches<const N: usize>(o: &Placed, c: &Points<N>, r: f64) -> [bool; N] {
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
    let rot = &o.shape.pose.rot;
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
    match o.shape.kind {
        ShapeKind::Sphere(_) => {} // the bounding ball is the sphere
        ShapeKind::Cuboid(h) => {
            for l in 0..N {
                let p = local(l);
                let q = [p[0].abs() - h[0], p[1].abs() - h[1], p[2].abs() - h[2]];
                let (x, y, z) = (q[0].max(0.0), q[1].max(0.0), q[2].max(0.0));
                let inside = q[0].max(q[1]).max(q[2]) <= 0.0;
                out[l] &= inside | (x * x + y * y + z * z < rr);
            }
        }
        ShapeKind::Cylinder(radius, half) => {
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

#[inline(always)]
fn not<const N: usize>(a: [bool; N]) -> [bool; N] {
    a.map(|b| !b)
}

#[inline(always)]
fn or_into<const N: usize>(into: &mut [bool; N], a: [bool; N]) {
    for l in 0..N {
        into[l] |= a[l];
    }
}

#[inline(always)]
fn and<const N: usize>(a: [bool; N], b: [bool; N]) -> [bool; N] {
    std::array::from_fn(|l| a[l] && b[l])
}

/// The lanes of `mask` in which sphere `s` of `frame`, grown by `margin`, touches `o`.
#[inline(always)]
fn test<const N: usize>(frame: &Frame<N>, s: &Sphere, margin: f64, o: &Placed, mask: [bool; N]) -> [bool; N] {
    and(mask, touches(o, &frame.apply(s.centre), s.radius + margin))
}

/// Sphere `s` of link `k` placed by the frames `f`: its centre per lane and its radius.
#[inline(always)]
fn at<const N: usize>(f: &LinkFrames<N>, k: usize, s: &Sphere) -> (Points<N>, f64) {
    (f[k].apply(s.centre), s.radius)
}

/// The lanes of `mask` in which two placed spheres overlap.
#[inline(always)]
fn meet<const N: usize>(x: &(Points<N>, f64), y: &(Points<N>, f64), mask: [bool; N]) -> [bool; N] {
    and(mask, overlap(&x.0, x.1, &y.0, y.1))
}

/// Whether two balls overlap in each lane.
#[inline(always)]
fn overlap<const N: usize>(a: &Points<N>, ra: f64, b: &Points<N>, rb: f64) -> [bool; N] {
    let r = (ra + rb) * (ra + rb);
    std::array::from_fn(|l| {
        let d = [a[0][l] - b[0][l], a[1][l] - b[1][l], a[2][l] - b[2][l]];
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r
    })
}

impl PandaChecker {
    /// The lanes of `live` in which a fine sphere (grown by the margin) overlaps an obstacle;
    /// the tree is descended only under the nodes that do, in the lanes where they do.
    #[inline(always)]
    pub(crate) fn obstacle_lanes<const N: usize>(&self, f: &LinkFrames<N>, live: [bool; N]) -> [bool; N] {
        let m = self.margin;
        let mut hit = [false; N];
        for (k, link) in LINK_NODES.iter().enumerate() {
            let frame = &f[k];
            let c = frame.apply(link.sphere.centre);
            for o in &self.obstacles {
                let open = std::array::from_fn(|l| live[l] && !hit[l]);
                let m0 = and(open, touches(o, &c, link.sphere.radius + m));
                if !any(&m0) {
                    continue;
                }
                for mid in &MID[link.children.clone()] {
                    let m1 = test(frame, &mid.sphere, m, o, m0);
                    if !any(&m1) {
                        continue;
                    }
                    for coarse in &COARSE[mid.children.clone()] {
                        let m2 = test(frame, &coarse.sphere, m, o, and(m1, not(hit)));
                        if !any(&m2) {
                            continue;
                        }
                        for s in &FINE[coarse.children.clone()] {
                            or_into(&mut hit, test(frame, s, m, o, m2));
                        }
                    }
                }
            }
        }
        hit
    }

    /// The lanes of `live` in which two fine spheres of a pair checked by spheres overlap: each
    /// level of one link's tree tested against the node of the other's it must meet.
    #[inline(always)]
    pub(crate) fn self_lanes<const N: usize>(&self, f: &LinkFrames<N>, live: [bool; N]) -> [bool; N] {
        let mut hit = [false; N];
        for &(a, b) in &self.pairs {
            let (la, lb): (&Node, &Node) = (&LINK_NODES[a], &LINK_NODES[b]);
            let (pa, pb) = (at(f, a, &la.sphere), at(f, b, &lb.sphere));
            let m0 = meet(&pa, &pb, std::array::from_fn(|l| live[l] && !hit[l]));
            if !any(&m0) {
                continue;
            }
            for ma in &MID[la.children.clone()] {
                let qa = at(f, a, &ma.sphere);
                let m1 = meet(&qa, &pb, m0);
                if !any(&m1) {
                    continue;
                }
                for mb in &MID[lb.children.clone()] {
                    let qb = at(f, b, &mb.sphere);
                    let m2 = meet(&qa, &qb, and(m1, not(hit)));
                    if !any(&m2) {
                        continue;
                    }
                    for ca in &COARSE[ma.children.clone()] {
                        let ra = at(f, a, &ca.sphere);
                        let m3 = meet(&ra, &qb, m2);
                        if !any(&m3) {
                            continue;
                        }
                        for cb in &COARSE[mb.children.clone()] {
                            let rb = at(f, b, &cb.sphere);
                            let m4 = meet(&ra, &rb, and(m3, not(hit)));
                            if !any(&m4) {
                                continue;
                            }
                            for sa in &FINE[ca.children.clone()] {
                                let ta = at(f, a, sa);
                                let m5 = meet(&ta, &rb, m4);
                                if !any(&m5) {
                                    continue;
                                }
                                for sb in &FINE[cb.children.clone()] {
                                    or_into(&mut hit, meet(&ta, &at(f, b, sb), m5));
                                }
                            }
                        }
                    }
                }
            }
        }
        hit
    }

    /// The lanes whose configuration (`q(joint, lane)`) is invalid: outside the joint limits,
    /// the wrist's table marked, an obstacle touched or a pair touching. Lanes after the first
    /// invalid one found are left unfinished (reported valid) when `first_only`.
    #[inline(always)]
    pub(crate) fn invalid_lanes<const N: usize>(
        &self,
        q: impl Fn(usize, usize) -> f64,
        first_only: bool,
    ) -> [bool; N] {
        let q: [[f64; N]; DOF] = std::array::from_fn(|j| std::array::from_fn(|l| q(j, l)));
        let mut bad = [false; N];
        for l in 0..N {
            let mut inside = true;
            for j in 0..DOF {
                let [lo, hi] = self.limits[j];
                inside &= q[j][l] >= lo && q[j][l] <= hi;
            }
            bad[l] = !inside || wrist::hits(q[5][l], q[6][l]);
        }
        let live = |bad: &[bool; N]| -> [bool; N] {
            let first = if first_only { bad.iter().position(|&b| b).unwrap_or(N) } else { N };
            std::array::from_fn(|l| !bad[l] && l < first)
        };
        let open = live(&bad);
        if !any(&open) {
            return bad;
        }
        let f = link_frames(&q, self.opening);
        let h = self.obstacle_lanes(&f, open);
        for l in 0..N {
            bad[l] |= h[l];
        }
        let open = live(&bad);
        if !any(&open) {
            return bad;
        }
        let h = self.self_lanes(&f, open);
        for l in 0..N {
            bad[l] |= h[l];
        }
        bad
    }
}

impl PandaChecker {
    /// Whether any lane's configuration is invalid: the lanes' verdicts of
    /// [`invalid_lanes`](Self::invalid_lanes) or-ed together, each lane's tests the same
    /// arithmetic, with no masks. A node is descended into when it touches in any lane (a lane it
    /// misses cannot touch its children, which it encloses), and the check stops at the first
    /// contact in any lane.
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
        let m = self.margin;
        let all = [true; N];
        // The hand's end first: it is where the arm meets objects most.
        for k in (0..LINK_NODES.len()).rev() {
            let (link, frame) = (&LINK_NODES[k], &f[k]);
            let c = frame.apply(link.sphere.centre);
            for o in &self.obstacles {
                if !any(&touches(o, &c, link.sphere.radius + m)) {
                    continue;
                }
                for mid in &MID[link.children.clone()] {
                    if !any(&test(frame, &mid.sphere, m, o, all)) {
                        continue;
                    }
                    for coarse in &COARSE[mid.children.clone()] {
                        if !any(&test(frame, &coarse.sphere, m, o, all)) {
                            continue;
                        }
                        for s in &FINE[coarse.children.clone()] {
                            if any(&test(frame, s, m, o, all)) {
                                return true;
                            }
                        }
                    }
                }
            }
        }
        for &(a, b) in &self.pairs {
            let (la, lb): (&Node, &Node) = (&LINK_NODES[a], &LINK_NODES[b]);
            let pb = at(&f, b, &lb.sphere);
            if !any(&meet(&at(&f, a, &la.sphere), &pb, all)) {
                continue;
            }
            for ma in &MID[la.children.clone()] {
                let qa = at(&f, a, &ma.sphere);
                if !any(&meet(&qa, &pb, all)) {
                    continue;
                }
                for mb in &MID[lb.children.clone()] {
                    let qb = at(&f, b, &mb.sphere);
                    if !any(&meet(&qa, &qb, all)) {
                        continue;
                    }
                    for ca in &COARSE[ma.children.clone()] {
                        let ra = at(&f, a, &ca.sphere);
                        if !any(&meet(&ra, &qb, all)) {
                            continue;
                        }
                        for cb in &COARSE[mb.children.clone()] {
                            let rb = at(&f, b, &cb.sphere);
                            if !any(&meet(&ra, &rb, all)) {
                                continue;
                            }
                            for sa in &FINE[ca.children.clone()] {
                                let ta = at(&f, a, sa);
                                if !any(&meet(&ta, &rb, all)) {
                                    continue;
                                }
                                for sb in &FINE[cb.children.clone()] {
                                    if any(&meet(&ta, &at(&f, b, sb), all)) {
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
                    assert!((got[k].t[i][0] - w.pos[i]).abs() < 1e-12, "{link:?}");
                    for j in 0..3 {
                        assert!((got[k].r[j][i][0] - w.rot[i][j]).abs() < 1e-12, "{link:?}");
                    }
                }
            }
            assert_eq!(LINKS[8], Link::Hand);
        }
    }
}
