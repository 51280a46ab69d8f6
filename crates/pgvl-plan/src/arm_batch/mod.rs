//! A planar-arm validity checker that tests several configurations at once: fixed-size
//! structure-of-arrays lanes that LLVM vectorises on baseline x86-64 (SSE2), a table-and-polynomial
//! `sin`/`cos` that vectorises too, and per-link lists of the circles a link can reach at all.
//! One configuration at a time it runs the very same arithmetic (lanes of one), so its batched
//! and one-by-one answers are identical, bit for bit. On a CPU with AVX2 the batch check runs a
//! copy of itself compiled for AVX2 (and the certified planner its motion checks, with the span
//! checks inlined), with the same operations and so the same bits.

use std::cmp::Ordering;

use pgvl_world::{Circle, PlanarArm};

use crate::Result;
use crate::space::{BatchValidityChecker, SpanChecker, ValidityChecker};

#[cfg(test)]
mod tests;
mod trig;

pub use trig::sin_cos_lanes;
use trig::*;

/// Configurations checked together by [`ArmBatchChecker::first_invalid`].
pub const LANES: usize = 8;

/// What [`ArmBatchChecker::valid_spans`] keeps back from a clearance or a joint-limit margin
/// before it certifies states, relative to the sizes involved (times `1 + reach + |base| + the
/// largest circle coordinate or radius + dof × the largest |limit| × reach` for a clearance,
/// `1 + the largest |limit|` for a joint): far above the rounding of the interpolated
/// states (~1e-16 relative) and of the polynomial `sin`/`cos`, so that a certified state also
/// passes the exact test.
pub const SPAN_MARGIN: f64 = 1e-9;

/// [`ArmBatchChecker::valid_spans`] computes the sines and cosines of all links ahead when the
/// links times the states fit in this many lanes (in four, for one state): in one polynomial
/// evaluation, whose long chain of dependent operations then runs once for all links.
const TRIG_AHEAD: usize = 8;

/// One link of an [`ArmBatchChecker`]: its length and the circles it can reach.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Link {
    length: f64,
    /// The range of [`ArmBatchChecker::circles`] this link is tested against.
    circles: (usize, usize),
}

/// The validity of arm configurations (within the joint limits, no link capsule touching a
/// circle), one at a time ([`ValidityChecker`]) or [`LANES`] at a time
/// ([`BatchValidityChecker`]), with identical answers either way.
///
/// Compared with [`ArmChecker`](crate::arm::ArmChecker) (which calls
/// [`PlanarArm::is_valid`]): each circle's `(radius + link_radius)²` is computed once; a link is
/// only tested against circles that some configuration could bring it to (the link lies within
/// an annulus around the base given by the link lengths); the distance from a circle's centre to
/// a link is measured along and across the link's unit direction, which needs no division; and
/// `sin`/`cos` are [`sin_cos_lanes`]. The verdict is the same test (distance at most the sum of
/// radii counts as contact); it can differ from `ArmChecker`'s only within rounding of exact
/// contact. Two checkers are equal when they check the same arm among the same circles (whichever
/// build they run).
#[derive(Debug, Clone)]
pub struct ArmBatchChecker {
    base: [f64; 2],
    lo: Vec<f64>,
    hi: Vec<f64>,
    links: Vec<Link>,
    /// `[cx, cy, (r + link_radius)², r + link_radius]`, grouped by link.
    circles: Vec<[f64; 4]>,
    /// [`SPAN_MARGIN`] scaled to the arm: for clearances, and for joint-limit margins.
    clear_margin: f64,
    limit_margin: f64,
    /// Whether [`first_invalid`](BatchValidityChecker::first_invalid) runs its AVX2 build.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    avx2: bool,
}

impl PartialEq for ArmBatchChecker {
    fn eq(&self, o: &Self) -> bool {
        let Self { base, lo, hi, links, circles, clear_margin, limit_margin, avx2: _ } = self;
        (base, lo, hi, links, circles, clear_margin, limit_margin)
            == (&o.base, &o.lo, &o.hi, &o.links, &o.circles, &o.clear_margin, &o.limit_margin)
    }
}

impl ArmBatchChecker {
    /// The checker of `arm` among `circles`; fails when the arm or a circle is malformed
    /// ([`PlanarArm::validate`], [`Circle::validate`]).
    pub fn new(arm: &PlanarArm, circles: &[Circle]) -> Result<Self> {
        arm.validate()?;
        for c in circles {
            c.validate("obstacles")?;
        }
        let mut links = Vec::with_capacity(arm.dof());
        let mut list = Vec::with_capacity(circles.len() * arm.dof());
        // Every point of link j lies between `near` and `far` from the base.
        let (mut joint_near, mut joint_far) = (0.0f64, 0.0f64);
        for &length in &arm.link_lengths {
            let near = (joint_near - length).max(0.0);
            let far = joint_far + length;
            let first = list.len();
            for c in circles {
                let reach = c.radius + arm.link_radius;
                // (Not `hypot`, a library call: the margin below dwarfs the difference.)
                let (dx, dy) = (c.center[0] - arm.base[0], c.center[1] - arm.base[1]);
                let d = (dx * dx + dy * dy).sqrt();
                // Skip only pairs that are clearly apart (a margin far above rounding).
                let margin = 1e-9 * (1.0 + d + far + reach);
                if d - far > reach + margin || near - d > reach + margin {
                    continue;
                }
                list.push([c.center[0], c.center[1], reach * reach, reach]);
            }
            links.push(Link { length, circles: (first, list.len()) });
            joint_near = (joint_near - length).max(length - joint_far).max(0.0);
            joint_far += length;
        }
        let reach: f64 = arm.link_lengths.iter().sum();
        let base = arm.base[0].abs().max(arm.base[1].abs());
        let limit = arm.joint_limits.iter().fold(0.0f64, |m, l| m.max(l[0].abs()).max(l[1].abs()));
        // The rounding of a clearance grows with the coordinates involved: circle centres and
        // radii, and the cumulative angles (up to dof × the largest limit) times the reach.
        let far = list.iter().fold(0.0f64, |m, c| m.max(c[0].abs()).max(c[1].abs()).max(c[3]));
        let angles = arm.dof() as f64 * limit * reach;
        Ok(Self {
            clear_margin: SPAN_MARGIN * (1.0 + reach + base + far + angles),
            limit_margin: SPAN_MARGIN * (1.0 + limit),
            base: arm.base,
            lo: arm.joint_limits.iter().map(|l| l[0]).collect(),
            hi: arm.joint_limits.iter().map(|l| l[1]).collect(),
            links,
            circles: list,
            avx2: crate::cpu_has_avx2(),
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.links.len()
    }

    /// Which of `N` configurations are invalid; `q(joint, lane)` reads them. The same
    /// arithmetic in every lane whatever `N` is.
    #[inline(always)]
    fn invalid_lanes<const N: usize>(&self, q: impl Fn(usize, usize) -> f64) -> [bool; N] {
        self.gap_lanes::<N, false>(q, &mut ()).0.map(|g| g.partial_cmp(&0.0) != Some(Ordering::Greater))
    }

    /// The verdict of `N` configurations (`q(joint, lane)`), the one arithmetic that both
    /// [`invalid_lanes`](Self::invalid_lanes) and [`span_lanes`](Self::span_lanes) decide by:
    /// per lane, the least `distance² - reach²` over the links and the circles they can reach,
    /// -1 outside the limits; a lane is invalid when it is <= 0 (for finite numbers
    /// `a - b <= 0` exactly when `a <= b`). With `CLEARANCE`, `link(j, margin, clearance)` is
    /// also told, after each link `j`, the lanes' margin of joint `j` to its nearer limit and the
    /// link's clearance (the least `distance - reach` over its circles; infinite when none), and
    /// the sines and cosines of all links are computed ahead in one polynomial evaluation (four
    /// lanes for one configuration, eight for more; up to [`TRIG_AHEAD`] values), so that its
    /// long chain of dependent operations runs once for all links (each lane's bits are the same
    /// either way). The links are visited until every lane is invalid.
    #[inline(always)]
    fn gap_lanes<const N: usize, const CLEARANCE: bool>(
        &self,
        q: impl Fn(usize, usize) -> f64,
        link: &mut impl LinkSink<N>,
    ) -> V<N> {
        let dof = self.links.len();
        // One polynomial of one width per instantiation: four lanes of angles for one state,
        // eight for more.
        let width = if N == 1 { 4 } else { TRIG_AHEAD };
        let ahead = CLEARANCE && dof * N <= width;
        let (mut sin, mut cos) = ([0.0; TRIG_AHEAD], [0.0; TRIG_AHEAD]);
        if ahead {
            // A loop of constant length (as many links as fit), so that the angles stay in
            // registers: a vector load of values stored one by one waits on store forwarding.
            let mut angles = [0.0; TRIG_AHEAD];
            let mut a = [0.0; N];
            for j in 0..width / N {
                if j < dof {
                    for l in 0..N {
                        a[l] += q(j, l);
                        angles[j * N + l] = a[l];
                    }
                }
            }
            if N == 1 {
                let (s, c) = sin_cos_v(V::<4>([angles[0], angles[1], angles[2], angles[3]]));
                sin[..4].copy_from_slice(&s.0);
                cos[..4].copy_from_slice(&c.0);
            } else {
                (sin, cos) = sin_cos_lanes(angles);
            }
        }
        let mut gap = V::<N>::splat(f64::INFINITY);
        let mut angle = V::<N>::splat(0.0);
        let mut x = V::<N>::splat(self.base[0]);
        let mut y = V::<N>::splat(self.base[1]);
        let sp = V::<N>::splat;
        for (j, spec) in self.links.iter().enumerate() {
            let mut v = [0.0; N];
            for (l, v) in v.iter_mut().enumerate() {
                *v = q(j, l);
            }
            let v = V(v);
            // The margin to the nearer limit: negative below lo or above hi (the sign of a
            // difference of doubles is exact), NaN for NaN; then -1 for those, +inf inside.
            let margin = (v - sp(self.lo[j])).min(sp(self.hi[j]) - v);
            gap = gap.min(V(margin.0.map(|m| if m >= 0.0 { f64::INFINITY } else { -1.0 })));
            let (s, c) = if ahead {
                (V(std::array::from_fn(|l| sin[j * N + l])), V(std::array::from_fn(|l| cos[j * N + l])))
            } else {
                angle = angle + v;
                sin_cos_v(angle)
            };
            let len = sp(spec.length);
            let mut clear = sp(f64::INFINITY);
            for circle in &self.circles[spec.circles.0..spec.circles.1] {
                let (px, py) = (sp(circle[0]) - x, sp(circle[1]) - y);
                // The centre in the link's frame: along it and across it.
                let along = px * c + py * s;
                let across = py * c - px * s;
                let t = along.lt_select(sp(0.0), sp(0.0), along);
                let t = len.lt_select(t, len, t);
                let e = along - t;
                let d2 = e * e + across * across;
                gap = gap.min(d2 - sp(circle[2]));
                if CLEARANCE {
                    clear = clear.min(d2.sqrt() - sp(circle[3]));
                }
            }
            if CLEARANCE {
                link.link(self, j, margin, clear);
            }
            if gap.0.iter().all(|&g| g <= 0.0) {
                break;
            }
            x = x + len * c;
            y = y + len * s;
        }
        gap
    }

    /// For each of `N` configurations (`q(joint, lane)`): a negative number when it is invalid
    /// (exactly when [`invalid_lanes`](Self::invalid_lanes) says so: [`gap_lanes`](Self::gap_lanes)
    /// decides both), else a span `s >= 0` such that every configuration `q + τ · step` with
    /// `|τ| <= s` is valid too ([`SpanBound`] says why).
    ///
    /// `certificate`, when given, receives the first lane's certificate (see
    /// [`SpanChecker::certify`]): `i < dof` the clearance of link `i`, `dof + j` the margin of
    /// joint `j` to its nearer limit; only meaningful for a valid lane.
    #[inline(always)]
    fn span_lanes<const N: usize>(
        &self,
        q: impl Fn(usize, usize) -> f64,
        step: &[f64],
        certificate: Option<&mut [f64]>,
    ) -> [f64; N] {
        let mut sink = SpanSink { bound: SpanBound::<N>::new(), step, certificate };
        let gap = self.gap_lanes::<N, true>(q, &mut sink);
        let bound = sink.bound;
        std::array::from_fn(|l| {
            if gap.0[l].partial_cmp(&0.0) != Some(Ordering::Greater) {
                -1.0
            } else {
                bound.span.0[l].max(0.0)
            }
        })
    }
}

/// What [`ArmBatchChecker::gap_lanes`] tells of each link it visits (a trait rather than a
/// closure, so that it inlines).
trait LinkSink<const N: usize> {
    /// Link `j` done: the lanes' margin of joint `j` to its nearer limit and the link's clearance.
    fn link(&mut self, checker: &ArmBatchChecker, j: usize, margin: V<N>, clear: V<N>);
}

/// Nothing to tell.
impl<const N: usize> LinkSink<N> for () {
    #[inline(always)]
    fn link(&mut self, _: &ArmBatchChecker, _: usize, _: V<N>, _: V<N>) {}
}

/// Builds the span along `step`, and writes the first lane's certificate when given one.
struct SpanSink<'a, const N: usize> {
    bound: SpanBound<N>,
    step: &'a [f64],
    certificate: Option<&'a mut [f64]>,
}

impl<const N: usize> LinkSink<N> for SpanSink<'_, N> {
    #[inline(always)]
    fn link(&mut self, checker: &ArmBatchChecker, j: usize, margin: V<N>, clear: V<N>) {
        if let Some(c) = self.certificate.as_deref_mut() {
            (c[j], c[checker.dof() + j]) = (clear.0[0], margin.0[0]);
        }
        self.bound.add(checker, j, self.step[j], margin, clear);
    }
}

/// The span of `N` configurations built up link by link from each joint's margin to its limits
/// and each link's clearance; [`ArmBatchChecker::span_lanes`] feeds it from the configurations,
/// [`ArmBatchChecker::span_of`](SpanChecker::span_of) from a certificate.
///
/// Why the span holds: along the line `q + τ · step`, the cumulative angle of link `k` moves by
/// `|τ| · |D_k|`, `D_k = step_0 + .. + step_k`, so a point of link `k` moves by at most
/// `|τ| · Σ_{m <= k} length_m · |D_m|` (a chord is no longer than its arc), and the link's
/// capsule stays clear of every circle it can reach while that is below its clearance; each
/// joint stays within its limits while `|τ · step_j|` is below its margin to them. Both are
/// shortened by [`SPAN_MARGIN`] (scaled to the arm) first, so that states computed by
/// interpolation (within rounding of the line) pass the exact test too.
struct SpanBound<const N: usize> {
    span: V<N>,
    /// `D_k` and `Σ_{m <= k} length_m · |D_m|` so far.
    rate_angle: f64,
    rate: f64,
}

impl<const N: usize> SpanBound<N> {
    fn new() -> Self {
        Self { span: V::splat(f64::INFINITY), rate_angle: 0.0, rate: 0.0 }
    }

    /// Link `j` (the links in order), moved by `step_j` per unit of `τ`.
    #[inline(always)]
    fn add(&mut self, checker: &ArmBatchChecker, j: usize, step_j: f64, margin: V<N>, clear: V<N>) {
        let sp = V::<N>::splat;
        let s = step_j.abs();
        if s > 0.0 {
            self.span = self.span.min((margin - sp(checker.limit_margin)) * sp(1.0 / s));
        }
        self.rate_angle += step_j;
        self.rate += checker.links[j].length * self.rate_angle.abs();
        if self.rate > 0.0 {
            self.span = self.span.min((clear - sp(checker.clear_margin)) * sp(1.0 / self.rate));
        }
    }
}

impl SpanChecker for ArmBatchChecker {
    #[inline(always)]
    fn valid_spans<const N: usize>(&self, states: [&[f64]; N], step: &[f64]) -> [Option<f64>; N] {
        let spans = self.span_lanes::<N>(|j, l| states[l][j], step, None);
        spans.map(|s| (s >= 0.0).then_some(s))
    }

    /// `2 × dof` values: each link's clearance (the least `distance - (r + link_radius)` over the
    /// circles it can reach; infinite when none), then each joint's margin to its nearer limit.
    fn certificate_len(&self) -> usize {
        2 * self.dof()
    }

    #[inline(always)]
    fn certify(&self, q: &[f64], step: &[f64], certificate: &mut [f64]) -> Option<f64> {
        let certificate = &mut certificate[..2 * self.dof()];
        let [s] = self.span_lanes::<1>(|j, _| q[j], step, Some(certificate));
        (s >= 0.0).then_some(s)
    }

    /// The span that [`valid_spans`](SpanChecker::valid_spans) gives, from the clearances and
    /// margins alone: the same [`SpanBound`], so no sine or cosine.
    #[inline(always)]
    fn span_of(&self, certificate: &[f64], step: &[f64]) -> Option<f64> {
        let dof = self.dof();
        let mut bound = SpanBound::<1>::new();
        for j in 0..dof {
            bound.add(self, j, step[j], V([certificate[dof + j]]), V([certificate[j]]));
        }
        Some(bound.span.0[0].max(0.0))
    }
}

impl ArmBatchChecker {
    /// The check of a batch, for the portable build (inlined into
    /// [`first_invalid`](BatchValidityChecker::first_invalid)) and for the AVX2 build
    /// ([`first_invalid_avx2`]): the same operations (no fused multiply-add), so the same bits
    /// and answers.
    #[inline(always)]
    fn first_invalid_in(&self, states: &[f64]) -> Option<usize> {
        let dof = self.dof();
        assert!(states.len().is_multiple_of(dof), "{} values are not whole {dof}-joint states", states.len());
        let count = states.len() / dof;
        for group in (0..count).step_by(LANES) {
            // A last, short group repeats its last state in the unused lanes.
            let at = |l: usize| (group + l).min(count - 1) * dof;
            let bad = self.invalid_lanes::<LANES>(|j, l| states[at(l) + j]);
            if let Some(l) = (0..LANES).find(|&l| bad[l] && group + l < count) {
                return Some(group + l);
            }
        }
        None
    }
}

/// [`ArmBatchChecker::first_invalid_in`] compiled for AVX2: four lanes of `f64` per instruction.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn first_invalid_avx2(checker: &ArmBatchChecker, states: &[f64]) -> Option<usize> {
    checker.first_invalid_in(states)
}

impl ValidityChecker for ArmBatchChecker {
    fn is_valid(&self, q: &[f64]) -> bool {
        q.len() == self.dof() && !self.invalid_lanes::<1>(|j, _| q[j])[0]
    }
}

impl BatchValidityChecker for ArmBatchChecker {
    /// On an x86-64 CPU with AVX2, a build of the check for AVX2 (chosen when the checker is
    /// made), with the same answers as the portable build.
    ///
    /// # Panics
    /// When `states.len()` is not a multiple of the arm's number of joints.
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
