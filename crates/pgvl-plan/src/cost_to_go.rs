//! A cost-to-go over a joint-space lattice, and the descent on it that answers from any state.
//!
//! [`CostToGo::new`] runs Dijkstra *from the goal* over the lattice of about `spacing` in a box
//! (every axis cut into equal steps, all `3^d - 1` neighbours, each edge a motion checked at
//! `resolution`), the goal joined to the lattice points within two steps of it. An edge costs
//! its length, times `1 + penalty` where it leaves the `room` checker's valid set (the obstacles
//! inflated by a wider margin, the motion checked at `resolution`): paths keep room to spare
//! where the detour is cheap. [`CostToGo::target`] then answers from any state `q`: of the goal
//! and the lattice points within two steps of `q`, the one that minimises `cost(q → p) +
//! cost-to-go(p)` among those `q` sees by a valid motion, `cost(q → p)` charged as an edge.
//! Heading for it in straight steps and asking again from where a step lands is a descent that
//! ends at the goal (each step lowers that minimum by at least the step's length, since the rest
//! of a motion that keeps the room keeps it too), and its answer depends on the state alone: the
//! same `q` gets the same target whenever it is asked, which a planner's path (the waypoint it
//! heads for is part of the plan) does not give.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::lattice::{
    Lattice, MAX_LATTICE_DOF, MAX_LATTICE_POINTS, Ordered, lattice_offsets, lattice_points,
};
use crate::space::{BoxSpace, SpanChecker, StateSpace, motion_valid_certified};
use crate::{PlanError, Result};

/// Settings of [`CostToGo::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostToGoConfig {
    /// The lattice spacing aimed at, in radians (each axis gets the whole number of equal steps
    /// closest to it).
    pub spacing: f64,
    /// Motions (lattice edges, and the descent's motion from a state) are checked at states
    /// this far apart.
    pub resolution: f64,
    /// Extra cost, as a multiple of its length, of a motion that leaves the room checker's
    /// valid set (0: none).
    pub penalty: f64,
}

impl CostToGoConfig {
    /// Checks the settings for `space`: a box of at most [`MAX_LATTICE_DOF`] axes, a spacing
    /// that gives at most [`MAX_LATTICE_POINTS`] points, a resolution that
    /// [`check_resolution`](crate::check_resolution) accepts, a finite penalty `>= 0`.
    pub fn validate(&self, space: &BoxSpace) -> Result<()> {
        let (dim, spacing) = (space.dim(), self.spacing);
        if dim > MAX_LATTICE_DOF {
            return Err(PlanError::InvalidConfig {
                field: "spacing",
                value: format!("{spacing} for {dim} joints"),
                expected: "a lattice over at most 6 joints",
            });
        }
        let points = lattice_points(space.lo.iter().copied().zip(space.hi.iter().copied()), spacing);
        if !(spacing.is_finite() && spacing > 0.0 && points <= MAX_LATTICE_POINTS as f64) {
            return Err(PlanError::InvalidConfig {
                field: "spacing",
                value: spacing.to_string(),
                expected: "a spacing in radians > 0 that gives at most 4,000,000 lattice points",
            });
        }
        if !(self.penalty.is_finite() && self.penalty >= 0.0) {
            return Err(PlanError::InvalidConfig {
                field: "penalty",
                value: self.penalty.to_string(),
                expected: "a finite number >= 0",
            });
        }
        crate::check_resolution(space, "resolution", self.resolution)
    }
}

/// Lattice points within this many steps of a state on every axis join it (the goal in
/// [`CostToGo::new`], any state in [`CostToGo::target`]).
const REACH: i64 = 2;

/// A lattice point within this many spacings of a state is the state's own point, never its
/// target.
const SAME_POINT: f64 = 1e-3;

/// The cost-to-go from every lattice point to one goal; see the module description.
#[derive(Clone, PartialEq)]
pub struct CostToGo {
    lattice: Lattice,
    goal: Vec<f64>,
    cfg: CostToGoConfig,
    /// The cost-to-go of each point (`f32::INFINITY` where the goal cannot be reached or the
    /// point is invalid), flat with the first axis fastest.
    cost: Vec<f32>,
    /// Whether each point lies in the room checker's valid set.
    roomy: Vec<bool>,
    /// Whether the goal does.
    goal_roomy: bool,
    /// The offsets of the points within [`REACH`] steps (made once: [`Self::target`] asks for
    /// them at every step of a descent).
    near_offsets: Vec<Vec<i64>>,
}

impl std::fmt::Debug for CostToGo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let reached = self.cost.iter().filter(|c| c.is_finite()).count();
        f.debug_struct("CostToGo")
            .field("goal", &self.goal)
            .field("sizes", &self.lattice.sizes)
            .field("reached", &reached)
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

impl CostToGo {
    /// The cost-to-go to `goal` over the lattice of `cfg.spacing` in `space`, motions checked by
    /// `checker` at `cfg.resolution` and penalised outside `room` (see the module description).
    /// Errors: a space of more than [`MAX_LATTICE_DOF`] axes, a spacing that gives more than
    /// [`MAX_LATTICE_POINTS`] points, a bad resolution or penalty, a goal of the wrong length or
    /// outside the box; an invalid goal is not an error (every cost is then infinite).
    pub fn new<V: SpanChecker + ?Sized, R: SpanChecker + ?Sized>(
        space: &BoxSpace,
        checker: &V,
        room: &R,
        goal: &[f64],
        cfg: &CostToGoConfig,
    ) -> Result<Self> {
        cfg.validate(space)?;
        let dim = space.dim();
        let spacing = cfg.spacing;
        if !inside(space, goal) {
            return Err(PlanError::InvalidConfig {
                field: "goal",
                value: format!("{goal:?}"),
                expected: "a state inside the joint box",
            });
        }
        let lattice = Lattice::new(space, spacing);
        let total = lattice.total();
        let mut field = Self {
            lattice,
            goal: goal.to_vec(),
            goal_roomy: room.is_valid(goal),
            cfg: *cfg,
            cost: vec![f32::INFINITY; total],
            roomy: vec![false; total],
            near_offsets: lattice_offsets(dim, REACH),
        };
        let mut valid = vec![false; total];
        let mut p = vec![0.0; dim];
        for (i, v) in valid.iter_mut().enumerate() {
            field.point(i, &mut p);
            *v = checker.is_valid(&p);
            field.roomy[i] = *v && room.is_valid(&p);
        }
        // Dijkstra in f64; the costs are kept as f32 (the descent's sums are rounded the same
        // way wherever it runs).
        let mut dist = vec![f64::INFINITY; total];
        let mut done = vec![false; total];
        let mut heap = BinaryHeap::new();
        if checker.is_valid(goal) {
            for n in field.near(goal) {
                if !valid[n] {
                    continue;
                }
                field.point(n, &mut p);
                if motion_valid_certified(space, checker, &p, goal, cfg.resolution) {
                    let d = field.motion_cost(space, room, (&p, field.roomy[n]), (goal, field.goal_roomy));
                    if d < dist[n] {
                        dist[n] = d;
                        heap.push(Reverse((Ordered(d), n)));
                    }
                }
            }
        }
        let offsets = lattice_offsets(dim, 1);
        let mut q = vec![0.0; dim];
        let mut c = vec![0i64; dim];
        while let Some(Reverse((Ordered(d), u))) = heap.pop() {
            if done[u] {
                continue;
            }
            done[u] = true;
            field.point(u, &mut p);
            field.coords(u, &mut c);
            for o in &offsets {
                let Some(v) = field.flat_offset(&c, o) else { continue };
                if done[v] || !valid[v] {
                    continue;
                }
                field.point(v, &mut q);
                // The distance is a lower bound of the cost: no check where it cannot improve.
                if d + space.distance(&p, &q) >= dist[v]
                    || !motion_valid_certified(space, checker, &q, &p, cfg.resolution)
                {
                    continue;
                }
                let nd = d + field.motion_cost(space, room, (&q, field.roomy[v]), (&p, field.roomy[u]));
                if nd < dist[v] {
                    dist[v] = nd;
                    heap.push(Reverse((Ordered(nd), v)));
                }
            }
        }
        for (c, d) in field.cost.iter_mut().zip(&dist) {
            *c = *d as f32;
        }
        Ok(field)
    }

    /// The goal the costs lead to.
    pub fn goal(&self) -> &[f64] {
        &self.goal
    }

    /// How many lattice points can reach the goal.
    pub fn reached(&self) -> usize {
        self.cost.iter().filter(|c| c.is_finite()).count()
    }

    /// Where to head from `q` and the cost-to-go from `q` through it: the goal or a lattice point
    /// `p` within two steps of `q`, the one of least `cost(q → p) + cost-to-go(p)` that `q` sees
    /// by a valid motion (ties to the goal, then the lowest index), `cost(q → p)` charged as an
    /// edge of the lattice is. `None` when `q` is invalid or outside the box, or no such point
    /// can reach the goal. `checker` and `room` must be those the field was built with.
    pub fn target<V: SpanChecker + ?Sized, R: SpanChecker + ?Sized>(
        &self,
        space: &BoxSpace,
        checker: &V,
        room: &R,
        q: &[f64],
    ) -> Option<(Vec<f64>, f64)> {
        if !inside(space, q) || !checker.is_valid(q) {
            return None;
        }
        let q_roomy = room.is_valid(q);
        let mut p = vec![0.0; q.len()];
        // Candidates by their least possible sum (the distance for `cost(q → p)`); rank 0 is
        // the goal, `n + 1` lattice point `n`. A point the state sits on (up to the rounding of
        // f32 states) is passed over: heading for it would be a step of nothing, and its
        // successors are candidates too.
        let mut candidates: Vec<(f64, usize)> = vec![(space.distance(q, &self.goal), 0)];
        let here = SAME_POINT * self.cfg.spacing;
        for n in self.near(q) {
            let c = self.cost[n];
            if c.is_finite() {
                self.point(n, &mut p);
                let d = space.distance(q, &p);
                if d > here {
                    candidates.push((d + f64::from(c), n + 1));
                }
            }
        }
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut best: Option<(f64, usize)> = None;
        for (bound, rank) in candidates {
            if best.is_some_and(|(b, _)| bound > b) {
                break;
            }
            let (to, to_roomy, rest) = if rank == 0 {
                if !checker.is_valid(&self.goal) {
                    continue;
                }
                (&self.goal[..], self.goal_roomy, 0.0)
            } else {
                self.point(rank - 1, &mut p);
                (&p[..], self.roomy[rank - 1], f64::from(self.cost[rank - 1]))
            };
            if !motion_valid_certified(space, checker, q, to, self.cfg.resolution) {
                continue;
            }
            let total = self.motion_cost(space, room, (q, q_roomy), (to, to_roomy)) + rest;
            if best.is_none_or(|b| (total, rank) < b) {
                best = Some((total, rank));
            }
        }
        let (total, rank) = best?;
        if rank == 0 {
            return Some((self.goal.clone(), total));
        }
        self.point(rank - 1, &mut p);
        Some((p, total))
    }

    /// The cost of the valid motion `a → b`: its length, times `1 + penalty` unless it keeps to
    /// `room`'s valid set (each end's membership given).
    fn motion_cost<R: SpanChecker + ?Sized>(
        &self,
        space: &BoxSpace,
        room: &R,
        (a, a_roomy): (&[f64], bool),
        (b, b_roomy): (&[f64], bool),
    ) -> f64 {
        let d = space.distance(a, b);
        let roomy = self.cfg.penalty == 0.0
            || (a_roomy && b_roomy && motion_valid_certified(space, room, a, b, self.cfg.resolution));
        if roomy { d } else { d * (1.0 + self.cfg.penalty) }
    }

    fn point(&self, index: usize, out: &mut [f64]) {
        self.lattice.point(index, out);
    }

    fn coords(&self, index: usize, out: &mut [i64]) {
        self.lattice.coords(index, out);
    }

    /// The index of the point at `c + o`, `None` outside the lattice.
    fn flat_offset(&self, c: &[i64], o: &[i64]) -> Option<usize> {
        self.lattice.flat_offset(c, o)
    }

    /// The lattice points within [`REACH`] steps of the point nearest to `q`, in index order.
    fn near(&self, q: &[f64]) -> Vec<usize> {
        let c = self.lattice.nearest(q);
        let zero = vec![0; q.len()];
        let mut out: Vec<usize> = self.flat_offset(&c, &zero).into_iter().collect();
        out.extend(self.near_offsets.iter().filter_map(|o| self.flat_offset(&c, o)));
        out.sort_unstable();
        out
    }
}

/// Whether `q` has the box's dimension and lies inside it.
fn inside(space: &BoxSpace, q: &[f64]) -> bool {
    q.len() == space.dim()
        && q.iter().zip(space.lo.iter().zip(&space.hi)).all(|(v, (lo, hi))| v >= lo && v <= hi)
}

#[cfg(test)]
mod tests {
    use pgvl_world::{PlanarArm, SplitMix64};

    use super::*;
    use crate::StraightLinePlanner;
    use crate::arm::{ArmBatchChecker, ProblemSetConfig, random_problems};
    use crate::space::ValidityChecker;

    const CFG: CostToGoConfig = CostToGoConfig { spacing: 0.25, resolution: 0.02, penalty: 0.0 };

    /// The arm inflated by `margin`.
    fn inflated(arm: &PlanarArm, margin: f64) -> PlanarArm {
        PlanarArm { link_radius: arm.link_radius + margin, ..arm.clone() }
    }

    /// Descends from `q` in clipped straight steps of 0.15 until the goal: the states visited,
    /// checking that every motion is valid and the cost-to-go falls by at least each step's
    /// length.
    fn descend<V: SpanChecker, R: SpanChecker>(
        space: &BoxSpace,
        field: &CostToGo,
        (checker, room): (&V, &R),
        mut q: Vec<f64>,
    ) -> Vec<Vec<f64>> {
        let step = StraightLinePlanner { max_step: 0.15 };
        let mut visited = vec![q.clone()];
        let (_, mut left) = field.target(space, checker, room, &q).expect("a target from the start");
        while space.distance(&q, field.goal()) > 1e-9 {
            let (target, _) = field.target(space, checker, room, &q).expect("a target on the way");
            let u = step.action(&q, &target);
            let next: Vec<f64> = q.iter().zip(&u).map(|(a, b)| a + b).collect();
            assert!(motion_valid_certified(space, checker, &q, &next, CFG.resolution));
            let moved = space.distance(&q, &next);
            q = next;
            visited.push(q.clone());
            if let Some((_, now)) = field.target(space, checker, room, &q) {
                assert!(now <= left - moved + 1e-6, "the cost-to-go rose from {left} to {now} + {moved}");
                left = now;
            }
            assert!(visited.len() < 1000, "the descent did not end");
        }
        visited
    }

    #[test]
    fn without_obstacles_every_state_heads_straight_for_the_goal() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let free = ArmBatchChecker::new(&arm, &[]).unwrap();
        let goal = [0.3, -1.1, 0.7];
        let field = CostToGo::new(&space, &free, &free, &goal, &CFG).unwrap();
        assert_eq!(field.reached(), field.cost.len());
        let mut p = vec![0.0; 3];
        for (n, &c) in field.cost.iter().enumerate() {
            field.point(n, &mut p);
            assert!(f64::from(c) >= space.distance(&p, &goal) - 1e-5, "point {n}: {c}");
        }
        let mut rng = SplitMix64::new(3);
        for _ in 0..50 {
            let mut q = vec![0.0; 3];
            space.sample(&mut rng, &mut q);
            let (target, cost) = field.target(&space, &free, &free, &q).unwrap();
            assert_eq!(target, goal);
            assert!((cost - space.distance(&q, &goal)).abs() < 1e-12);
        }
    }

    #[test]
    fn the_descent_reaches_the_goal_by_valid_motions_and_the_same_state_gets_the_same_target() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let set =
            random_problems(&arm, &ProblemSetConfig { count: 6, seed: 11, ..ProblemSetConfig::default() })
                .unwrap();
        let mut reached = 0;
        for p in &set.problems {
            let circles = p.circles().unwrap();
            let checker = ArmBatchChecker::new(&arm, &circles).unwrap();
            let field = CostToGo::new(&space, &checker, &checker, &p.goal, &CFG).unwrap();
            if field.target(&space, &checker, &checker, &p.start).is_none() {
                continue;
            }
            let path = descend(&space, &field, (&checker, &checker), p.start.clone());
            assert_eq!(path.last(), Some(&p.goal));
            // A second field for the same goal and circles answers every state the same way.
            let again = CostToGo::new(&space, &checker, &checker, &p.goal, &CFG).unwrap();
            for q in &path[..path.len() - 1] {
                assert_eq!(
                    field.target(&space, &checker, &checker, q),
                    again.target(&space, &checker, &checker, q)
                );
            }
            reached += 1;
        }
        assert!(reached >= 4, "{reached} of 6 problems joined");
    }

    #[test]
    fn the_penalty_keeps_paths_in_the_room_where_they_can() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let set =
            random_problems(&arm, &ProblemSetConfig { count: 8, seed: 4, ..ProblemSetConfig::default() })
                .unwrap();
        let (mut tight_plain, mut tight_penalised, mut longer) = (0, 0, 0);
        for p in &set.problems {
            let circles = p.circles().unwrap();
            let checker = ArmBatchChecker::new(&arm, &circles).unwrap();
            let room = ArmBatchChecker::new(&inflated(&arm, 0.15), &circles).unwrap();
            let plain = CostToGo::new(&space, &checker, &room, &p.goal, &CFG).unwrap();
            let penalised =
                CostToGo::new(&space, &checker, &room, &p.goal, &CostToGoConfig { penalty: 5.0, ..CFG })
                    .unwrap();
            if plain.target(&space, &checker, &room, &p.start).is_none() {
                continue;
            }
            let a = descend(&space, &plain, (&checker, &room), p.start.clone());
            let b = descend(&space, &penalised, (&checker, &room), p.start.clone());
            tight_plain += a.iter().filter(|q| !room.is_valid(q)).count();
            tight_penalised += b.iter().filter(|q| !room.is_valid(q)).count();
            longer += usize::from(b.len() > a.len());
        }
        assert!(
            tight_penalised < tight_plain,
            "states within the room's margin: {tight_penalised} with the penalty, {tight_plain} without"
        );
        assert!(longer > 0, "the room costs a detour somewhere");
    }

    #[test]
    fn bad_settings_name_the_setting() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let free = ArmBatchChecker::new(&arm, &[]).unwrap();
        let goal = [0.0; 3];
        let field = |cfg: CostToGoConfig, goal: &[f64]| CostToGo::new(&space, &free, &free, goal, &cfg);
        for (cfg, field_name) in [
            (CostToGoConfig { spacing: 0.0, ..CFG }, "spacing"),
            (CostToGoConfig { spacing: 0.001, ..CFG }, "spacing"),
            (CostToGoConfig { spacing: f64::NAN, ..CFG }, "spacing"),
            (CostToGoConfig { penalty: -1.0, ..CFG }, "penalty"),
            (CostToGoConfig { penalty: f64::INFINITY, ..CFG }, "penalty"),
            (CostToGoConfig { resolution: 0.0, ..CFG }, "resolution"),
        ] {
            let e = field(cfg, &goal).unwrap_err().to_string();
            assert!(e.starts_with(field_name), "{cfg:?}: {e}");
        }
        let e = field(CFG, &[9.0, 0.0, 0.0]).unwrap_err().to_string();
        assert!(e.starts_with("goal"), "{e}");
        let e = field(CFG, &[0.0, 0.0]).unwrap_err().to_string();
        assert!(e.starts_with("goal"), "{e}");
        // An invalid goal joins nothing, and a state outside the box has no target.
        let blocked =
            ArmBatchChecker::new(&arm, &[pgvl_world::Circle { center: [1.0, 0.0], radius: 0.3 }]).unwrap();
        let none = CostToGo::new(&space, &blocked, &blocked, &goal, &CFG).unwrap();
        assert_eq!(none.reached(), 0);
        let ok = CostToGo::new(&space, &free, &free, &goal, &CFG).unwrap();
        assert_eq!(ok.target(&space, &free, &free, &[9.0, 0.0, 0.0]), None);
    }
}
