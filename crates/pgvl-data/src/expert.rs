use pgvl_plan::GreedyGridPlanner;
use pgvl_world::{GridWorld, World};

/// An expert that plans in the low-dimensional world (paper Section II-A): from the world's
/// current state it returns the action sequence `u_{0:T}` to execute.
pub trait Expert<W: World>: Sync {
    /// The expert's name, recorded in dataset metadata.
    fn name(&self) -> &'static str;

    /// The planned actions from `world`'s current state, flat: `[T * action_dim]`.
    fn plan(&self, world: &W) -> Vec<f32>;
}

/// The grid experiment's greedy planner ([`GreedyGridPlanner`]) as an expert.
#[derive(Debug, Clone, Copy, Default)]
pub struct GreedyGridExpert;

impl Expert<GridWorld> for GreedyGridExpert {
    fn name(&self) -> &'static str {
        "greedy"
    }

    fn plan(&self, world: &GridWorld) -> Vec<f32> {
        GreedyGridPlanner::plan(world.robot(), world.goal())
            .into_iter()
            .flat_map(|u| u.map(|c| c as f32))
            .collect()
    }
}
