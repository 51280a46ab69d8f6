//! The joint-space lattice that the reference search (`reference.rs`) and the cost-to-go field
//! (`cost_to_go.rs`) both search: every axis of a box cut into the whole number of equal steps
//! closest to a spacing, points indexed flat with the first axis fastest, their offsets, and the
//! limits on its size.

use crate::space::BoxSpace;

/// The lattice of [`solve_shortest`](crate::arm::solve_shortest) is searched for arms of at
/// most this many joints: each point has `3^joints - 1` neighbours, and start and goal join
/// `5^joints - 1` points.
pub const MAX_LATTICE_DOF: usize = 6;

/// At most this many lattice points in [`solve_shortest`](crate::arm::solve_shortest) (a
/// spacing of 0.05 rad on the default arm's joint box is 2.6 million).
pub const MAX_LATTICE_POINTS: usize = 4_000_000;

/// How many points the lattice of about `spacing` has in a box of `[lo, hi]` axes (as a float,
/// so that a fine spacing cannot overflow): each axis gets the whole number of equal steps
/// closest to `(hi - lo) / spacing`, at least one.
pub(crate) fn lattice_points(bounds: impl Iterator<Item = (f64, f64)>, spacing: f64) -> f64 {
    bounds.map(|(lo, hi)| ((hi - lo) / spacing).round().max(1.0) + 1.0).product()
}

/// The offsets within `reach` steps on each of `dim` axes, except zero, the first axis fastest.
pub(crate) fn lattice_offsets(dim: usize, reach: i64) -> Vec<Vec<i64>> {
    let width = (2 * reach + 1) as usize;
    (0..width.pow(dim as u32))
        .map(|mut k| {
            (0..dim)
                .map(|_| {
                    let o = (k % width) as i64 - reach;
                    k /= width;
                    o
                })
                .collect::<Vec<i64>>()
        })
        .filter(|o| o.iter().any(|&v| v != 0))
        .collect()
}

/// A total order on the non-NaN distances of a search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Ordered(pub(crate) f64);

impl Eq for Ordered {}

impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// The lattice of about `spacing` in a box: its points by flat index, first axis fastest.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Lattice {
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Steps per axis (points per axis minus one).
    steps: Vec<usize>,
    /// Points per axis.
    pub(crate) sizes: Vec<usize>,
}

impl Lattice {
    /// The lattice of about `spacing` in `space` (the caller checks its size first).
    pub(crate) fn new(space: &BoxSpace, spacing: f64) -> Self {
        let steps: Vec<usize> = space
            .lo
            .iter()
            .zip(&space.hi)
            .map(|(lo, hi)| (((hi - lo) / spacing).round() as usize).max(1))
            .collect();
        let sizes = steps.iter().map(|s| s + 1).collect();
        Self { lo: space.lo.clone(), hi: space.hi.clone(), steps, sizes }
    }

    /// The number of points.
    pub(crate) fn total(&self) -> usize {
        self.sizes.iter().product()
    }

    /// The state of point `index`.
    pub(crate) fn point(&self, mut index: usize, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            let k = index % self.sizes[i];
            index /= self.sizes[i];
            *o = self.lo[i] + (self.hi[i] - self.lo[i]) * k as f64 / self.steps[i] as f64;
        }
    }

    /// The integer coordinates of point `index`.
    pub(crate) fn coords(&self, mut index: usize, out: &mut [i64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = (index % self.sizes[i]) as i64;
            index /= self.sizes[i];
        }
    }

    /// The index of the point at coordinates `c + o`, `None` outside the lattice.
    pub(crate) fn flat_offset(&self, c: &[i64], o: &[i64]) -> Option<usize> {
        let mut index = 0;
        for i in (0..c.len()).rev() {
            let k = c[i] + o[i];
            if k < 0 || k >= self.sizes[i] as i64 {
                return None;
            }
            index = index * self.sizes[i] + k as usize;
        }
        Some(index)
    }

    /// The coordinates of the point nearest to `q` (outside the lattice where `q` is outside
    /// the box).
    pub(crate) fn nearest(&self, q: &[f64]) -> Vec<i64> {
        (0..q.len())
            .map(|i| ((q[i] - self.lo[i]) / (self.hi[i] - self.lo[i]) * self.steps[i] as f64).round() as i64)
            .collect()
    }
}
