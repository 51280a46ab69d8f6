/// The greedy planner of the grid experiment (paper Section III-A, Fig. 3): move along the
/// dominant axis until the remaining offsets are equal in size (`|dx| = |dy|`), then move
/// diagonally to the goal. Its plans are shortest paths in the eight-connected grid.
#[derive(Debug, Clone, Copy, Default)]
pub struct GreedyGridPlanner;

impl GreedyGridPlanner {
    /// The planner's action from cell `from` towards cell `to`: each component in {-1, 0, 1};
    /// `[0, 0]` once the goal is reached.
    pub fn action(from: [i32; 2], to: [i32; 2]) -> [i32; 2] {
        let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
        match dx.abs().cmp(&dy.abs()) {
            std::cmp::Ordering::Greater => [dx.signum(), 0],
            std::cmp::Ordering::Less => [0, dy.signum()],
            std::cmp::Ordering::Equal => [dx.signum(), dy.signum()],
        }
    }

    /// The whole plan from `start` to `goal`: `max(|dx|, |dy|)` actions, none of them `[0, 0]`.
    pub fn plan(start: [i32; 2], goal: [i32; 2]) -> Vec<[i32; 2]> {
        let steps = (goal[0] - start[0]).abs().max((goal[1] - start[1]).abs()) as usize;
        let mut actions = Vec::with_capacity(steps);
        let mut at = start;
        while at != goal {
            let u = Self::action(at, goal);
            at = [at[0] + u[0], at[1] + u[1]];
            actions.push(u);
        }
        actions
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dominant_axis_first_then_diagonal() {
        let plan = GreedyGridPlanner::plan([2, 2], [7, 4]);
        assert_eq!(plan, vec![[1, 0], [1, 0], [1, 0], [1, 1], [1, 1]]);
        let plan = GreedyGridPlanner::plan([10, 10], [9, 6]);
        assert_eq!(plan, vec![[0, -1], [0, -1], [0, -1], [-1, -1]]);
    }

    #[test]
    fn plans_are_shortest_and_reach_the_goal() {
        for (s, g) in [([2, 2], [29, 29]), ([29, 3], [2, 20]), ([5, 5], [5, 6]), ([8, 8], [8, 8])] {
            let plan = GreedyGridPlanner::plan(s, g);
            let cheb = (g[0] - s[0]).abs().max((g[1] - s[1]).abs()) as usize;
            assert_eq!(plan.len(), cheb);
            let end = plan.iter().fold(s, |a, u| [a[0] + u[0], a[1] + u[1]]);
            assert_eq!(end, g);
        }
        assert_eq!(GreedyGridPlanner::action([4, 4], [4, 4]), [0, 0]);
    }
}
