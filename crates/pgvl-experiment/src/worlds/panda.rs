//! The 7-DoF Franka Panda among tables, shelves, boxes, cages, cubbies and dressers (`pgvl-panda`'s
//! [`PandaWorld`]), its expert (RRT-Connect with shortcutting on the sphere model, the path
//! followed in clipped joint steps) and its entry.

use pgvl_data::{EpisodeSplitConfig, Expert, ImageSplitConfig, SplitsConfig};
use pgvl_learn::{EncoderConfig, Head};
use pgvl_panda::{PandaConfig, PandaPlannerConfig, PandaWorld};
use pgvl_plan::StraightLinePlanner;
use pgvl_world::AnyWorld;

use super::{WorldEntry, WorldExpert};
use crate::settings::{ReproduceConfig, Scale};
use crate::{ExperimentError, Result};

/// The Panda's expert: [`PandaPlannerConfig::plan`]'s path from the episode's start to its goal,
/// followed waypoint by waypoint in straight joint-space steps of at most the world's
/// `max_step` ([`StraightLinePlanner`]'s rule), until every joint is within `tolerance` of the
/// goal. Deterministic: the planner's random stream comes from the episode's seed.
#[derive(Debug, Clone, PartialEq)]
pub struct PandaExpert {
    /// The planner's settings.
    pub planner: PandaPlannerConfig,
    /// When a waypoint (and the goal) counts as reached, per joint (radians).
    pub tolerance: f64,
}

/// A [`PandaExpert`]'s plan for one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct PandaPlan {
    /// The simplified path, start first, goal last.
    pub path: Vec<Vec<f64>>,
    /// Index into `path` of the waypoint being approached.
    pub next: usize,
}

impl Expert<PandaWorld> for PandaExpert {
    type Episode = PandaPlan;

    fn name(&self) -> &'static str {
        "rrt-connect"
    }

    fn begin(&self, world: &PandaWorld, seed: u64) -> std::result::Result<PandaPlan, String> {
        Ok(PandaPlan { path: self.planner.plan(world, seed)?, next: 1 })
    }

    fn next(&self, plan: &mut PandaPlan, world: &PandaWorld) -> Option<Vec<f32>> {
        let q = world.q();
        let near = |p: &[f64]| q.iter().zip(p).all(|(a, b)| (a - b).abs() <= self.tolerance);
        if near(world.goal()) {
            return None;
        }
        while plan.next + 1 < plan.path.len() && near(&plan.path[plan.next]) {
            plan.next += 1;
        }
        let target = plan.path.get(plan.next).map_or(world.goal().as_slice(), Vec::as_slice);
        let step = StraightLinePlanner { max_step: world.config().max_step };
        Some(step.action(q, target).into_iter().map(|v| v as f32).collect())
    }
}

crate::generate_config! {
    /// The full, resolved configuration of `pgvl generate panda`, saved as `config.json`: the
    /// Panda among one of the scene families' obstacles, its expert RRT-Connect with
    /// shortcutting. The plan split has no images (π_mp sees none); the demonstrations and test
    /// trajectories carry a depth image per step.
    pub struct PandaData {
        /// The world: scene families, slots, action and goal settings, the camera.
        pub panda: PandaConfig,
        /// The expert's planner.
        pub planner: PandaPlannerConfig,
        /// The expert stops once every joint is within this many radians of the goal (and counts
        /// a waypoint of its path as reached the same way).
        pub expert_tolerance: f64,
    }
}

impl Default for PandaData {
    fn default() -> Self {
        Self {
            world: Self::NAME.into(),
            seed: 0,
            stay_steps: 0,
            panda: PandaConfig::default(),
            planner: PandaPlannerConfig::default(),
            expert_tolerance: 1e-3,
            splits: SplitsConfig {
                plan: EpisodeSplitConfig { episodes: 10_000, images: false },
                demo: EpisodeSplitConfig { episodes: 300, images: true },
                auto: ImageSplitConfig { images: 20_000 },
                test: EpisodeSplitConfig { episodes: 1000, images: true },
            },
        }
    }
}

impl WorldEntry for PandaData {
    const NAME: &'static str = PandaWorld::NAME;
    const ABOUT: &'static str = "A 7-DoF Franka Panda among tables, shelves, boxes, cages, cubbies and dressers, 64×64 depth images (beyond the paper)";
    const PARAMS: &'static str = "panda";
    const CONTINUOUS: bool = true;
    const SIM_KEY: Option<&'static str> = None;
    const OBSTACLES: bool = true;
    const BENCH_IMAGES: usize = 10_000;
    const EPISODE_STEPS: usize = 400;

    fn report_intro(expert: &str) -> String {
        format!(
            "Beyond the paper: a 7-DoF Franka Panda among a scene family's obstacles. The expert is {expert}, y \
             holds the goal configuration and every obstacle, the image is a depth image, and `collision %` is the \
             share of rollouts whose path touched an obstacle or the arm itself. Compare the image policies with \
             `pi_mp` (the true y) and `image_bc`; the paper's columns do not apply"
        )
    }

    fn image_side(&self) -> usize {
        self.panda.camera.width
    }
    fn validate_world(&self) -> Result<()> {
        self.panda.validate()?;
        self.planner.validate(self.panda.clearance).map_err(ExperimentError::input)?;
        if !(self.expert_tolerance.is_finite() && self.expert_tolerance > 0.0) {
            return Err(ExperimentError::input(format!(
                "config key `expert_tolerance` = {}: expected a finite tolerance > 0 (radians)",
                self.expert_tolerance
            )));
        }
        Ok(())
    }
    fn world(&self) -> Result<AnyWorld> {
        Ok(AnyWorld::Other(Box::new(PandaWorld::new(self.panda.clone())?)))
    }
    fn expert(&self) -> WorldExpert {
        WorldExpert::new::<PandaWorld, _>(PandaExpert {
            planner: self.planner.clone(),
            tolerance: self.expert_tolerance,
        })
    }
    fn world_config_json(&self) -> Result<String> {
        serde_json::to_string(&self.panda).map_err(ExperimentError::json("world_config"))
    }

    fn reproduce_defaults(scale: Scale) -> ReproduceConfig<Self> {
        let mut c = ReproduceConfig::<Self>::default();
        c.data.stay_steps = 1;
        c.policy.policy.head = Head::Regression;
        c.policy.policy.hidden = vec![256, 256, 256];
        c.policy.fit.epochs = 40;
        c.baseline.head = Head::Regression;
        // 64×64 images: four stride-2 layers leave 4×4 features.
        let encoder = EncoderConfig { channels: vec![8, 16, 32, 32], latent: 32 };
        c.autoencoder.encoder = encoder.clone();
        c.baseline.encoder = encoder;
        c.autoencoder.fit.epochs = 30;
        c.visuomotor.latent.epochs = 30;
        c.visuomotor.e2e.epochs = 30;
        c.baseline.fit.epochs = 30;
        if scale == Scale::Quick {
            c.data.splits.plan.episodes = 300;
            c.data.splits.demo.episodes = 30;
            c.data.splits.auto.images = 300;
            c.data.splits.test.episodes = 10;
            c.policy.fit.epochs = 5;
            c.autoencoder.fit.epochs = 2;
            c.visuomotor.latent.epochs = 2;
            c.visuomotor.e2e.epochs = 2;
            c.baseline.fit.epochs = 2;
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pgvl_world::World;

    #[test]
    fn the_expert_reaches_the_goal_without_contact() {
        let cfg = PandaData::default();
        let (mut world, expert) = (cfg.world().unwrap(), cfg.expert());
        for seed in 0..6 {
            let (mut plan, _) = pgvl_data::start_episode(&mut world, &expert, seed).unwrap();
            let mut steps = 0;
            while let Some(u) = expert.next(&mut plan, &world) {
                let s = world.step(&u).unwrap();
                assert!(!s.collided && !s.refused, "seed {seed} step {steps}");
                steps += 1;
                assert!(steps < PandaData::EPISODE_STEPS, "seed {seed}: the expert did not stop");
            }
            assert!(world.at_goal(), "seed {seed}: the expert stopped off the goal");
        }
    }

    #[test]
    fn a_small_dataset_generates_the_same_bytes_twice() {
        let mut cfg = PandaData::default();
        cfg.splits.plan.episodes = 400;
        cfg.splits.demo.episodes = 4;
        cfg.splits.auto.images = 16;
        cfg.splits.test.episodes = 4;
        let read = |dir: &std::path::Path| {
            let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
            files.sort();
            files.iter().map(|f| std::fs::read(f).unwrap()).collect::<Vec<_>>()
        };
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let report = cfg.generate(a.path(), &()).unwrap();
        cfg.generate(b.path(), &()).unwrap();
        // The expert's steps never touch (the world checks each at the planner's resolution, the
        // planner kept a margin from obstacles and checked the wrist along whole segments).
        for split in &report.splits {
            assert_eq!(split.collisions, 0, "{}", split.split);
        }
        let files = read(a.path());
        assert!(files.len() >= 4);
        assert_eq!(files, read(b.path()));
    }

    #[test]
    fn a_planner_margin_beyond_the_clearance_is_refused() {
        let mut cfg = PandaData::default();
        cfg.planner.margin = 0.05;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("planner.margin") && e.contains("panda.clearance"), "{e}");
    }
}
