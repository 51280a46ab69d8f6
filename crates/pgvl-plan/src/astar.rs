//! A* on the grid world's eight-connected cells, around blocked cells (the expert of the grid
//! with obstacles, beyond the paper). Built on the `pathfinding` crate's A*.

use pathfinding::prelude::astar;

/// The eight moves of the grid world, in the order A* tries them (straight moves first, so that
/// among equally short paths the one found is deterministic).
const MOVES: [[i32; 2]; 8] = [[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]];

/// Shortest paths on a square grid of cells, some blocked, with the grid world's moves: every
/// move (straight or diagonal) costs one step. A diagonal move may not cut a corner: both cells
/// it passes beside must be free. The heuristic is the Chebyshev distance, the exact step count
/// on a free grid, so it is admissible and consistent and the paths are shortest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridAStar {
    /// Lowest valid coordinate on both axes (the grid world's margin).
    pub lo: i32,
    /// Highest valid coordinate on both axes.
    pub hi: i32,
}

impl GridAStar {
    fn free(&self, c: [i32; 2], blocked: &dyn Fn([i32; 2]) -> bool) -> bool {
        (self.lo..=self.hi).contains(&c[0]) && (self.lo..=self.hi).contains(&c[1]) && !blocked(c)
    }

    /// The actions (each component in {-1, 0, 1}, never `[0, 0]`) of a shortest path from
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
                .map(|m| ([c[0] + m[0], c[1] + m[1]], 1u32))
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
            for m in MOVES {
                let n = [c[0] + m[0], c[1] + m[1]];
                let corner_ok = m[0] == 0
                    || m[1] == 0
                    || (a.free([c[0] + m[0], c[1]], blocked) && a.free([c[0], c[1] + m[1]], blocked));
                if a.free(n, blocked) && corner_ok && !dist.contains_key(&n) {
                    dist.insert(n, dist[&c] + 1);
                    queue.push_back(n);
                }
            }
        }
        None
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
        let a = GridAStar { lo: 2, hi: 29 };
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
        let a = GridAStar { lo: 2, hi: 29 };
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
}
