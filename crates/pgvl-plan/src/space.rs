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

/// Where states are generated for [`motion_valid_batched`]: this many at a time.
const MOTION_CHUNK: usize = 16;
/// States of up to this many coordinates are batched on the stack, larger ones in a heap buffer.
const STACK_DIM: usize = 8;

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

impl StateSpace for BoxSpace {
    fn dim(&self) -> usize {
        self.lo.len()
    }
    fn sample(&self, rng: &mut SplitMix64, out: &mut [f64]) {
        for ((o, lo), hi) in out.iter_mut().zip(&self.lo).zip(&self.hi) {
            *o = lo + (hi - lo) * rng.uniform();
        }
    }
    fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        self.distance_sq(a, b).sqrt()
    }
    fn distance_sq(&self, a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0, |acc, (x, y)| acc + (x - y) * (x - y))
    }
    fn is_euclidean(&self) -> bool {
        true
    }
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
    let mut stack = [0.0; STACK_DIM];
    let mut heap = Vec::new();
    let q = if dim <= STACK_DIM {
        &mut stack[..dim]
    } else {
        heap.resize(dim, 0.0);
        &mut heap[..]
    };
    coarse_to_fine(n, |i| {
        space.interpolate(a, b, i as f64 / n as f64, q);
        checker.is_valid(q)
    })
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
    let mut stack = [0.0; MOTION_CHUNK * STACK_DIM];
    let mut heap = Vec::new();
    let buf = if dim <= STACK_DIM {
        &mut stack[..MOTION_CHUNK * dim]
    } else {
        heap.resize(MOTION_CHUNK * dim, 0.0);
        &mut heap[..]
    };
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
