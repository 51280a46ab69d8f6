//! State spaces and validity checkers: what a sampling-based planner needs to know of a robot.

use pgvl_world::SplitMix64;

/// A continuous state space (OMPL's `StateSpace`): sampling, a metric and interpolation.
pub trait StateSpace {
    /// Number of coordinates of a state.
    fn dim(&self) -> usize;
    /// A uniformly random state, written into `out` (`dim` values).
    fn sample(&self, rng: &mut SplitMix64, out: &mut [f64]);
    /// The distance between two states.
    fn distance(&self, a: &[f64], b: &[f64]) -> f64;
    /// A monotone function of [`distance`](Self::distance) that is cheaper to compute, for
    /// comparisons only (nearest-neighbour scans): the square of the distance by default; spaces
    /// with a Euclidean metric override it to skip the square root.
    fn distance_sq(&self, a: &[f64], b: &[f64]) -> f64 {
        let d = self.distance(a, b);
        d * d
    }
    /// Whether [`distance_sq`](Self::distance_sq) is `Σ (a_i - b_i)²`, summed in coordinate
    /// order from zero, and [`distance`](Self::distance) its square root. Planners then scan for
    /// nearest neighbours in vectorised blocks, with the same results. `false` by default.
    fn is_euclidean(&self) -> bool {
        false
    }
    /// The state a fraction `t` ∈ [0, 1] of the way from `a` to `b`, written into `out`.
    fn interpolate(&self, a: &[f64], b: &[f64], t: f64, out: &mut [f64]);
    /// The largest distance between two states of the space (OMPL's `getMaximumExtent`).
    fn max_extent(&self) -> f64;
}

/// Decides whether a single state is allowed (OMPL's `StateValidityChecker`).
pub trait ValidityChecker {
    /// Whether `q` is within bounds and free of collision.
    fn is_valid(&self, q: &[f64]) -> bool;
}

/// A validity checker that tests many states in one call, so that an implementation can work on
/// several states at once (structure-of-arrays lanes that the compiler vectorises). It must give
/// each state the same answer as [`ValidityChecker::is_valid`].
pub trait BatchValidityChecker: ValidityChecker {
    /// The index of the first invalid state of `states` (`dim` values per state, one state after
    /// another), or `None` when all are valid. Work may stop at the first invalid state.
    fn first_invalid(&self, states: &[f64]) -> Option<usize>;
}

/// A validity checker that also certifies the states around a valid one along a straight motion,
/// from how far the state is from trouble (its clearance from the obstacles and its margin to the
/// joint limits). [`motion_valid_certified`] then skips the certified states: it gives the same
/// answer as [`motion_valid`] while testing a fraction of the states.
pub trait SpanChecker: ValidityChecker {
    /// For each of `N` states: `None` when it is invalid (exactly when
    /// [`is_valid`](ValidityChecker::is_valid) says so), else `Some(s)` with `s >= 0` such that
    /// every state `q + τ · step` with `|τ| <= s` is valid as well, also as computed by
    /// interpolation (within rounding of that line).
    fn valid_spans<const N: usize>(&self, states: [&[f64]; N], step: &[f64]) -> [Option<f64>; N];

    /// How many values a certificate has ([`certify`](Self::certify)); 0, the default, for a
    /// checker without certificates.
    fn certificate_len(&self) -> usize {
        0
    }

    /// [`valid_spans`](Self::valid_spans) of one state, also writing its certificate
    /// ([`certificate_len`](Self::certificate_len) values; complete only when the state is
    /// valid, so a caller keeps it only then): what
    /// [`span_of`](Self::span_of) needs to give its span along any other step without testing
    /// it again (a planner keeps one with each tree state).
    fn certify(&self, q: &[f64], step: &[f64], certificate: &mut [f64]) -> Option<f64> {
        let _ = certificate;
        let [s] = self.valid_spans([q], step);
        s
    }

    /// The span along `step` of a valid state whose certificate is `certificate`, as
    /// [`valid_spans`](Self::valid_spans) would give it; `None` (the default) when the checker has
    /// no certificates and the state must be tested instead.
    fn span_of(&self, certificate: &[f64], step: &[f64]) -> Option<f64> {
        let _ = (certificate, step);
        None
    }
}

/// [`motion_valid_certified`] tests up to this many states per call of
/// [`SpanChecker::valid_spans`].
const SPAN_GROUP: usize = 2;

/// Where states are generated for [`motion_valid_batched`]: this many at a time.
const MOTION_CHUNK: usize = 16;
/// States of up to this many coordinates are batched on the stack, larger ones in a heap buffer.
const STACK_DIM: usize = 8;

/// The most states one motion check tests: a resolution finer than the space's
/// [`max_extent`](StateSpace::max_extent) / `MAX_MOTION_STATES` fails [`check_resolution`]
/// (a million states along a motion across the space; the default 0.02 rad gives under 500 on
/// the default arm's joint box).
pub const MAX_MOTION_STATES: usize = 1_000_000;

/// Checks a motion-check `resolution` for `space`: a number > 0 with at most
/// [`MAX_MOTION_STATES`] states along the longest motion (`field` names the setting in the
/// error); also fails when the space's extent is not finite (its bounds cannot be sampled).
pub fn check_resolution<S: StateSpace + ?Sized>(
    space: &S,
    field: &'static str,
    resolution: f64,
) -> crate::Result<()> {
    let extent = space.max_extent();
    if !extent.is_finite() {
        return Err(crate::PlanError::InvalidConfig {
            field: "bounds",
            value: format!("a space of extent {extent}"),
            expected: "finite bounds (the largest distance between two states overflows)",
        });
    }
    let min = extent / MAX_MOTION_STATES as f64;
    if !(resolution.is_finite() && resolution > 0.0 && resolution >= min) {
        return Err(crate::PlanError::Resolution {
            field,
            value: resolution,
            min,
            extent,
            states: MAX_MOTION_STATES,
        });
    }
    Ok(())
}

/// A box of ℝⁿ with the Euclidean metric (OMPL's `RealVectorStateSpace`), e.g. joint angles
/// within their limits.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxSpace {
    /// Lower bound of each coordinate.
    pub lo: Vec<f64>,
    /// Upper bound of each coordinate.
    pub hi: Vec<f64>,
}

impl BoxSpace {
    /// The box `[lo_i, hi_i]` of each `bounds[i]`.
    pub fn new(bounds: &[[f64; 2]]) -> Self {
        Self { lo: bounds.iter().map(|b| b[0]).collect(), hi: bounds.iter().map(|b| b[1]).collect() }
    }
}

// Small and hot: `#[inline]` lets them inline into the planners across codegen units.
impl StateSpace for BoxSpace {
    #[inline]
    fn dim(&self) -> usize {
        self.lo.len()
    }
    #[inline]
    fn sample(&self, rng: &mut SplitMix64, out: &mut [f64]) {
        for ((o, lo), hi) in out.iter_mut().zip(&self.lo).zip(&self.hi) {
            *o = lo + (hi - lo) * rng.uniform();
        }
    }
    #[inline]
    fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        self.distance_sq(a, b).sqrt()
    }
    #[inline]
    fn distance_sq(&self, a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0, |acc, (x, y)| acc + (x - y) * (x - y))
    }
    #[inline]
    fn is_euclidean(&self) -> bool {
        true
    }
    #[inline]
    fn interpolate(&self, a: &[f64], b: &[f64], t: f64, out: &mut [f64]) {
        for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
            *o = x + (y - x) * t;
        }
    }
    fn max_extent(&self) -> f64 {
        self.lo.iter().zip(&self.hi).map(|(l, h)| (h - l) * (h - l)).sum::<f64>().sqrt()
    }
}

/// Whether the straight motion from `a` to `b` is valid, checked as OMPL's
/// `DiscreteMotionValidator` does: `b` itself, then the `n - 1` states between, where
/// `n = ceil(distance / resolution)` (`a` is assumed valid), coarse to fine: the states at odd
/// multiples of the largest power-of-two stride first, then of half that stride, and so on
/// (OMPL bisects breadth first, to the same effect). The states checked and the answer are
/// those of an in-order walk; a collision is usually found sooner, and no memory is taken.
pub fn motion_valid<S: StateSpace + ?Sized, V: ValidityChecker + ?Sized>(
    space: &S,
    checker: &V,
    a: &[f64],
    b: &[f64],
    resolution: f64,
) -> bool {
    if !checker.is_valid(b) {
        return false;
    }
    let n = (space.distance(a, b) / resolution).ceil() as usize;
    if n < 2 {
        return true;
    }
    let dim = space.dim();
    let (mut stack, mut heap) = ([0.0; STACK_DIM], Vec::new());
    let q = scratch(&mut stack, &mut heap, dim, 1);
    coarse_to_fine(n, |i| {
        space.interpolate(a, b, i as f64 / n as f64, q);
        checker.is_valid(q)
    })
}

/// Room for `states` states of `dim` coordinates: the front of `stack` (which has room for
/// [`STACK_DIM`]-coordinate states) when they fit, else `heap`, grown to size. The motion checks
/// take no heap memory for small states this way.
fn scratch<'a, const K: usize>(
    stack: &'a mut [f64; K],
    heap: &'a mut Vec<f64>,
    dim: usize,
    states: usize,
) -> &'a mut [f64] {
    if dim <= STACK_DIM {
        &mut stack[..states * dim]
    } else {
        heap.resize(states * dim, 0.0);
        heap
    }
}

/// Calls `visit` on each of `1..n` once, coarse to fine (odd multiples of the largest
/// power-of-two stride below `n` first, then of half that stride, ...), until it returns `false`;
/// returns whether all were visited. Index `i` comes at the stride of its lowest set bit.
fn coarse_to_fine(n: usize, mut visit: impl FnMut(usize) -> bool) -> bool {
    if n < 2 {
        return true;
    }
    let mut stride = (n - 1).next_power_of_two();
    while stride >= 1 {
        for i in (stride..n).step_by(2 * stride) {
            if !visit(i) {
                return false;
            }
        }
        stride /= 2;
    }
    true
}

/// [`motion_valid`] with a [`BatchValidityChecker`]: the same states (`b`, then the `n - 1`
/// states between, coarse to fine), generated 16 at a time and handed to
/// [`BatchValidityChecker::first_invalid`]; the same answer. Work stops at the first chunk that
/// holds an invalid state, so it may check a few states that the one-by-one walk would not.
pub fn motion_valid_batched<S: StateSpace + ?Sized, V: BatchValidityChecker + ?Sized>(
    space: &S,
    checker: &V,
    a: &[f64],
    b: &[f64],
    resolution: f64,
) -> bool {
    let dim = space.dim();
    let n = (space.distance(a, b) / resolution).ceil() as usize;
    let (mut stack, mut heap) = ([0.0; MOTION_CHUNK * STACK_DIM], Vec::new());
    let buf = scratch(&mut stack, &mut heap, dim, MOTION_CHUNK);
    // `b` goes first, as in the one-by-one walk.
    buf[..dim].copy_from_slice(b);
    let mut filled = 1;
    let all = coarse_to_fine(n, |i| {
        if filled == MOTION_CHUNK {
            if checker.first_invalid(buf).is_some() {
                return false;
            }
            filled = 0;
        }
        space.interpolate(a, b, i as f64 / n as f64, &mut buf[filled * dim..(filled + 1) * dim]);
        filled += 1;
        true
    });
    all && checker.first_invalid(&buf[..filled * dim]).is_none()
}

/// [`motion_valid`] with a [`SpanChecker`], for a [`BoxSpace`] (whose interpolation is the
/// straight line `a + (b - a) t`): the same answer (`b`, then the `n - 1` states between, each
/// valid), but a state certified by a checked state's span is not tested itself. `b` and `a` go
/// first (`a` is assumed valid, as in [`motion_valid`], and only lends its span); what they leave
/// is cut into up to two stretches, and the stretches not yet certified are bisected depth
/// first, the midpoints of up to two per call of [`SpanChecker::valid_spans`].
pub fn motion_valid_certified<V: SpanChecker + ?Sized>(
    space: &BoxSpace,
    checker: &V,
    a: &[f64],
    b: &[f64],
    resolution: f64,
) -> bool {
    motion_valid_certified_in(space, checker, (a, None), (b, None), resolution, &mut Vec::new())
}

/// [`motion_valid_certified`] with certificates ([`SpanChecker::certify`]): `a.1`, when given,
/// is `a`'s certificate, so that `a` is not tested again; `b.1`, when given, receives `b`'s
/// (written whenever `b` is tested, complete when `b` is valid; meaningful only when the motion
/// is valid). `todo` is the stack of stretches still to check (cleared
/// first), so that a caller checking many motions reuses one allocation.
#[inline(always)]
pub(crate) fn motion_valid_certified_in<V: SpanChecker + ?Sized>(
    space: &BoxSpace,
    checker: &V,
    (a, a_certificate): (&[f64], Option<&[f64]>),
    (b, b_certificate): (&[f64], Option<&mut [f64]>),
    resolution: f64,
    todo: &mut Vec<(usize, usize)>,
) -> bool {
    let dim = space.dim();
    let n = (space.distance(a, b) / resolution).ceil() as usize;
    let (mut stack, mut heap) = ([0.0; (1 + SPAN_GROUP) * STACK_DIM], Vec::new());
    let buf = scratch(&mut stack, &mut heap, dim, 1 + SPAN_GROUP);
    let (step, lanes) = buf.split_at_mut(dim);
    for ((d, x), y) in step.iter_mut().zip(a).zip(b) {
        *d = if n > 0 { (y - x) / n as f64 } else { 0.0 };
    }
    let step = &*step;
    let known_a = a_certificate.and_then(|c| checker.span_of(c, step));
    let (span_b, span_a) = match (known_a, b_certificate) {
        (Some(span_a), Some(out)) => (checker.certify(b, step, out), Some(span_a)),
        (Some(span_a), None) => (checker.valid_spans([b], step)[0], Some(span_a)),
        (None, Some(out)) => (checker.certify(b, step, out), checker.valid_spans([a], step)[0]),
        (None, None) => {
            let [span_b, span_a] = checker.valid_spans([b, a], step);
            (span_b, span_a)
        }
    };
    let Some(span_b) = span_b else {
        return false;
    };
    if n < 2 {
        return true;
    }
    // States within `cover(s)` indices of a checked state are certified.
    let cover = |s: f64| if s >= n as f64 { n } else { s as usize };
    let (lo, hi) = (1 + span_a.map_or(0, cover), (n - 1).saturating_sub(cover(span_b)));
    todo.clear();
    if lo <= hi {
        // What is left, as the first group tests it: two halves when one span like those of `a`
        // and `b` (`reach` states) cannot cover it all, else whole (no division by a variable on
        // this path, which every motion takes).
        const { assert!(SPAN_GROUP == 2) };
        let reach = 2 * cover(span_b).min(span_a.map_or(0, cover)) + 1;
        let total = hi - lo + 1;
        if total > reach {
            let half = lo + total / 2;
            todo.push((half, hi));
            todo.push((lo, half - 1));
        } else {
            todo.push((lo, hi));
        }
    }
    while !todo.is_empty() {
        // Up to a group of stretches; each one's midpoint is tested.
        let k = todo.len().min(SPAN_GROUP);
        let mut group = [(0usize, 0usize, 0usize); SPAN_GROUP];
        for (g, slot) in group.iter_mut().enumerate().take(k) {
            let (lo, hi) = todo.pop().expect("k <= len");
            let m = lo + (hi - lo) / 2;
            space.interpolate(a, b, m as f64 / n as f64, &mut lanes[g * dim..(g + 1) * dim]);
            *slot = (lo, m, hi);
        }
        let lane = |g: usize| &lanes[g * dim..(g + 1) * dim];
        let mut spans = [None; SPAN_GROUP];
        match k {
            1 => spans[..1].copy_from_slice(&checker.valid_spans([lane(0)], step)),
            _ => spans.copy_from_slice(&checker.valid_spans([lane(0), lane(1)], step)),
        }
        for (&(lo, m, hi), s) in group.iter().zip(spans).take(k) {
            let Some(s) = s else {
                return false;
            };
            let c = cover(s);
            // The stretches on either side that the span leaves uncertified.
            if m > lo + c {
                todo.push((lo, m - c - 1));
            }
            if m + c < hi {
                todo.push((m + c + 1, hi));
            }
        }
    }
    true
}

/// The length of a path under the space's metric.
pub fn path_length<S: StateSpace + ?Sized>(space: &S, path: &[Vec<f64>]) -> f64 {
    path.windows(2).map(|w| space.distance(&w[0], &w[1])).sum()
}

/// Whether every motion of `path` is valid (its first state included).
pub fn path_valid<S: StateSpace + ?Sized, V: ValidityChecker + ?Sized>(
    space: &S,
    checker: &V,
    path: &[Vec<f64>],
    resolution: f64,
) -> bool {
    path.first().is_some_and(|q| checker.is_valid(q))
        && path.windows(2).all(|w| motion_valid(space, checker, &w[0], &w[1], resolution))
}

#[cfg(test)]
mod tests {
    use std::cell::RefCell;

    use super::*;

    /// Valid outside a disc of radius 0.3 at (0.5, 0.5); records every state it is asked about.
    struct Disc(RefCell<Vec<Vec<f64>>>);

    impl ValidityChecker for Disc {
        fn is_valid(&self, q: &[f64]) -> bool {
            self.0.borrow_mut().push(q.to_vec());
            (q[0] - 0.5).powi(2) + (q[1] - 0.5).powi(2) > 0.09
        }
    }

    #[test]
    fn coarse_to_fine_checks_the_in_order_states_and_agrees() {
        let space = BoxSpace::new(&[[0.0, 1.0], [0.0, 1.0]]);
        let mut rng = SplitMix64::new(3);
        let (mut a, mut b) = (vec![0.0; 2], vec![0.0; 2]);
        for _ in 0..300 {
            space.sample(&mut rng, &mut a);
            space.sample(&mut rng, &mut b);
            let checker = Disc(RefCell::new(Vec::new()));
            let got = motion_valid(&space, &checker, &a, &b, 0.02);
            // The reference: b, then every interior state in order.
            let n = (space.distance(&a, &b) / 0.02).ceil() as usize;
            let mut states = vec![b.clone()];
            let mut q = vec![0.0; 2];
            for i in 1..n {
                space.interpolate(&a, &b, i as f64 / n as f64, &mut q);
                states.push(q.clone());
            }
            let reference = Disc(RefCell::new(Vec::new()));
            let want = states.iter().all(|s| reference.is_valid(s));
            assert_eq!(got, want);
            let mut asked = checker.0.into_inner();
            if want {
                // All states checked, each once.
                let key = |v: &Vec<f64>| (v[0].to_bits(), v[1].to_bits());
                asked.sort_by_key(key);
                states.sort_by_key(key);
                assert_eq!(asked, states);
            } else {
                assert!(asked.iter().all(|s| states.contains(s)), "only states of the walk");
            }
        }
    }
}
