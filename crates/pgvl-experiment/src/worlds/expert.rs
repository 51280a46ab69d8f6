//! The expert a world's config chooses, behind one type over [`AnyWorld`]: what dataset
//! generation runs and what a program (the Python package's environments) asks for an action
//! from any state. Any [`Expert`] of any world becomes one with [`WorldExpert::new`].

use std::any::Any;
use std::fmt::Debug;
use std::marker::PhantomData;
use std::sync::Arc;

use pgvl_data::Expert;
use pgvl_world::{AnyWorld, World};

/// The expert of one world config ([`super::WorldEntry::expert`]): an [`Expert`] of the world's
/// own type, reached through [`AnyWorld`]. Cheap to clone (shared).
#[derive(Clone)]
pub struct WorldExpert(Arc<dyn ErasedExpert>);

impl Debug for WorldExpert {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl WorldExpert {
    /// `expert`, an expert of worlds of type `W`, as the expert of an [`AnyWorld`] holding a
    /// `W`; in a world of another type it refuses to begin.
    pub fn new<W, E>(expert: E) -> Self
    where
        W: World + 'static,
        E: Expert<W> + Debug + Send + 'static,
        E::Episode: Clone + Debug + Send + Sync + 'static,
    {
        Self(Arc::new(On { expert, world: PhantomData::<fn() -> W> }))
    }
}

/// What a [`WorldExpert`] remembers within one episode (its expert's own episode type).
#[derive(Debug)]
pub struct ExpertEpisode(Box<dyn EpisodeState>);

// By hand: a `Box<dyn EpisodeState>` that were `Clone` would be an `EpisodeState` itself, and
// `as_any_mut` on the box would reach the box rather than the episode inside.
impl Clone for ExpertEpisode {
    fn clone(&self) -> Self {
        Self(self.0.clone_box())
    }
}

/// An expert's episode of any type.
trait EpisodeState: Any + Debug + Send + Sync {
    fn clone_box(&self) -> Box<dyn EpisodeState>;
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl<T: Any + Clone + Debug + Send + Sync> EpisodeState for T {
    fn clone_box(&self) -> Box<dyn EpisodeState> {
        Box::new(self.clone())
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// [`Expert<AnyWorld>`] without its episode type.
trait ErasedExpert: Debug + Send + Sync {
    fn name(&self) -> &'static str;
    fn begin(&self, world: &AnyWorld, seed: u64) -> Result<ExpertEpisode, String>;
    fn next(&self, episode: &mut ExpertEpisode, world: &AnyWorld) -> Option<Vec<f32>>;
}

/// An expert of worlds of type `W`, on the `W` inside an [`AnyWorld`].
struct On<W, E> {
    expert: E,
    world: PhantomData<fn() -> W>,
}

impl<W, E: Debug> Debug for On<W, E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.expert.fmt(f)
    }
}

impl<W, E> ErasedExpert for On<W, E>
where
    W: World + 'static,
    E: Expert<W> + Debug + Send + 'static,
    E::Episode: Clone + Debug + Send + Sync + 'static,
{
    fn name(&self) -> &'static str {
        self.expert.name()
    }

    fn begin(&self, world: &AnyWorld, seed: u64) -> Result<ExpertEpisode, String> {
        let Some(w) = world.downcast_ref::<W>() else {
            return Err(format!(
                "the {} expert cannot plan in a `{}` world",
                self.expert.name(),
                world.spec().name
            ));
        };
        self.expert.begin(w, seed).map(|e| ExpertEpisode(Box::new(e)))
    }

    fn next(&self, episode: &mut ExpertEpisode, world: &AnyWorld) -> Option<Vec<f32>> {
        let w = world.downcast_ref::<W>()?;
        // An episode begun by another expert: no answer.
        let e = episode.0.as_any_mut().downcast_mut::<E::Episode>()?;
        self.expert.next(e, w)
    }
}

impl Expert<AnyWorld> for WorldExpert {
    type Episode = ExpertEpisode;

    fn name(&self) -> &'static str {
        self.0.name()
    }

    fn begin(&self, world: &AnyWorld, seed: u64) -> Result<ExpertEpisode, String> {
        self.0.begin(world, seed)
    }

    fn next(&self, episode: &mut ExpertEpisode, world: &AnyWorld) -> Option<Vec<f32>> {
        self.0.next(episode, world)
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
