use pgvl_plan::{GreedyGridPlanner, StraightLinePlanner};
use pgvl_world::{GridWorld, ReacherWorld, World};

/// An expert that plans in the low-dimensional world (paper Section II-A), asked for one action
/// at a time from the world's current state (closed loop), so that it also steers simulators
/// that realise less than the commanded step (MuJoCo's position actuators).
pub trait Expert<W: World>: Sync {
    /// The expert's name, recorded in dataset metadata.
    fn name(&self) -> &'static str;

    /// The next action (`action_dim` values) from `world`'s current state, or `None` once the
    /// expert considers the goal reached.
    fn next(&self, world: &W) -> Option<Vec<f32>>;
}

/// The grid experiment's greedy planner ([`GreedyGridPlanner`]) as an expert.
#[derive(Debug, Clone, Copy, Default)]
pub struct GreedyGridExpert;

impl Expert<GridWorld> for GreedyGridExpert {
    fn name(&self) -> &'static str {
        "greedy"
    }

    fn next(&self, world: &GridWorld) -> Option<Vec<f32>> {
        (world.robot() != world.goal())
            .then(|| GreedyGridPlanner::action(world.robot(), world.goal()).map(|c| c as f32).to_vec())
    }
}

/// The reacher experiment's expert: [`StraightLinePlanner`] in steps of the world's
/// `max_step`, until every joint is within `tolerance` radians of the goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightLineExpert {
    /// When the expert stops, per joint (radians). The kinematic arm lands on the goal to
    /// f32 precision; MuJoCo's position actuators approach it geometrically.
    pub tolerance: f64,
}

impl Default for StraightLineExpert {
    fn default() -> Self {
        Self { tolerance: 1e-3 }
    }
}

impl Expert<ReacherWorld> for StraightLineExpert {
    fn name(&self) -> &'static str {
        "straight-line"
    }

    fn next(&self, world: &ReacherWorld) -> Option<Vec<f32>> {
        let (q, g) = (world.q(), world.goal());
        if q.iter().zip(g).all(|(a, b)| (a - b).abs() <= self.tolerance) {
            return None;
        }
        let p = StraightLinePlanner { max_step: world.config().max_step };
        Some(p.action(q, g).into_iter().map(|v| v as f32).collect())
    }
}
