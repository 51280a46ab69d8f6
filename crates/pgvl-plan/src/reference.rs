//! A reference for path quality: the shortest path that a large, planner-independent effort
//! finds in a low-dimensional box. It is an **upper bound** of the true optimum (any valid path
//! is), so a ratio `length / reference` understates how far a path is from optimal; how tight it
//! is depends on the lattice spacing and the shortcutting budget.
//!
//! [`reference_path`] takes the shortest of:
//! - a lattice search: Dijkstra over the joint-space grid of spacing about `spacing` (every axis
//!   of the box cut into equal steps, all `3^d - 1` neighbours, each edge a motion checked at
//!   `resolution`), with start and goal joined to the grid points within two steps; the path
//!   found is then shortcut (with several seeds) — the lattice sees every homotopy class that is
//!   wider than its spacing, which random trees may miss;
//! - `seeds` runs of RRT-Connect, each shortcut;
//!
//! every shortcut with `patience` attempts in a row without gain, then its vertices dropped
//! where their neighbours see each other.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Instant;

use pgvl_world::{SplitMix64, derive_seed};

use crate::lattice::{
    Lattice, MAX_LATTICE_DOF, MAX_LATTICE_POINTS, Ordered, lattice_offsets, lattice_points,
};
use crate::space::{BoxSpace, SpanChecker, StateSpace, motion_valid_certified, path_length};
use crate::{Certified, RrtConnectConfig, rrt_connect, shortcut};

/// Settings of [`reference_path`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceConfig {
    /// Motions are checked at states this far apart (as the planner's).
    pub resolution: f64,
    /// The lattice spacing aimed at (each axis gets the whole number of equal steps closest to
    /// it); `None` skips the lattice.
    pub spacing: Option<f64>,
    /// RRT-Connect runs (seeds `0..seeds`), each shortcut; the lattice path is also shortcut from
    /// this many seeds (at least one).
    pub seeds: usize,
    /// Shortcut attempts in a row without gain before a shortcut run stops.
    pub patience: usize,
    /// The RRT-Connect settings (its resolution is replaced by `resolution`).
    pub rrt: RrtConnectConfig,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            resolution: 0.02,
            spacing: Some(0.1),
            seeds: 8,
            patience: 2000,
            rrt: RrtConnectConfig::default(),
        }
    }
}

/// The shortest valid path from `start` to `goal` that the searches of the module description
/// find, or `None` when none finds one. `start` and `goal` must be valid states of `space`.
pub fn reference_path<V: SpanChecker + ?Sized>(
    space: &BoxSpace,
    checker: &V,
    start: &[f64],
    goal: &[f64],
    cfg: &ReferenceConfig,
) -> Option<Vec<Vec<f64>>> {
    let mut best: Option<(f64, Vec<Vec<f64>>)> = None;
    let mut keep = |path: Vec<Vec<f64>>| {
        let len = path_length(space, &path);
        if best.as_ref().is_none_or(|(b, _)| len < *b) {
            best = Some((len, path));
        }
    };
    let rrt = RrtConnectConfig { resolution: cfg.resolution, ..cfg.rrt.clone() };
    for seed in 0..cfg.seeds as u64 {
        let mut rng = SplitMix64::new(derive_seed(seed, 17));
        if let Ok(Some(s)) = rrt_connect(space, &Certified::new(checker), start, goal, &rrt, &mut rng) {
            let mut path = s.path;
            shortcut(space, &Certified::new(checker), &mut path, cfg.resolution, cfg.patience, &mut rng);
            keep(path);
        }
    }
    if let Some(spacing) = cfg.spacing
        && let Some(lattice) = lattice_path(space, checker, start, goal, spacing, cfg.resolution)
    {
        for seed in 0..cfg.seeds.max(1) as u64 {
            let mut path = lattice.clone();
            let mut rng = SplitMix64::new(derive_seed(seed, 23));
            shortcut(space, &Certified::new(checker), &mut path, cfg.resolution, cfg.patience, &mut rng);
            keep(path);
        }
    }
    best.map(|(_, p)| p)
}

/// Dijkstra over the lattice of about `spacing` in `space`, start and goal joined to the grid
/// points within two steps of them; the path found (start and goal included), or `None`. Also
/// `None` for a space of more than [`MAX_LATTICE_DOF`] dimensions, a spacing that gives more
/// than [`MAX_LATTICE_POINTS`] points, or a resolution that fails
/// [`check_resolution`](crate::check_resolution).
pub fn lattice_path<V: SpanChecker + ?Sized>(
    space: &BoxSpace,
    checker: &V,
    start: &[f64],
    goal: &[f64],
    spacing: f64,
    resolution: f64,
) -> Option<Vec<Vec<f64>>> {
    lattice_path_until(space, checker, start, goal, spacing, resolution, None)
}

/// [`lattice_path`] that gives up (`None`) at `deadline`.
pub(crate) fn lattice_path_until<V: SpanChecker + ?Sized>(
    space: &BoxSpace,
    checker: &V,
    start: &[f64],
    goal: &[f64],
    spacing: f64,
    resolution: f64,
    deadline: Option<Instant>,
) -> Option<Vec<Vec<f64>>> {
    let dim = space.dim();
    let points = lattice_points(space.lo.iter().copied().zip(space.hi.iter().copied()), spacing);
    if dim > MAX_LATTICE_DOF
        || !(spacing.is_finite() && spacing > 0.0 && points <= MAX_LATTICE_POINTS as f64)
        || crate::check_resolution(space, "resolution", resolution).is_err()
        || start.len() != dim
        || goal.len() != dim
    {
        return None;
    }
    let lattice = Lattice::new(space, spacing);
    let total = lattice.total();
    let point = |index: usize, out: &mut [f64]| lattice.point(index, out);
    let offsets = |reach: i64| lattice_offsets(dim, reach);
    // Grid points within two steps of the nearest grid point to `q`.
    let zero = vec![0; dim];
    let near = |q: &[f64]| -> Vec<usize> {
        let c = lattice.nearest(q);
        let mut out: Vec<usize> = lattice.flat_offset(&c, &zero).into_iter().collect();
        out.extend(offsets(2).iter().filter_map(|o| lattice.flat_offset(&c, o)));
        out
    };
    // Node `total` is the start, `total + 1` the goal.
    let (s_node, g_node) = (total, total + 1);
    let mut valid = vec![0u8; total]; // 0 unknown, 1 valid, 2 invalid
    let mut state_valid = |i: usize, q: &[f64]| -> bool {
        if valid[i] == 0 {
            valid[i] = if checker.is_valid(q) { 1 } else { 2 };
        }
        valid[i] == 1
    };
    let goal_links: Vec<usize> = near(goal);
    let mut dist = vec![f64::INFINITY; total + 2];
    let mut parent = vec![usize::MAX; total + 2];
    let mut done = vec![false; total + 2];
    let mut heap = BinaryHeap::new();
    dist[s_node] = 0.0;
    heap.push(Reverse((Ordered(0.0), s_node)));
    let neighbours = offsets(1);
    let (mut p, mut q) = (vec![0.0; dim], vec![0.0; dim]);
    let state = |node: usize, out: &mut Vec<f64>| {
        if node == s_node {
            out.copy_from_slice(start);
        } else if node == g_node {
            out.copy_from_slice(goal);
        } else {
            point(node, out);
        }
    };
    while let Some(Reverse((Ordered(d), u))) = heap.pop() {
        if done[u] {
            continue;
        }
        if deadline.is_some_and(|t| Instant::now() >= t) {
            return None;
        }
        done[u] = true;
        if u == g_node {
            break;
        }
        state(u, &mut p);
        let mut next: Vec<usize> = if u == s_node {
            near(start)
        } else {
            let mut c = vec![0; dim];
            lattice.coords(u, &mut c);
            neighbours.iter().filter_map(|o| lattice.flat_offset(&c, o)).collect()
        };
        if u != s_node && goal_links.contains(&u) {
            next.push(g_node);
        }
        for v in next {
            if done[v] {
                continue;
            }
            state(v, &mut q);
            let nd = d + space.distance(&p, &q);
            if nd >= dist[v] {
                continue;
            }
            if v < total && !state_valid(v, &q) {
                continue;
            }
            if !motion_valid_certified(space, checker, &p, &q, resolution) {
                continue;
            }
            dist[v] = nd;
            parent[v] = u;
            heap.push(Reverse((Ordered(nd), v)));
        }
    }
    if !done[g_node] {
        return None;
    }
    let mut path = Vec::new();
    let mut node = g_node;
    while node != usize::MAX {
        let mut s = vec![0.0; dim];
        state(node, &mut s);
        path.push(s);
        node = parent[node];
    }
    path.reverse();
    Some(path)
}

#[cfg(test)]
mod tests {
    use pgvl_world::PlanarArm;

    use super::*;
    use crate::arm::{ArmBatchChecker, ProblemSetConfig, random_problems, solve};
    use crate::space::path_valid;

    #[test]
    fn the_reference_is_valid_and_no_longer_than_a_planned_path() {
        let arm = PlanarArm::three_link();
        let set =
            random_problems(&arm, &ProblemSetConfig { count: 3, seed: 5, ..ProblemSetConfig::default() })
                .unwrap();
        let space = BoxSpace::new(&arm.joint_limits);
        let cfg =
            ReferenceConfig { spacing: Some(0.3), seeds: 2, patience: 300, ..ReferenceConfig::default() };
        for p in &set.problems {
            let checker = ArmBatchChecker::new(&arm, &p.circles().unwrap()).unwrap();
            let best = reference_path(&space, &checker, &p.start, &p.goal, &cfg).unwrap();
            assert_eq!((best.first(), best.last()), (Some(&p.start), Some(&p.goal)));
            assert!(path_valid(&space, &checker, &best, cfg.resolution), "problem {}", p.id);
            let len = path_length(&space, &best);
            assert!(len >= space.distance(&p.start, &p.goal) - 1e-9);
            let raw = solve(&arm, p, &RrtConnectConfig::default(), false, p.id);
            assert!(len <= raw.path_length.unwrap() + 1e-9, "problem {}: {len} vs {raw:?}", p.id);
            // The lattice alone finds a valid path too, from start to goal.
            let lattice = lattice_path(&space, &checker, &p.start, &p.goal, 0.3, cfg.resolution).unwrap();
            assert!(path_valid(&space, &checker, &lattice, cfg.resolution), "problem {}", p.id);
            assert_eq!((lattice.first(), lattice.last()), (Some(&p.start), Some(&p.goal)));
        }
    }
}
