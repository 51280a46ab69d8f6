//! A* on the grid world's eight-connected cells, around blocked cells (the expert of the grid
//! with obstacles, beyond the paper). Built on the `pathfinding` crate's A*.

use pathfinding::prelude::astar;

/// The eight moves of the grid world, in the order A* tries them (straight moves first, so that
/// among equally short paths the one found is deterministic).
const MOVES: [[i32; 2]; 8] = [[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]];

/// Cheapest paths on a square grid of cells, some blocked, with the grid world's moves: every
/// move (straight or diagonal) costs one step, plus `penalty` steps when it ends on a cell within
/// `clearance` cells (Chebyshev distance) of a blocked one. A diagonal move may not cut a corner:
/// both cells it passes beside must be free. The heuristic is the Chebyshev distance, the exact
/// step count on a free grid and never more than a path's cost, so it is admissible and
/// consistent: with `penalty = 0` (or `clearance = 0`) the paths are shortest, otherwise the
/// cheapest trade of length against passing close to a blocked cell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridAStar {
    /// Lowest valid coordinate on both axes (the grid world's margin).
    pub lo: i32,
    /// Highest valid coordinate on both axes.
    pub hi: i32,
    /// Cells this close to a blocked cell (Chebyshev distance, in cells) cost `penalty` more to
    /// enter; 0 for none.
    pub clearance: i32,
    /// The extra cost, in steps, of a move onto a cell within `clearance` of a blocked one.
    pub penalty: u32,
}

impl GridAStar {
    /// Shortest paths: no clearance cost.
    pub fn shortest(lo: i32, hi: i32) -> Self {
        Self { lo, hi, clearance: 0, penalty: 0 }
    }

    fn free(&self, c: [i32; 2], blocked: &dyn Fn([i32; 2]) -> bool) -> bool {
        (self.lo..=self.hi).contains(&c[0]) && (self.lo..=self.hi).contains(&c[1]) && !blocked(c)
    }

    /// Whether a blocked cell lies within `clearance` of `c` (the grid's edge does not count).
    fn near_blocked(&self, c: [i32; 2], blocked: &dyn Fn([i32; 2]) -> bool) -> bool {
        let r = self.clearance;
        (-r..=r).any(|dx| (-r..=r).any(|dy| blocked([c[0] + dx, c[1] + dy])))
    }

    /// The cost of a move onto the free cell `c`.
    fn cost(&self, c: [i32; 2], blocked: &dyn Fn([i32; 2]) -> bool) -> u32 {
        if self.penalty > 0 && self.clearance > 0 && self.near_blocked(c, blocked) {
            1 + self.penalty
        } else {
            1
        }
    }

    /// The actions (each component in {-1, 0, 1}, never `[0, 0]`) of a cheapest path from
    /// `start` to `goal` avoiding the cells `blocked` says are blocked, or `None` when the goal
    /// cannot be reached (or start or goal is blocked or off the grid). Empty when they are equal.
    pub fn plan(
        &self,
        start: [i32; 2],
        goal: [i32; 2],
        blocked: &dyn Fn([i32; 2]) -> bool,
    ) -> Option<Vec<[i32; 2]>> {
        if !self.free(start, blocked) || !self.free(goal, blocked) {
            return None;
        }
        let successors = |&c: &[i32; 2]| {
            MOVES
                .iter()
                .filter(|m| {
                    let next = [c[0] + m[0], c[1] + m[1]];
                    self.free(next, blocked)
                        && (m[0] == 0
                            || m[1] == 0
                            || (self.free([c[0] + m[0], c[1]], blocked)
                                && self.free([c[0], c[1] + m[1]], blocked)))
                })
                .map(|m| {
                    let next = [c[0] + m[0], c[1] + m[1]];
                    (next, self.cost(next, blocked))
                })
                .collect::<Vec<_>>()
        };
        let heuristic = |c: &[i32; 2]| (goal[0] - c[0]).unsigned_abs().max((goal[1] - c[1]).unsigned_abs());
        let (cells, _) = astar(&start, successors, heuristic, |c| *c == goal)?;
        Some(cells.windows(2).map(|w| [w[1][0] - w[0][0], w[1][1] - w[0][1]]).collect())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::{HashMap, VecDeque};

    use super::*;
    use crate::GreedyGridPlanner;

    /// The cells one move from `c` that the grid world's moves reach: free, and a diagonal
    /// only where both cells beside it are free (written out again, independently of `plan`).
    fn neighbours(a: &GridAStar, c: [i32; 2], blocked: &dyn Fn([i32; 2]) -> bool) -> Vec<[i32; 2]> {
        MOVES
            .iter()
            .filter(|m| {
                m[0] == 0
                    || m[1] == 0
                    || (a.free([c[0] + m[0], c[1]], blocked) && a.free([c[0], c[1] + m[1]], blocked))
            })
            .map(|m| [c[0] + m[0], c[1] + m[1]])
            .filter(|&n| a.free(n, blocked))
            .collect()
    }

    /// Breadth-first search with the same moves: the independent reference for lengths.
    fn bfs(
        a: &GridAStar,
        start: [i32; 2],
        goal: [i32; 2],
        blocked: &dyn Fn([i32; 2]) -> bool,
    ) -> Option<usize> {
        if !a.free(start, blocked) || !a.free(goal, blocked) {
            return None;
        }
        let mut dist = HashMap::from([(start, 0usize)]);
        let mut queue = VecDeque::from([start]);
        while let Some(c) = queue.pop_front() {
            if c == goal {
                return Some(dist[&c]);
            }
            for n in neighbours(a, c, blocked) {
                if !dist.contains_key(&n) {
                    dist.insert(n, dist[&c] + 1);
                    queue.push_back(n);
                }
            }
        }
        None
    }

    /// Dijkstra with the same moves and costs: the independent reference for cheapest costs.
    fn dijkstra(
        a: &GridAStar,
        start: [i32; 2],
        goal: [i32; 2],
        blocked: &dyn Fn([i32; 2]) -> bool,
    ) -> Option<u32> {
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        if !a.free(start, blocked) || !a.free(goal, blocked) {
            return None;
        }
        let mut best = HashMap::from([(start, 0u32)]);
        let mut heap = BinaryHeap::from([Reverse((0u32, start))]);
        while let Some(Reverse((d, c))) = heap.pop() {
            if c == goal {
                return Some(d);
            }
            if d > best[&c] {
                continue;
            }
            for n in neighbours(a, c, blocked) {
                let near = (-a.clearance..=a.clearance)
                    .any(|dx| (-a.clearance..=a.clearance).any(|dy| blocked([n[0] + dx, n[1] + dy])));
                let nd = d + 1 + if near && a.clearance > 0 { a.penalty } else { 0 };
                if best.get(&n).is_none_or(|&b| nd < b) {
                    best.insert(n, nd);
                    heap.push(Reverse((nd, n)));
                }
            }
        }
        None
    }

    /// The cost of walking `plan` from `start` under `a`'s costs.
    fn cost(a: &GridAStar, start: [i32; 2], plan: &[[i32; 2]], blocked: &dyn Fn([i32; 2]) -> bool) -> u32 {
        walk(start, plan).iter().skip(1).map(|&c| a.cost(c, blocked)).sum()
    }

    fn walk(start: [i32; 2], plan: &[[i32; 2]]) -> Vec<[i32; 2]> {
        let mut at = start;
        let mut cells = vec![at];
        for u in plan {
            assert!(u.iter().all(|c| (-1..=1).contains(c)) && *u != [0, 0], "{u:?}");
            at = [at[0] + u[0], at[1] + u[1]];
            cells.push(at);
        }
        cells
    }

    #[test]
    fn on_a_free_grid_it_is_as_short_as_the_greedy_planner() {
        let a = GridAStar::shortest(2, 29);
        let free = |_: [i32; 2]| false;
        let mut rng = pgvl_world::SplitMix64::new(5);
        for _ in 0..200 {
            let mut cell = || [rng.range_inclusive(2, 29) as i32, rng.range_inclusive(2, 29) as i32];
            let (s, g) = (cell(), cell());
            let plan = a.plan(s, g, &free).unwrap();
            assert_eq!(plan.len(), GreedyGridPlanner::plan(s, g).len());
            assert_eq!(*walk(s, &plan).last().unwrap(), g);
        }
    }

    #[test]
    fn it_finds_shortest_paths_around_walls_and_reports_unreachable_goals() {
        let a = GridAStar::shortest(2, 29);
        // A wall at column 15 with a gap at rows 26-27, and a block of random cells.
        let mut rng = pgvl_world::SplitMix64::new(9);
        let scattered: Vec<[i32; 2]> =
            (0..80).map(|_| [rng.range_inclusive(2, 29) as i32, rng.range_inclusive(2, 29) as i32]).collect();
        let blocked = |c: [i32; 2]| (c[0] == 15 && !(26..=27).contains(&c[1])) || scattered.contains(&c);
        let mut solved = 0;
        for _ in 0..100 {
            let mut cell = || [rng.range_inclusive(2, 29) as i32, rng.range_inclusive(2, 29) as i32];
            let (s, g) = (cell(), cell());
            match (a.plan(s, g, &blocked), bfs(&a, s, g, &blocked)) {
                (Some(plan), Some(len)) => {
                    assert_eq!(plan.len(), len, "shortest, from {s:?} to {g:?}");
                    let cells = walk(s, &plan);
                    assert_eq!(*cells.last().unwrap(), g);
                    assert!(cells.iter().all(|&c| a.free(c, &blocked)), "never on a blocked cell");
                    solved += 1;
                }
                (None, None) => {}
                (p, l) => panic!("A* {p:?} but BFS {l:?} from {s:?} to {g:?}"),
            }
        }
        assert!(solved > 30, "{solved}");
        // Walled in completely: no path.
        let wall = |c: [i32; 2]| c[0] == 15;
        assert_eq!(a.plan([3, 3], [20, 3], &wall), None);
        assert_eq!(a.plan([15, 3], [20, 3], &wall), None, "start blocked");
        assert_eq!(a.plan([3, 3], [3, 3], &wall), Some(vec![]));
        // No corner cutting between two diagonal neighbours that are both blocked.
        let corner = |c: [i32; 2]| c == [6, 5] || c == [5, 6];
        let around = a.plan([5, 5], [6, 6], &corner).unwrap();
        assert!(around.len() > 2 && !around.contains(&[1, 1]), "{around:?}");
        assert_eq!(Some(around.len()), bfs(&a, [5, 5], [6, 6], &corner));
    }

    #[test]
    fn with_a_clearance_cost_it_finds_cheapest_paths_and_keeps_away_from_obstacles() {
        let blocks = [[8, 4, 6, 12], [18, 14, 5, 9], [9, 22, 7, 4]];
        let blocked = |c: [i32; 2]| {
            blocks.iter().any(|r| (r[0]..r[0] + r[2]).contains(&c[0]) && (r[1]..r[1] + r[3]).contains(&c[1]))
        };
        let mut rng = pgvl_world::SplitMix64::new(17);
        let (mut compared, mut kept_away) = (0, 0);
        for (clearance, penalty) in [(1, 1), (2, 2), (2, 5), (3, 1)] {
            let a = GridAStar { lo: 2, hi: 29, clearance, penalty };
            let plain = GridAStar::shortest(2, 29);
            for _ in 0..40 {
                let mut cell = || [rng.range_inclusive(2, 29) as i32, rng.range_inclusive(2, 29) as i32];
                let (s, g) = (cell(), cell());
                let (Some(plan), Some(best)) = (a.plan(s, g, &blocked), dijkstra(&a, s, g, &blocked)) else {
                    assert_eq!(plain.plan(s, g, &blocked), None, "unreachable with or without the cost");
                    continue;
                };
                assert_eq!(cost(&a, s, &plan, &blocked), best, "cheapest, from {s:?} to {g:?}");
                let cells = walk(s, &plan);
                assert_eq!(*cells.last().unwrap(), g);
                assert!(cells.iter().all(|&c| a.free(c, &blocked)));
                // Never dearer than the shortest path under the same costs, never shorter in steps.
                let short = plain.plan(s, g, &blocked).unwrap();
                assert!(best <= cost(&a, s, &short, &blocked) && plan.len() >= short.len());
                let near =
                    |p: &[[i32; 2]]| walk(s, p).iter().filter(|&&c| a.near_blocked(c, &blocked)).count();
                assert!(near(&plan) <= near(&short));
                kept_away += usize::from(near(&plan) < near(&short));
                compared += 1;
            }
        }
        assert!(compared > 100 && kept_away > 10, "{compared} compared, {kept_away} kept further away");
        // A corridor one cell from a wall: with the cost the path steps away from the wall.
        let wall = |c: [i32; 2]| c[1] == 10 && (5..=25).contains(&c[0]);
        let a = GridAStar { lo: 2, hi: 29, clearance: 1, penalty: 3 };
        let along = walk([5, 11], &a.plan([5, 11], [25, 11], &wall).unwrap());
        assert_eq!(along.len(), 21, "as short as along the wall: {along:?}");
        // Only the start and the goal lie beside the wall.
        assert_eq!(along.iter().filter(|&&c| a.near_blocked(c, &wall)).count(), 2, "{along:?}");
    }
}
