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

/// Above this magnitude [`sin_cos_lanes`]' range reduction is no longer exact (it needs
/// `|x| · 64/π < 2²⁰`); such angles take the standard library's `sin_cos` (in every lane alike).
const REDUCTION_LIMIT: f64 = 4e4;

/// `N` lanes of `f64`. Every operation is one short loop over the lanes, which LLVM turns into
/// packed instructions (two lanes per SSE2 instruction); with `N = 1` it is plain scalar code
/// doing the same arithmetic.
#[derive(Debug, Clone, Copy, PartialEq)]
struct V<const N: usize>([f64; N]);

// Indexing the lanes, not iterating, is what the vectoriser reads best.
#[allow(clippy::needless_range_loop)]
impl<const N: usize> V<N> {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Self([v; N])
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut r = [0.0; N];
        for l in 0..N {
            r[l] = f(self.0[l], o.0[l]);
        }
        Self(r)
    }
    /// `a` where `self < o`, else `b`.
    #[inline(always)]
    fn lt_select(self, o: Self, a: Self, b: Self) -> Self {
        let mut r = [0.0; N];
        for l in 0..N {
            r[l] = if self.0[l] < o.0[l] { a.0[l] } else { b.0[l] };
        }
        Self(r)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        o.lt_select(self, o, self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Self(self.0.map(f64::sqrt))
    }
}

impl<const N: usize> std::ops::Add for V<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.zip(o, |a, b| a + b)
    }
}

impl<const N: usize> std::ops::Sub for V<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.zip(o, |a, b| a - b)
    }
}

impl<const N: usize> std::ops::Mul for V<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.zip(o, |a, b| a * b)
    }
}

/// `sin` and `cos` of each lane: the nearest multiple `k · π/64` is taken out (Cody-Waite, with
/// fdlibm's two-part π/2 scaled by 1/32), `sin` and `cos` of `k · π/64` come from a table of
/// 128 values, those of the rest (|r| <= π/128) from short Taylor polynomials, and the
/// angle-sum formulas put them together. Within 1e-15 of the standard library's value for
/// |x| < [`REDUCTION_LIMIT`] (tested); larger or non-finite lanes get [`f64::sin_cos`]. Only `+ - *`, comparisons and table reads, so each lane
/// computes the same bits whatever `N` is.
#[inline(always)]
pub fn sin_cos_lanes<const N: usize>(x: [f64; N]) -> ([f64; N], [f64; N]) {
    let (s, c) = sin_cos_v(V(x));
    (s.0, c.0)
}

/// `[sin, cos]` of `i · π/64` for `i` in 0..128, rounded from 60-digit values (a one-off
/// computation; the tests check each entry against the standard library and the unit circle).
#[allow(clippy::excessive_precision, clippy::approx_constant)]
static TRIG_TABLE: [[f64; 2]; 128] = [
    [0.0, 1.0],
    [0.049067674327418015, 0.9987954562051724],
    [0.0980171403295606, 0.9951847266721969],
    [0.14673047445536175, 0.989176509964781],
    [0.19509032201612828, 0.9807852804032304],
    [0.2429801799032639, 0.970031253194544],
    [0.2902846772544624, 0.9569403357322088],
    [0.33688985339222005, 0.9415440651830208],
    [0.3826834323650898, 0.9238795325112867],
    [0.4275550934302821, 0.9039892931234433],
    [0.47139673682599764, 0.881921264348355],
    [0.5141027441932218, 0.8577286100002721],
    [0.5555702330196022, 0.8314696123025452],
    [0.5956993044924334, 0.8032075314806449],
    [0.6343932841636455, 0.773010453362737],
    [0.6715589548470184, 0.7409511253549591],
    [0.7071067811865476, 0.7071067811865476],
    [0.7409511253549591, 0.6715589548470184],
    [0.773010453362737, 0.6343932841636455],
    [0.8032075314806449, 0.5956993044924334],
    [0.8314696123025452, 0.5555702330196022],
    [0.8577286100002721, 0.5141027441932218],
    [0.881921264348355, 0.47139673682599764],
    [0.9039892931234433, 0.4275550934302821],
    [0.9238795325112867, 0.3826834323650898],
    [0.9415440651830208, 0.33688985339222005],
    [0.9569403357322088, 0.2902846772544624],
    [0.970031253194544, 0.2429801799032639],
    [0.9807852804032304, 0.19509032201612828],
    [0.989176509964781, 0.14673047445536175],
    [0.9951847266721969, 0.0980171403295606],
    [0.9987954562051724, 0.049067674327418015],
    [1.0, 0.0],
    [0.9987954562051724, -0.049067674327418015],
    [0.9951847266721969, -0.0980171403295606],
    [0.989176509964781, -0.14673047445536175],
    [0.9807852804032304, -0.19509032201612828],
    [0.970031253194544, -0.2429801799032639],
    [0.9569403357322088, -0.2902846772544624],
    [0.9415440651830208, -0.33688985339222005],
    [0.9238795325112867, -0.3826834323650898],
    [0.9039892931234433, -0.4275550934302821],
    [0.881921264348355, -0.47139673682599764],
    [0.8577286100002721, -0.5141027441932218],
    [0.8314696123025452, -0.5555702330196022],
    [0.8032075314806449, -0.5956993044924334],
    [0.773010453362737, -0.6343932841636455],
    [0.7409511253549591, -0.6715589548470184],
    [0.7071067811865476, -0.7071067811865476],
    [0.6715589548470184, -0.7409511253549591],
    [0.6343932841636455, -0.773010453362737],
    [0.5956993044924334, -0.8032075314806449],
    [0.5555702330196022, -0.8314696123025452],
    [0.5141027441932218, -0.8577286100002721],
    [0.47139673682599764, -0.881921264348355],
    [0.4275550934302821, -0.9039892931234433],
    [0.3826834323650898, -0.9238795325112867],
    [0.33688985339222005, -0.9415440651830208],
    [0.2902846772544624, -0.9569403357322088],
    [0.2429801799032639, -0.970031253194544],
    [0.19509032201612828, -0.9807852804032304],
    [0.14673047445536175, -0.989176509964781],
    [0.0980171403295606, -0.9951847266721969],
    [0.049067674327418015, -0.9987954562051724],
    [0.0, -1.0],
    [-0.049067674327418015, -0.9987954562051724],
    [-0.0980171403295606, -0.9951847266721969],
    [-0.14673047445536175, -0.989176509964781],
    [-0.19509032201612828, -0.9807852804032304],
    [-0.2429801799032639, -0.970031253194544],
    [-0.2902846772544624, -0.9569403357322088],
    [-0.33688985339222005, -0.9415440651830208],
    [-0.3826834323650898, -0.9238795325112867],
    [-0.4275550934302821, -0.9039892931234433],
    [-0.47139673682599764, -0.881921264348355],
    [-0.5141027441932218, -0.8577286100002721],
    [-0.5555702330196022, -0.8314696123025452],
    [-0.5956993044924334, -0.8032075314806449],
    [-0.6343932841636455, -0.773010453362737],
    [-0.6715589548470184, -0.7409511253549591],
    [-0.7071067811865476, -0.7071067811865476],
    [-0.7409511253549591, -0.6715589548470184],
    [-0.773010453362737, -0.6343932841636455],
    [-0.8032075314806449, -0.5956993044924334],
    [-0.8314696123025452, -0.5555702330196022],
    [-0.8577286100002721, -0.5141027441932218],
    [-0.881921264348355, -0.47139673682599764],
    [-0.9039892931234433, -0.4275550934302821],
    [-0.9238795325112867, -0.3826834323650898],
    [-0.9415440651830208, -0.33688985339222005],
    [-0.9569403357322088, -0.2902846772544624],
    [-0.970031253194544, -0.2429801799032639],
    [-0.9807852804032304, -0.19509032201612828],
    [-0.989176509964781, -0.14673047445536175],
    [-0.9951847266721969, -0.0980171403295606],
    [-0.9987954562051724, -0.049067674327418015],
    [-1.0, 0.0],
    [-0.9987954562051724, 0.049067674327418015],
    [-0.9951847266721969, 0.0980171403295606],
    [-0.989176509964781, 0.14673047445536175],
    [-0.9807852804032304, 0.19509032201612828],
    [-0.970031253194544, 0.2429801799032639],
    [-0.9569403357322088, 0.2902846772544624],
    [-0.9415440651830208, 0.33688985339222005],
    [-0.9238795325112867, 0.3826834323650898],
    [-0.9039892931234433, 0.4275550934302821],
    [-0.881921264348355, 0.47139673682599764],
    [-0.8577286100002721, 0.5141027441932218],
    [-0.8314696123025452, 0.5555702330196022],
    [-0.8032075314806449, 0.5956993044924334],
    [-0.773010453362737, 0.6343932841636455],
    [-0.7409511253549591, 0.6715589548470184],
    [-0.7071067811865476, 0.7071067811865476],
    [-0.6715589548470184, 0.7409511253549591],
    [-0.6343932841636455, 0.773010453362737],
    [-0.5956993044924334, 0.8032075314806449],
    [-0.5555702330196022, 0.8314696123025452],
    [-0.5141027441932218, 0.8577286100002721],
    [-0.47139673682599764, 0.881921264348355],
    [-0.4275550934302821, 0.9039892931234433],
    [-0.3826834323650898, 0.9238795325112867],
    [-0.33688985339222005, 0.9415440651830208],
    [-0.2902846772544624, 0.9569403357322088],
    [-0.2429801799032639, 0.970031253194544],
    [-0.19509032201612828, 0.9807852804032304],
    [-0.14673047445536175, 0.989176509964781],
    [-0.0980171403295606, 0.9951847266721969],
    [-0.049067674327418015, 0.9987954562051724],
];

// fdlibm's two-part π/2, digit for digit (scaled below).
#[allow(clippy::excessive_precision)]
#[inline(always)]
fn sin_cos_v<const N: usize>(x: V<N>) -> (V<N>, V<N>) {
    const INV_PIO64: f64 = 64.0 / std::f64::consts::PI;
    // fdlibm's first 33 bits of π/2 and the rest, over 32: k · PIO64_1 is exact for |k| < 2²⁰.
    const PIO64_1: f64 = 1.570_796_326_734_125_614_17 / 32.0;
    const PIO64_1T: f64 = 6.077_100_506_506_192_249_32e-11 / 32.0;
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2⁵²: adding it rounds to an integer
    let sp = V::<N>::splat;
    // t = k + MAGIC: its low mantissa bits hold k (two's complement), so k mod 128 indexes the
    // table directly.
    let t = x * sp(INV_PIO64) + sp(MAGIC);
    let k = t - sp(MAGIC);
    let r = (x - k * sp(PIO64_1)) - k * sp(PIO64_1T);
    let z = r * r;
    // sin r = r + r·z·(-1/6 + z/120 - z²/5040), cos r - 1 = z·(-1/2 + z/24 - z²/720): on
    // |r| <= π/128 the next terms are below 1e-17 (relative to r, and absolute).
    let sr = r + (r * z) * (sp(-1.0 / 6.0) + z * (sp(1.0 / 120.0) + z * sp(-1.0 / 5040.0)));
    let cm = z * (sp(-0.5) + z * (sp(1.0 / 24.0) + z * sp(-1.0 / 720.0)));
    let (mut ts, mut tc) = ([0.0; N], [0.0; N]);
    for l in 0..N {
        let [s, c] = TRIG_TABLE[(t.0[l].to_bits() & 127) as usize];
        (ts[l], tc[l]) = (s, c);
    }
    let (ts, tc) = (V(ts), V(tc));
    // sin(a + r) = sin a + (sin a · (cos r - 1) + cos a · sin r), and alike for cos: the table's
    // value plus a small correction.
    let mut s = ts + (ts * cm + tc * sr);
    let mut c = tc + (tc * cm - ts * sr);
    if x.0.iter().any(|v| v.abs().partial_cmp(&REDUCTION_LIMIT) != Some(Ordering::Less)) {
        for l in 0..N {
            if x.0[l].abs().partial_cmp(&REDUCTION_LIMIT) != Some(Ordering::Less) {
                (s.0[l], c.0[l]) = x.0[l].sin_cos();
            }
        }
    }
    (s, c)
}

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

#[cfg(test)]
mod tests {
    use pgvl_world::SplitMix64;

    use std::f64::consts::PI;

    use super::*;
    use crate::arm::ArmChecker;
    use crate::space::{BoxSpace, StateSpace, motion_valid, motion_valid_batched, motion_valid_certified};

    fn random_circles(arm: &PlanarArm, rng: &mut SplitMix64, n: usize) -> Vec<Circle> {
        (0..n)
            .map(|_| {
                let d = 0.5 + 1.9 * rng.uniform();
                let a = std::f64::consts::TAU * rng.uniform();
                Circle {
                    center: [arm.base[0] + d * a.cos(), arm.base[1] + d * a.sin()],
                    radius: 0.3 * rng.uniform(),
                }
            })
            .collect()
    }

    #[test]
    fn sin_cos_lanes_match_the_standard_library() {
        let mut rng = SplitMix64::new(1);
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let scale = [1.0, 10.0, 1e3, 4e4, 1e5][i % 5];
            let x = scale * (2.0 * rng.uniform() - 1.0);
            let ([s], [c]) = sin_cos_lanes([x]);
            let (ws, wc) = x.sin_cos();
            worst = worst.max((s - ws).abs()).max((c - wc).abs());
        }
        assert!(worst < 1e-15, "worst error {worst:e}");
        // Multiples of π/64 (the table's angles) and the points halfway between them, where the
        // reduction switches, with neighbours a few ulps away.
        for k in -1000..=1000 {
            for x in [k as f64 * (PI / 64.0), (k as f64 + 0.5) * (PI / 64.0)] {
                for x in [x, f64::from_bits(x.to_bits() + 3), f64::from_bits(x.to_bits().max(3) - 3)] {
                    let ([s], [c]) = sin_cos_lanes([x]);
                    assert!((s - x.sin()).abs() < 1e-15 && (c - x.cos()).abs() < 1e-15, "{x}");
                }
            }
        }
        // Each table entry agrees with the standard library at its angle (rounded to f64, which
        // moves it by up to 4.4e-16) and is a point of the unit circle.
        for (i, &[s, c]) in TRIG_TABLE.iter().enumerate() {
            let (ws, wc) = (i as f64 * (PI / 64.0)).sin_cos();
            assert!((s - ws).abs() < 1e-15 && (c - wc).abs() < 1e-15, "entry {i}");
            assert!((s * s + c * c - 1.0).abs() < 4.5e-16, "entry {i}");
        }
        // Near the reduction limit, on both sides.
        for x in [REDUCTION_LIMIT * (1.0 - 1e-12), -REDUCTION_LIMIT * (1.0 - 1e-12), REDUCTION_LIMIT] {
            let ([s], [c]) = sin_cos_lanes([x]);
            assert!((s - x.sin()).abs() < 1e-15 && (c - x.cos()).abs() < 1e-15, "{x}");
        }
        // Too large for the reduction, or not finite: the standard library's answer.
        for x in [1e6, -3e7, 1e300, f64::INFINITY, f64::NAN] {
            let ([s], [c]) = sin_cos_lanes([x]);
            let (ws, wc) = x.sin_cos();
            assert!(s.to_bits() == ws.to_bits() && c.to_bits() == wc.to_bits(), "{x}");
        }
        // Lanes do not depend on their neighbours.
        let xs = [0.3, 1e6, -2.0, 7.5];
        let (s4, c4) = sin_cos_lanes(xs);
        for l in 0..4 {
            let ([s], [c]) = sin_cos_lanes([xs[l]]);
            assert!(s4[l].to_bits() == s.to_bits() && c4[l].to_bits() == c.to_bits());
        }
    }

    #[test]
    fn batches_agree_with_one_by_one_and_with_the_world_checker() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(2);
        let mut q = vec![0.0; 3];
        let (mut valid, mut invalid) = (0, 0);
        for trial in 0..400 {
            let circles = random_circles(&arm, &mut rng, 1 + trial % 6);
            let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
            let world = ArmChecker { arm: &arm, circles: &circles };
            let count = 1 + trial % 23;
            let mut states = Vec::new();
            for _ in 0..count {
                space.sample(&mut rng, &mut q);
                // Some states outside the limits.
                if rng.uniform() < 0.05 {
                    q[1] = 2.6;
                }
                states.extend_from_slice(&q);
            }
            let one_by_one: Vec<bool> = states.chunks(3).map(|s| fast.is_valid(s)).collect();
            for (s, &v) in states.chunks(3).zip(&one_by_one) {
                assert_eq!(v, world.is_valid(s), "{s:?} among {circles:?}");
                if v { valid += 1 } else { invalid += 1 }
            }
            assert_eq!(fast.first_invalid(&states), one_by_one.iter().position(|v| !v));
            // Every suffix, so that each state is first in some batch and the short last group
            // is exercised at every length; the portable build (the AVX2 one where the CPU has
            // it) agrees.
            let portable = crate::with_portable_builds(|| ArmBatchChecker::new(&arm, &circles).unwrap());
            for k in 0..count {
                let want = one_by_one[k..].iter().position(|v| !v);
                assert_eq!(fast.first_invalid(&states[3 * k..]), want, "suffix {k}");
                assert_eq!(portable.first_invalid(&states[3 * k..]), want, "suffix {k}, portable");
            }
        }
        assert!(valid > 1000 && invalid > 1000, "{valid} valid, {invalid} invalid");
    }

    /// Where [`contact_site`] puts a circle: link `j`, the point `p` at fraction `u` along it, the
    /// direction `normal` to the circle's centre, and the circle's radius.
    struct Site {
        j: usize,
        u: f64,
        p: [f64; 2],
        normal: [f64; 2],
        radius: f64,
    }

    /// A random configuration (into `q`) and a site on one of its links for a circle at a chosen
    /// clearance: a point inside the segment, where the nearest point is the foot of the normal;
    /// or, with probability `end_share`, the link's far end, where it is the end itself.
    fn contact_site(
        arm: &PlanarArm,
        space: &BoxSpace,
        rng: &mut SplitMix64,
        q: &mut [f64],
        end_share: f64,
    ) -> Site {
        let mut joints = Vec::new();
        space.sample(rng, q);
        arm.joints_into(q, &mut joints);
        let j = rng.below(arm.dof() as u64) as usize;
        let (a, b) = (joints[j], joints[j + 1]);
        let (u, normal) = if end_share == 0.0 || rng.uniform() < 1.0 - end_share {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = dx.hypot(dy);
            (0.1 + 0.8 * rng.uniform(), [-dy / l, dx / l])
        } else {
            let t = std::f64::consts::TAU * rng.uniform();
            (1.0, [t.cos(), t.sin()])
        };
        let p = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
        Site { j, u, p, normal, radius: 0.05 + 0.25 * rng.uniform() }
    }

    #[test]
    fn near_contact_agrees_with_the_world_checker() {
        // A circle placed at clearance `gap` from a point of a link (positive: just apart).
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(3);
        let mut q = vec![0.0; 3];
        for _ in 0..5000 {
            let Site { j, u, p, normal, radius } = contact_site(&arm, &space, &mut rng, &mut q, 0.2);
            for gap in [1e-3, 1e-6, 1e-9, 1e-12, -1e-12, -1e-9, -1e-6] {
                let d = radius + arm.link_radius + gap;
                let c = Circle { center: [p[0] + d * normal[0], p[1] + d * normal[1]], radius };
                let fast = ArmBatchChecker::new(&arm, &[c]).unwrap();
                let world = ArmChecker { arm: &arm, circles: &[c] };
                let v = fast.is_valid(&q);
                assert_eq!(v, world.is_valid(&q), "gap {gap:e}, q {q:?}, link {j}, u {u}");
                assert_eq!(fast.first_invalid(&[q.clone(), q.clone()].concat()), (!v).then_some(0));
                // An end touching a circle can only be apart for a positive gap, and a link
                // overlapping it (negative gap) always collides.
                if gap < 0.0 {
                    assert!(!v, "gap {gap:e}");
                }
            }
        }
    }

    #[test]
    fn batched_motions_agree_with_one_by_one_motions() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(4);
        let (mut a, mut b) = (vec![0.0; 3], vec![0.0; 3]);
        let (mut valid, mut invalid) = (0, 0);
        for trial in 0..3000 {
            let circles = random_circles(&arm, &mut rng, 1 + trial % 4);
            let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
            let world = ArmChecker { arm: &arm, circles: &circles };
            let mut draw = |q: &mut Vec<f64>| {
                (0..10_000).any(|_| {
                    space.sample(&mut rng, q);
                    fast.is_valid(q)
                })
            };
            if !(draw(&mut a) && draw(&mut b)) {
                continue;
            }
            // Short motions too, down to a single step.
            let t = [1.0, 0.3, 0.05, 0.01, 0.0][trial % 5];
            let end: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + (y - x) * t).collect();
            for res in [0.02, 0.2] {
                let want = motion_valid(&space, &fast, &a, &end, res);
                assert_eq!(motion_valid_batched(&space, &fast, &a, &end, res), want);
                assert_eq!(motion_valid(&space, &world, &a, &end, res), want);
                if want { valid += 1 } else { invalid += 1 }
            }
        }
        assert!(valid > 500 && invalid > 500, "{valid} valid, {invalid} invalid");
    }

    /// A random step direction for spans: sometimes along one joint only, sometimes zero.
    fn random_step(rng: &mut SplitMix64, dof: usize) -> Vec<f64> {
        let scale = [0.02, 0.001, 0.2][rng.below(3) as usize];
        let mut step: Vec<f64> = (0..dof).map(|_| scale * (2.0 * rng.uniform() - 1.0)).collect();
        match rng.below(6) {
            0 => step.iter_mut().skip(1).for_each(|v| *v = 0.0),
            1 => step.iter_mut().take(dof - 1).for_each(|v| *v = 0.0),
            2 if rng.below(4) == 0 => step.iter_mut().for_each(|v| *v = 0.0),
            _ => {}
        }
        step
    }

    #[test]
    fn spans_certify_every_state_they_cover() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(5);
        let mut q = vec![0.0; 3];
        let (mut covered, mut invalid, mut wide) = (0, 0, 0);
        for trial in 0..3000 {
            let circles = random_circles(&arm, &mut rng, 1 + trial % 6);
            let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
            space.sample(&mut rng, &mut q);
            // Some states right at a joint limit, or just outside.
            match trial % 17 {
                0 => q[1] = 2.5,
                1 => q[2] = -2.5 - 1e-12,
                _ => {}
            }
            let step = random_step(&mut rng, 3);
            let [one] = fast.valid_spans([&q[..]], &step);
            // Lanes do not depend on their neighbours.
            let [with_other, _] = fast.valid_spans([&q[..], &[0.1, 2.0, -1.0][..]], &step);
            assert_eq!(one.map(f64::to_bits), with_other.map(f64::to_bits));
            assert_eq!(one.is_some(), fast.is_valid(&q), "{q:?} among {circles:?}");
            let Some(s) = one else {
                invalid += 1;
                continue;
            };
            assert!(s >= 0.0);
            if s >= 1.0 {
                wide += 1;
            }
            // States across the span, its ends included, as interpolation computes them.
            let s = s.min(1e6);
            for k in 0..=20 {
                let tau = -s + 2.0 * s * k as f64 / 20.0;
                let p: Vec<f64> = q.iter().zip(&step).map(|(x, d)| x + d * tau).collect();
                assert!(fast.is_valid(&p), "{p:?}: tau {tau} of span {s} from {q:?}, step {step:?}");
                covered += 1;
            }
        }
        assert!(invalid > 300 && wide > 1000 && covered > 40_000, "{invalid} invalid, {wide} wide spans");
    }

    #[test]
    fn lanes_agree_for_longer_arms() {
        // Four and five links: the sines and cosines are computed ahead for some lane counts
        // (links × lanes up to 8, 4 for one lane) and link by link for others; same bits.
        let (mut valid, mut invalid) = (0, 0);
        for links in [4usize, 5] {
            let arm = PlanarArm {
                link_lengths: vec![0.6; links],
                link_radius: 0.05,
                base: [0.0, 0.0],
                joint_limits: vec![[-2.5, 2.5]; links],
            };
            let space = BoxSpace::new(&arm.joint_limits);
            let mut rng = SplitMix64::new(9 + links as u64);
            for trial in 0..500 {
                let circles = random_circles(&arm, &mut rng, 1 + trial % 4);
                let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
                let qs: Vec<Vec<f64>> = (0..4)
                    .map(|_| {
                        let mut q = vec![0.0; links];
                        space.sample(&mut rng, &mut q);
                        q
                    })
                    .collect();
                let step = random_step(&mut rng, links);
                let bits = |s: Option<f64>| s.map(f64::to_bits);
                let one: Vec<Option<f64>> = qs.iter().map(|q| fast.valid_spans([&q[..]], &step)[0]).collect();
                let two = fast.valid_spans([&qs[0][..], &qs[1][..]], &step);
                let four = fast.valid_spans([&qs[0][..], &qs[1][..], &qs[2][..], &qs[3][..]], &step);
                for l in 0..4 {
                    assert_eq!(bits(four[l]), bits(one[l]), "{links} links, lane {l} of 4");
                    assert_eq!(one[l].is_some(), fast.is_valid(&qs[l]));
                    if one[l].is_some() { valid += 1 } else { invalid += 1 }
                }
                for l in 0..2 {
                    assert_eq!(bits(two[l]), bits(one[l]), "{links} links, lane {l} of 2");
                }
                let mut certificate = vec![0.0; fast.certificate_len()];
                assert_eq!(bits(fast.certify(&qs[0], &step, &mut certificate)), bits(one[0]));
            }
        }
        assert!(valid > 300 && invalid > 300, "{valid} valid, {invalid} invalid");
    }

    #[test]
    fn spans_hold_for_a_large_arm_too() {
        // The margin scales with the arm: the same world 10,000 times larger.
        let small = PlanarArm::three_link();
        let k = 1e4;
        let arm = PlanarArm {
            link_lengths: small.link_lengths.iter().map(|l| l * k).collect(),
            link_radius: small.link_radius * k,
            ..small.clone()
        };
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(8);
        let mut q = vec![0.0; 3];
        let mut wide = 0;
        for trial in 0..2000 {
            let circles: Vec<Circle> = random_circles(&small, &mut rng, 1 + trial % 4)
                .iter()
                .map(|c| Circle { center: [c.center[0] * k, c.center[1] * k], radius: c.radius * k })
                .collect();
            let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
            space.sample(&mut rng, &mut q);
            let step = random_step(&mut rng, 3);
            let [Some(s)] = fast.valid_spans([&q[..]], &step) else { continue };
            wide += (s >= 1.0) as usize;
            let s = s.min(1e6);
            for tau in [-s, -s / 2.0, s / 3.0, s] {
                let p: Vec<f64> = q.iter().zip(&step).map(|(x, d)| x + d * tau).collect();
                assert!(fast.is_valid(&p), "tau {tau} of span {s} from {q:?}, step {step:?}");
            }
        }
        assert!(wide > 300, "{wide} wide spans");
    }

    #[test]
    fn spans_near_contact_stay_within_the_gap() {
        // A circle at clearance `gap` from a link: the span along any step cannot reach past it.
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(6);
        let mut q = vec![0.0; 3];
        for _ in 0..3000 {
            let Site { j, p, normal, radius, .. } = contact_site(&arm, &space, &mut rng, &mut q, 0.0);
            let step = random_step(&mut rng, 3);
            for gap in [1e-2, 1e-4, 1e-8, 1e-10, 1e-13, -1e-13] {
                let d = radius + arm.link_radius + gap;
                let c = Circle { center: [p[0] + d * normal[0], p[1] + d * normal[1]], radius };
                let fast = ArmBatchChecker::new(&arm, &[c]).unwrap();
                let [span] = fast.valid_spans([&q[..]], &step);
                assert_eq!(span.is_some(), fast.is_valid(&q), "gap {gap:e}");
                if let Some(s) = span {
                    // Within the margin of contact nothing is certified, unless the step
                    // leaves link `j` where it is.
                    let mut cumulative = 0.0;
                    let moves = (0..=j).any(|m| {
                        cumulative += step[m];
                        cumulative != 0.0
                    });
                    if gap <= fast.clear_margin && moves {
                        assert_eq!(s, 0.0, "gap {gap:e}, step {step:?}");
                    }
                    let s = s.min(1e6);
                    for tau in [-s, s] {
                        let p: Vec<f64> = q.iter().zip(&step).map(|(x, d)| x + d * tau).collect();
                        assert!(fast.is_valid(&p), "gap {gap:e}, tau {tau}");
                    }
                }
            }
        }
    }

    #[test]
    fn certified_motions_agree_with_one_by_one_motions() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let mut rng = SplitMix64::new(7);
        let (mut a, mut b) = (vec![0.0; 3], vec![0.0; 3]);
        let (mut valid, mut invalid) = (0, 0);
        for trial in 0..3000 {
            let circles = random_circles(&arm, &mut rng, 1 + trial % 4);
            let fast = ArmBatchChecker::new(&arm, &circles).unwrap();
            let mut draw = |q: &mut Vec<f64>| {
                (0..10_000).any(|_| {
                    space.sample(&mut rng, q);
                    fast.is_valid(q)
                })
            };
            if !(draw(&mut a) && draw(&mut b)) {
                continue;
            }
            // Motions that end on a joint limit, short motions, a single step, none at all.
            if trial % 7 == 0 {
                b[1] = 2.5;
            }
            let t = [1.0, 0.3, 0.05, 0.01, 0.0][trial % 5];
            let end: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + (y - x) * t).collect();
            for res in [0.02, 0.2, 0.002] {
                let want = motion_valid(&space, &fast, &a, &end, res);
                assert_eq!(
                    motion_valid_certified(&space, &fast, &a, &end, res),
                    want,
                    "{a:?} → {end:?} at {res}"
                );
                if want { valid += 1 } else { invalid += 1 }
            }
        }
        assert!(valid > 500 && invalid > 500, "{valid} valid, {invalid} invalid");
    }

    #[test]
    fn far_circles_are_not_tested_against_near_links() {
        let arm = PlanarArm::three_link();
        // 1.9 from the base: out of the first link's reach (1.0 + 0.05 + 0.1), within the others'.
        let c = Circle { center: [0.0, 1.9], radius: 0.1 };
        let fast = ArmBatchChecker::new(&arm, &[c]).unwrap();
        let per_link: Vec<usize> = fast.links.iter().map(|l| l.circles.1 - l.circles.0).collect();
        assert_eq!(per_link, [0, 1, 1]);
        // Beyond the whole arm: no tests at all.
        let far = Circle { center: [3.0, 0.0], radius: 0.1 };
        assert!(ArmBatchChecker::new(&arm, &[far]).unwrap().circles.is_empty());
        assert!(ArmBatchChecker::new(&arm, &[Circle { center: [0.0, 0.0], radius: -1.0 }]).is_err());
    }
}
