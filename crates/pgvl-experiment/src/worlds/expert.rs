//! The expert a world's config chooses, as one type over [`AnyWorld`]: what dataset generation
//! runs and what a program (the Python package's environments) asks for an action from any
//! state.

use pgvl_data::{
    ArmPlan, ArmPlannerExpert, Expert, GreedyGridExpert, GridAStarExpert, GridPlan, StraightLineExpert,
};
use pgvl_world::{AnyWorld, World};

/// The expert of one world config ([`super::WorldEntry::expert`]).
#[derive(Debug, Clone)]
pub enum WorldExpert {
    /// The paper's greedy grid planner (the grid without obstacles).
    Greedy(GreedyGridExpert),
    /// A* around the blocked cells (the grid with obstacles).
    AStar(GridAStarExpert),
    /// The paper's straight line in joint space (the reacher without obstacles).
    StraightLine(StraightLineExpert),
    /// RRT-Connect with shortcutting, or the lattice's cost-to-go (the reacher among circles).
    Arm(ArmPlannerExpert),
}

/// What a [`WorldExpert`] remembers within one episode.
#[derive(Debug, Clone, PartialEq)]
pub enum ExpertEpisode {
    /// Nothing: the greedy and straight-line experts answer from the state alone.
    Reactive,
    /// A*'s moves.
    Grid(GridPlan),
    /// RRT-Connect's path or the lattice's cost-to-go.
    Arm(ArmPlan),
}

impl WorldExpert {
    fn mismatch(&self, world: &AnyWorld) -> String {
        format!("the {} expert cannot plan in a `{}` world", self.name(), world.spec().name)
    }
}

impl Expert<AnyWorld> for WorldExpert {
    type Episode = ExpertEpisode;

    fn name(&self) -> &'static str {
        match self {
            Self::Greedy(e) => Expert::<pgvl_world::GridWorld>::name(e),
            Self::AStar(e) => Expert::<pgvl_world::GridWorld>::name(e),
            Self::StraightLine(e) => Expert::<pgvl_world::ReacherWorld>::name(e),
            Self::Arm(e) => Expert::<pgvl_world::ReacherWorld>::name(e),
        }
    }

    fn begin(&self, world: &AnyWorld, seed: u64) -> Result<ExpertEpisode, String> {
        match (self, world) {
            (Self::Greedy(e), AnyWorld::Grid(w)) => e.begin(w, seed).map(|()| ExpertEpisode::Reactive),
            (Self::AStar(e), AnyWorld::Grid(w)) => e.begin(w, seed).map(ExpertEpisode::Grid),
            (Self::StraightLine(e), AnyWorld::Reacher(w)) => {
                e.begin(w, seed).map(|()| ExpertEpisode::Reactive)
            }
            (Self::Arm(e), AnyWorld::Reacher(w)) => e.begin(w, seed).map(ExpertEpisode::Arm),
            _ => Err(self.mismatch(world)),
        }
    }

    fn next(&self, episode: &mut ExpertEpisode, world: &AnyWorld) -> Option<Vec<f32>> {
        match (self, episode, world) {
            (Self::Greedy(e), ExpertEpisode::Reactive, AnyWorld::Grid(w)) => e.next(&mut (), w),
            (Self::AStar(e), ExpertEpisode::Grid(p), AnyWorld::Grid(w)) => e.next(p, w),
            (Self::StraightLine(e), ExpertEpisode::Reactive, AnyWorld::Reacher(w)) => e.next(&mut (), w),
            (Self::Arm(e), ExpertEpisode::Arm(p), AnyWorld::Reacher(w)) => e.next(p, w),
            // An episode begun by another expert or in another world: no answer.
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WorldEntry;

    #[test]
    fn each_world_config_names_its_expert_and_refuses_another_world() {
        let names: Vec<&str> = [
            crate::GridGenerateConfig::default().expert(),
            crate::GridObstaclesGenerateConfig::default().expert(),
            crate::ReacherGenerateConfig::default().expert(),
            crate::ArmObstaclesGenerateConfig::default().expert(),
        ]
        .iter()
        .map(|e| e.name())
        .collect();
        assert_eq!(names, ["greedy", "a-star", "straight-line", "lattice"]);
        let grid = crate::GridGenerateConfig::default().world().unwrap();
        let e = crate::ReacherGenerateConfig::default().expert().begin(&grid, 0).unwrap_err();
        assert!(e.contains("straight-line") && e.contains("`grid`"), "{e}");
    }

    #[test]
    fn the_expert_from_a_reset_reaches_the_goal_in_every_world() {
        fn reach<W: WorldEntry>() {
            let cfg = W::default();
            let (mut world, expert) = (cfg.world().unwrap(), cfg.expert());
            for seed in 0..5 {
                let (mut plan, _) = pgvl_data::start_episode(&mut world, &expert, seed).unwrap();
                let mut steps = 0;
                while let Some(u) = expert.next(&mut plan, &world) {
                    world.step(&u).unwrap();
                    steps += 1;
                    assert!(steps < 1000, "{}: the expert did not stop", W::NAME);
                }
                assert!(world.at_goal(), "{} seed {seed}: the expert stopped off the goal", W::NAME);
            }
        }
        reach::<crate::GridGenerateConfig>();
        reach::<crate::GridObstaclesGenerateConfig>();
        reach::<crate::ReacherGenerateConfig>();
        reach::<crate::ArmObstaclesGenerateConfig>();
    }
}
