//! RRT-Connect (Kuffner & LaValle 2000) with OMPL's semantics, and path shortcutting.

use std::time::{Duration, Instant};

use pgvl_world::SplitMix64;

use crate::space::{
    BatchValidityChecker, BoxSpace, SpanChecker, StateSpace, ValidityChecker, check_resolution, motion_valid,
    motion_valid_batched, motion_valid_certified_in, path_length,
};
use crate::{PlanError, Result};
use std::cell::RefCell;

/// Settings of [`rrt_connect`].
#[derive(Debug, Clone, PartialEq)]
pub struct RrtConnectConfig {
    /// The longest step a tree grows by; `None` gives OMPL's default, 0.2 × the space's
    /// maximum extent.
    pub range: Option<f64>,
    /// Motions are checked at states this far apart (OMPL's longest valid segment).
    pub resolution: f64,
    /// Give up after this much wall time (the clock is read every 16 samples and every 64 steps
    /// of a connection, so a run can go a little past it).
    pub max_time: Duration,
    /// Give up after this many iterations (samples); bounds a run independently of the clock.
    pub max_iterations: usize,
}

impl Default for RrtConnectConfig {
    fn default() -> Self {
        Self { range: None, resolution: 0.02, max_time: Duration::from_secs(5), max_iterations: 1_000_000 }
    }
}

/// What [`rrt_connect`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The states from start to goal (both included), each motion between them valid.
    pub path: Vec<Vec<f64>>,
    /// Samples drawn.
    pub iterations: usize,
    /// States in both trees together.
    pub tree_states: usize,
}

/// A tree of states stored flat (`dim` values per state) with parent links, and a copy by
/// coordinate (`columns[j][i]` = coordinate `j` of state `i`) for vectorised nearest-neighbour
/// scans.
struct Tree {
    dim: usize,
    states: Vec<f64>,
    columns: Vec<Vec<f64>>,
    parents: Vec<usize>,
    /// The checker's certificate of each state ([`MotionCheck::certificate_len`] values each).
    certificates: Vec<f64>,
    certificate_len: usize,
}

/// States a tree has room for before its vectors grow (most searches of the generated arm
/// problems stay below it).
const TREE_CAPACITY: usize = 64;

/// States whose distances the Euclidean scan computes together.
const SCAN_BLOCK: usize = 8;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Grow {
    Trapped,
    Advanced,
    Reached,
}

thread_local! {
    /// Trees of finished searches on this thread, whose vectors the next search reuses (most
    /// searches are short, and their allocations were a few percent of their time): at most two,
    /// of at most [`SPARE_STATES`] states' room each.
    static SPARE_TREES: RefCell<Vec<Tree>> = const { RefCell::new(Vec::new()) };
}

/// A tree with room for more states than this is not kept for reuse (so a thread keeps at most
/// a few hundred kilobytes after a long search).
const SPARE_STATES: usize = 2048;

/// The two trees of a search, handed back to [`SPARE_TREES`] when the search ends.
struct Trees([Tree; 2]);

impl Drop for Trees {
    fn drop(&mut self) {
        // (`try_with`: during the thread's teardown the trees are simply dropped.)
        let _ = SPARE_TREES.try_with(|s| {
            let Ok(mut s) = s.try_borrow_mut() else { return };
            for t in &mut self.0 {
                if s.len() < 2 && t.parents.capacity() <= SPARE_STATES {
                    s.push(std::mem::replace(t, Tree::empty()));
                }
            }
        });
    }
}

impl Tree {
    /// A tree of `root` alone, in the vectors of a spare tree when this thread has one.
    fn take(root: &[f64], certificate: &[f64]) -> Self {
        let spare = SPARE_TREES.try_with(|s| s.try_borrow_mut().ok()?.pop()).ok().flatten();
        let mut tree = spare.unwrap_or_else(Tree::empty);
        tree.reset(root, certificate);
        tree
    }

    /// A tree without states or room (a placeholder).
    fn empty() -> Self {
        Self {
            dim: 0,
            states: Vec::new(),
            columns: Vec::new(),
            parents: Vec::new(),
            certificates: Vec::new(),
            certificate_len: 0,
        }
    }

    /// Makes this the tree of `root` alone, keeping its vectors, with room for the states of a
    /// typical search so that they rarely grow.
    fn reset(&mut self, root: &[f64], certificate: &[f64]) {
        let refill = |v: &mut Vec<f64>, values: &[f64]| {
            v.clear();
            v.reserve(TREE_CAPACITY * values.len());
            v.extend_from_slice(values);
        };
        self.dim = root.len();
        refill(&mut self.states, root);
        self.columns.resize_with(root.len(), Vec::new);
        for (c, v) in self.columns.iter_mut().zip(root) {
            refill(c, std::slice::from_ref(v));
        }
        self.parents.clear();
        self.parents.reserve(TREE_CAPACITY);
        self.parents.push(usize::MAX);
        refill(&mut self.certificates, certificate);
        self.certificate_len = certificate.len();
    }
    #[inline(always)]
    fn push(&mut self, q: &[f64], parent: usize, certificate: &[f64]) {
        self.states.extend_from_slice(q);
        for (column, &v) in self.columns.iter_mut().zip(q) {
            column.push(v);
        }
        self.parents.push(parent);
        self.certificates.extend_from_slice(certificate);
    }
    #[inline]
    fn certificate(&self, i: usize) -> &[f64] {
        &self.certificates[i * self.certificate_len..(i + 1) * self.certificate_len]
    }
    #[inline]
    fn len(&self) -> usize {
        self.parents.len()
    }
    #[inline]
    fn state(&self, i: usize) -> &[f64] {
        &self.states[i * self.dim..(i + 1) * self.dim]
    }
    /// The state nearest `q` under the space's metric, and its distance (a linear scan over
    /// [`StateSpace::distance_sq`], one `distance` for the winner).
    #[inline(always)]
    fn nearest<S: StateSpace + ?Sized>(&self, space: &S, q: &[f64]) -> (usize, f64) {
        let n = self.len();
        let mut best = (0, f64::INFINITY);
        let mut start = 0;
        if space.is_euclidean() && n >= SCAN_BLOCK {
            // Whole blocks by coordinate, each lane keeping its first least distance; then the
            // least of the lanes, the first state among equals: what the scan below finds.
            let (mut least, mut at) = ([f64::INFINITY; SCAN_BLOCK], [0usize; SCAN_BLOCK]);
            while start + SCAN_BLOCK <= n {
                let mut d = [0.0; SCAN_BLOCK];
                for (column, &qj) in self.columns.iter().zip(q) {
                    let c: &[f64; SCAN_BLOCK] = column[start..start + SCAN_BLOCK].try_into().unwrap();
                    for k in 0..SCAN_BLOCK {
                        d[k] += (c[k] - qj) * (c[k] - qj);
                    }
                }
                for k in 0..SCAN_BLOCK {
                    if d[k] < least[k] {
                        (least[k], at[k]) = (d[k], start + k);
                    }
                }
                start += SCAN_BLOCK;
            }
            for k in 0..SCAN_BLOCK {
                if least[k] < best.1 || (least[k] == best.1 && at[k] < best.0) {
                    best = (at[k], least[k]);
                }
            }
        }
        for i in start..n {
            let d = space.distance_sq(self.state(i), q);
            if d < best.1 {
                best = (i, d);
            }
        }
        (best.0, space.distance(self.state(best.0), q))
    }
    /// States from the root to node `i`.
    fn branch(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        while i != usize::MAX {
            out.push(self.state(i).to_vec());
            i = self.parents[i];
        }
        out.reverse();
        out
    }
}

/// How the planner and the shortcutter check states and motions in a space of type `S`. Every
/// [`ValidityChecker`] is one, checking a motion one state at a time ([`motion_valid`]);
/// [`Batched`] checks them in batches ([`motion_valid_batched`]) and [`Certified`] by clearance
/// spans ([`motion_valid_certified`](crate::motion_valid_certified)). All three check the same
/// states and give the same answers for a checker whose batched answers and spans hold, so
/// [`rrt_connect`] and [`shortcut`] find the same path with each; only the time differs.
pub trait MotionCheck<S: ?Sized> {
    /// Whether state `q` is valid.
    fn state(&self, q: &[f64]) -> bool;
    /// Whether the straight motion from `a` to `b`, checked at states `resolution` apart, is
    /// valid.
    fn motion(&self, space: &S, a: &[f64], b: &[f64], resolution: f64) -> bool;
    /// Values of the certificate kept with each tree state; none by default.
    fn certificate_len(&self) -> usize {
        0
    }
    /// The certificate of a valid root state.
    fn root_certificate(&self, q: &[f64], out: &mut [f64]) {
        let _ = (q, out);
    }
    /// [`motion`](Self::motion) from a tree state with its certificate; writes `b`'s when valid.
    fn grow(
        &self,
        space: &S,
        a: (&[f64], &[f64]),
        b: &[f64],
        resolution: f64,
        b_certificate: &mut [f64],
    ) -> bool {
        let _ = b_certificate;
        self.motion(space, a.0, b, resolution)
    }
}

impl<S: StateSpace + ?Sized, V: ValidityChecker + ?Sized> MotionCheck<S> for V {
    fn state(&self, q: &[f64]) -> bool {
        self.is_valid(q)
    }
    fn motion(&self, space: &S, a: &[f64], b: &[f64], resolution: f64) -> bool {
        motion_valid(space, self, a, b, resolution)
    }
}

/// A [`BatchValidityChecker`]'s motions checked in batches ([`motion_valid_batched`]): with a
/// checker whose batched answers equal its one-by-one answers, the search, the random numbers
/// drawn and the path are those of the checker itself.
pub struct Batched<'a, V: ?Sized>(pub &'a V);

impl<S: StateSpace + ?Sized, V: BatchValidityChecker + ?Sized> MotionCheck<S> for Batched<'_, V> {
    fn state(&self, q: &[f64]) -> bool {
        self.0.is_valid(q)
    }
    fn motion(&self, space: &S, a: &[f64], b: &[f64], resolution: f64) -> bool {
        motion_valid_batched(space, self.0, a, b, resolution)
    }
}

/// A [`SpanChecker`]'s motions checked by
/// [`motion_valid_certified`](crate::motion_valid_certified) in a [`BoxSpace`]: the same answers
/// for every motion as [`motion_valid`] (for a checker whose spans hold), hence the same search
/// and path (unless a time limit cuts a search short, where the faster checker gets further).
/// Each tree state keeps its certificate ([`SpanChecker::certify`]), so a motion's start is not
/// tested again. On an x86-64 CPU with AVX2 the motion checks run a build of themselves for AVX2
/// (chosen at construction), with the same arithmetic and so the same path as the portable build
/// (which `with_portable_builds` forces, for the tests).
pub struct Certified<'a, V: ?Sized> {
    checker: &'a V,
    /// A reused stack for [`motion_valid_certified_in`].
    todo: RefCell<Vec<(usize, usize)>>,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    avx2: bool,
}

impl<'a, V: SpanChecker + ?Sized> Certified<'a, V> {
    /// `checker`'s motions by spans, in the AVX2 build where the CPU has AVX2
    /// ([`crate::cpu_has_avx2`]).
    pub fn new(checker: &'a V) -> Self {
        let avx2 = crate::cpu_has_avx2();
        Self { checker, todo: RefCell::new(Vec::with_capacity(32)), avx2 }
    }

    /// [`motion_valid_certified_in`] in the build chosen at construction. Not inlined, so that
    /// the motion check's portable copy exists once (here), however many call sites the planners
    /// have.
    #[inline(never)]
    fn check(
        &self,
        space: &BoxSpace,
        a: (&[f64], Option<&[f64]>),
        b: (&[f64], Option<&mut [f64]>),
        resolution: f64,
    ) -> bool {
        let todo = &mut self.todo.borrow_mut();
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU has AVX2, all that `check_avx2` needs.
            return unsafe { check_avx2(space, self.checker, a, b, resolution, todo) };
        }
        motion_valid_certified_in(space, self.checker, a, b, resolution, todo)
    }
}

/// [`motion_valid_certified_in`] (and the checker, which inlines into it) compiled for AVX2: four
/// lanes of `f64` per instruction and `roundsd` for `ceil`, but the same operations (no fused
/// multiply-add), so the same bits and the same answers as the portable copy in
/// [`Certified::check`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn check_avx2<V: SpanChecker + ?Sized>(
    space: &BoxSpace,
    checker: &V,
    a: (&[f64], Option<&[f64]>),
    b: (&[f64], Option<&mut [f64]>),
    resolution: f64,
    todo: &mut Vec<(usize, usize)>,
) -> bool {
    motion_valid_certified_in(space, checker, a, b, resolution, todo)
}

impl<V: SpanChecker + ?Sized> MotionCheck<BoxSpace> for Certified<'_, V> {
    fn state(&self, q: &[f64]) -> bool {
        self.checker.is_valid(q)
    }
    fn motion(&self, space: &BoxSpace, a: &[f64], b: &[f64], resolution: f64) -> bool {
        self.check(space, (a, None), (b, None), resolution)
    }
    fn certificate_len(&self) -> usize {
        self.checker.certificate_len()
    }
    fn root_certificate(&self, q: &[f64], out: &mut [f64]) {
        self.checker.certify(q, &vec![0.0; q.len()], out);
    }
    fn grow(
        &self,
        space: &BoxSpace,
        a: (&[f64], &[f64]),
        b: &[f64],
        resolution: f64,
        b_certificate: &mut [f64],
    ) -> bool {
        self.check(space, (a.0, Some(a.1)), (b, Some(b_certificate)), resolution)
    }
}

/// Plans a path from `start` to `goal` with RRT-Connect as OMPL runs it: the two trees take turns
/// growing by at most `range` towards a uniform sample (no goal bias), and after each successful
/// step the other tree tries to connect to the new state, step by step, until it reaches it or is
/// trapped. `checker` is any [`ValidityChecker`], or one wrapped to check motions in batches
/// ([`Batched`]) or by spans ([`Certified`]): the same path, in less time. Returns `Ok(None)`
/// when the time or iteration budget ran out. Fails on a start or goal of the wrong length or
/// invalid, a resolution that fails [`check_resolution`], or a range that is not a finite
/// number > 0.
pub fn rrt_connect<S: StateSpace + ?Sized, M: MotionCheck<S> + ?Sized>(
    space: &S,
    checker: &M,
    start: &[f64],
    goal: &[f64],
    cfg: &RrtConnectConfig,
    rng: &mut SplitMix64,
) -> Result<Option<Solution>> {
    let dim = space.dim();
    for (what, q) in [("start", start), ("goal", goal)] {
        if q.len() != dim {
            return Err(PlanError::Dimension { what, expected: dim, got: q.len() });
        }
        if !checker.state(q) {
            return Err(PlanError::InvalidState { what, state: q.to_vec() });
        }
    }
    check_resolution(space, "resolution", cfg.resolution)?;
    let range = cfg.range.unwrap_or_else(|| 0.2 * space.max_extent());
    if !(range.is_finite() && range > 0.0) {
        return Err(PlanError::InvalidConfig {
            field: "range",
            value: range.to_string(),
            expected: "a finite number > 0",
        });
    }
    let t0 = Instant::now();
    let mut certificate = vec![0.0; checker.certificate_len()];
    checker.root_certificate(start, &mut certificate);
    let start_tree = Tree::take(start, &certificate);
    checker.root_certificate(goal, &mut certificate);
    let mut both = Trees([start_tree, Tree::take(goal, &certificate)]);
    let trees = &mut both.0;
    let mut sample = vec![0.0; dim];
    let mut step = vec![0.0; dim];
    let grower = Grower { space, checker, range, resolution: cfg.resolution };
    let mut from_start = true;
    for iteration in 1..=cfg.max_iterations {
        // The clock is read every 16 samples (a few microseconds apart).
        if iteration % 16 == 1 && t0.elapsed() > cfg.max_time {
            break;
        }
        space.sample(rng, &mut sample);
        let [t_start, t_goal] = &mut *trees;
        let (ta, tb) = if from_start { (t_start, t_goal) } else { (t_goal, t_start) };
        if grower.grow(ta, &sample, &mut step, &mut certificate) != Grow::Trapped {
            let added = ta.len() - 1;
            let target = ta.state(added);
            let mut g = grower.grow(tb, target, &mut step, &mut certificate);
            // A connection takes up to distance / range steps: the clock is read every 64.
            let mut steps = 0u32;
            while g == Grow::Advanced {
                steps = steps.wrapping_add(1);
                if steps.is_multiple_of(64) && t0.elapsed() > cfg.max_time {
                    return Ok(None);
                }
                g = grower.grow(tb, target, &mut step, &mut certificate);
            }
            if g == Grow::Reached {
                let (i_start, i_goal) =
                    if from_start { (added, tb.len() - 1) } else { (tb.len() - 1, added) };
                let mut path = trees[0].branch(i_start);
                let mut to_goal = trees[1].branch(i_goal);
                to_goal.pop(); // the meeting state, already the end of `path`
                to_goal.reverse();
                path.extend(to_goal);
                let tree_states = trees[0].len() + trees[1].len();
                return Ok(Some(Solution { path, iterations: iteration, tree_states }));
            }
        }
        from_start = !from_start;
    }
    Ok(None)
}

/// What a tree grows by: the space, the motion checks, the step and the resolution.
struct Grower<'a, S: ?Sized, M: ?Sized> {
    space: &'a S,
    checker: &'a M,
    range: f64,
    resolution: f64,
}

impl<S: StateSpace + ?Sized, M: MotionCheck<S> + ?Sized> Grower<'_, S, M> {
    /// Grows `tree` from its nearest state towards `target` by at most the range; `step` and
    /// `certificate` are scratch.
    #[inline]
    fn grow(&self, tree: &mut Tree, target: &[f64], step: &mut [f64], certificate: &mut [f64]) -> Grow {
        let (near, d) = tree.nearest(self.space, target);
        let reached = d <= self.range;
        if reached {
            step.copy_from_slice(target);
        } else {
            self.space.interpolate(tree.state(near), target, self.range / d, step);
        }
        let from = (tree.state(near), tree.certificate(near));
        if !self.checker.grow(self.space, from, step, self.resolution, certificate) {
            return Grow::Trapped;
        }
        tree.push(step, near, certificate);
        if reached { Grow::Reached } else { Grow::Advanced }
    }
}

/// Drops the vertices of a valid `path` that straight motions can skip, in place, keeping it
/// valid: from each kept vertex the next one kept is the farthest along the path that a valid
/// motion reaches from it (tried from the end back), as a greedy pass of OMPL's
/// `reduceVertices`. Deterministic: no random numbers. Returns the new length. `checker` as for
/// [`rrt_connect`]; a `resolution` that fails [`check_resolution`] leaves the path as it is.
pub fn reduce_vertices<S: StateSpace + ?Sized, M: MotionCheck<S> + ?Sized>(
    space: &S,
    checker: &M,
    path: &mut Vec<Vec<f64>>,
    resolution: f64,
) -> f64 {
    if path.len() < 3 || check_resolution(space, "resolution", resolution).is_err() {
        return path_length(space, path);
    }
    let mut kept = vec![path[0].clone()];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 && !checker.motion(space, &path[i], &path[j], resolution) {
            j -= 1;
        }
        kept.push(path[j].clone());
        i = j;
    }
    *path = kept;
    path_length(space, path)
}

/// Shortens a valid `path` in place and keeps it valid, as OMPL's `PathSimplifier` does in
/// spirit: random shortcuts between two points anywhere on the path (on its segments, not only
/// at its vertices), kept when the straight motion between them is valid and shorter, until
/// `max_failures` attempts in a row gain nothing; then vertices whose neighbours see each other
/// are dropped. `checker` as for [`rrt_connect`] (the same result with each). Returns the new
/// length. A `resolution` that fails [`check_resolution`] leaves the path as it is (its motions
/// could not be checked in bounded time).
pub fn shortcut<S: StateSpace + ?Sized, M: MotionCheck<S> + ?Sized>(
    space: &S,
    checker: &M,
    path: &mut Vec<Vec<f64>>,
    resolution: f64,
    max_failures: usize,
    rng: &mut SplitMix64,
) -> f64 {
    shortcut_until(space, checker, path, resolution, max_failures, rng, None)
}

/// Whether `deadline` has passed, reading the clock on every eighth `tick` only.
#[inline]
fn past(deadline: Option<Instant>, tick: usize) -> bool {
    tick.is_multiple_of(8) && deadline.is_some_and(|d| Instant::now() >= d)
}

/// [`shortcut`] that also stops at `deadline` (the clock is read every 8 attempts), the path
/// still valid; without a deadline the same result.
pub(crate) fn shortcut_until<S: StateSpace + ?Sized, M: MotionCheck<S> + ?Sized>(
    space: &S,
    checker: &M,
    path: &mut Vec<Vec<f64>>,
    resolution: f64,
    max_failures: usize,
    rng: &mut SplitMix64,
    deadline: Option<Instant>,
) -> f64 {
    if check_resolution(space, "resolution", resolution).is_err() {
        return path_length(space, path);
    }
    let dim = space.dim();
    let mut failures = 0;
    let (mut p, mut q) = (vec![0.0; dim], vec![0.0; dim]);
    let mut attempts = 0usize;
    while failures < max_failures && path.len() >= 3 {
        attempts += 1;
        if past(deadline, attempts) {
            // Out of time: the path is valid as it stands.
            return path_length(space, path);
        }
        // Two points on the path: segment index and fraction along it.
        let segs = path.len() - 1;
        let mut s1 = rng.below(segs as u64) as usize;
        let mut s2 = rng.below(segs as u64) as usize;
        if s1 == s2 {
            failures += 1;
            continue;
        }
        if s1 > s2 {
            std::mem::swap(&mut s1, &mut s2);
        }
        let (t1, t2) = (rng.uniform(), rng.uniform());
        space.interpolate(&path[s1], &path[s1 + 1], t1, &mut p);
        space.interpolate(&path[s2], &path[s2 + 1], t2, &mut q);
        // The length this replaces: p → path[s1 + 1] → ... → path[s2] → q.
        let old = space.distance(&p, &path[s1 + 1])
            + path_length(space, &path[s1 + 1..=s2])
            + space.distance(&path[s2], &q);
        let new = space.distance(&p, &q);
        // The pieces kept from the old segments are rechecked too: they are checked at other
        // intermediate states than the whole segments were.
        if new + 1e-12 < old
            && checker.motion(space, &p, &q, resolution)
            && checker.motion(space, &path[s1], &p, resolution)
            && checker.motion(space, &q, &path[s2 + 1], resolution)
        {
            let tail = path.split_off(s2 + 1);
            path.truncate(s1 + 1);
            path.push(p.clone());
            path.push(q.clone());
            path.extend(tail);
            // Drop repeated states; a cut point that landed on the goal is replaced by the
            // goal itself, so the path still ends exactly there.
            let goal = path.last().cloned();
            path.dedup_by(|a, b| space.distance(a, b) < 1e-12);
            if let (Some(end), Some(goal)) = (path.last_mut(), goal) {
                *end = goal;
            }
            failures = 0;
        } else {
            failures += 1;
        }
    }
    // Drop vertices that their neighbours can bypass.
    let mut i = 1;
    while i + 1 < path.len() {
        attempts += 1;
        if past(deadline, attempts) {
            break;
        }
        if checker.motion(space, &path[i - 1], &path[i + 1], resolution) {
            path.remove(i);
        } else {
            i += 1;
        }
    }
    path_length(space, path)
}
