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
        a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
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
/// `n = ceil(distance / resolution)` (`a` is assumed valid).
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
    let mut q = vec![0.0; space.dim()];
    (1..n).all(|i| {
        space.interpolate(a, b, i as f64 / n as f64, &mut q);
        checker.is_valid(&q)
    })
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
