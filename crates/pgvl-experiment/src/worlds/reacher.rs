//! The reacher (Section III-B, Table III) and the reacher among circles.

use pgvl_data::{
    ArmPlannerConfig, ArmPlannerExpert, ArmPlannerKind, EpisodeSplitConfig, ImageSplitConfig, SplitsConfig,
    StraightLineExpert,
};
use pgvl_learn::{EncoderConfig, Head};
use pgvl_world::{AnyWorld, ArmObstacleConfig, ReacherConfig, ReacherWorld};

use super::{Paper, Preset, WithObstacles, WorldEntry, WorldExpert};
use crate::settings::{PaperTable, ReproduceConfig, Scale};
use crate::{ExperimentError, Result};

crate::generate_config! {
    /// The full, resolved configuration of `pgvl generate reacher` (`OBSTACLES = false`) and of
    /// `pgvl generate arm-obstacles` (`true`: the reacher among circles by default), saved as
    /// `config.json`. The expert is the paper's straight-line planner when the arm has no
    /// obstacles and, when it has, the planner of `planner.kind`: the lattice's cost-to-go by
    /// default in `arm-obstacles`, RRT-Connect with shortcutting otherwise. The splits default to
    /// the paper's 900 plan and demo trajectories, 100,000 autoencoder images and 100 test
    /// trajectories (Section III-B); among obstacles 30,000 planner trajectories (planning is
    /// cheap and π_mp sees no images: PGVL's point).
    pub struct ReacherData<P: Preset> {
        /// The world's parameters, the dataset variant (`reacher.task`), the simulator and the
        /// obstacles (`reacher.obstacles`).
        pub reacher: ReacherConfig,
        /// The expert's planner among obstacles (unused without them).
        pub planner: ArmPlannerConfig,
        /// The expert stops once every joint is within this many radians of the goal (and counts
        /// a waypoint of its path as reached the same way).
        pub expert_tolerance: f64,
    }
}

/// `pgvl generate reacher`'s config: the paper's reacher.
pub type ReacherGenerateConfig = ReacherData<Paper>;
/// `pgvl generate arm-obstacles`'s config: the reacher among 1-3 circles, every straight motion
/// blocked.
pub type ArmObstaclesGenerateConfig = ReacherData<WithObstacles>;

impl<P: Preset> Default for ReacherData<P> {
    fn default() -> Self {
        let obstacles = if P::OBSTACLES {
            ArmObstacleConfig { count: [1, 3], detour: true, ..ArmObstacleConfig::default() }
        } else {
            ArmObstacleConfig::default()
        };
        Self {
            world: Self::NAME.into(),
            seed: 0,
            stay_steps: 0,
            reacher: ReacherConfig { obstacles, ..ReacherConfig::default() },
            // Among circles the expert descends a cost-to-go on a joint-space lattice, keeping
            // 0.15 between links and circles where the detour is cheap: its action is a function
            // of the state, which π_mp can clone far better than RRT-Connect's randomised paths
            // (docs/results.md compares the two).
            planner: if P::OBSTACLES {
                ArmPlannerConfig {
                    kind: ArmPlannerKind::Lattice,
                    preferred_margin: 0.15,
                    ..ArmPlannerConfig::default()
                }
            } else {
                ArmPlannerConfig::default()
            },
            expert_tolerance: StraightLineExpert::default().tolerance,
            splits: SplitsConfig {
                plan: EpisodeSplitConfig { episodes: if P::OBSTACLES { 30_000 } else { 900 }, images: false },
                demo: EpisodeSplitConfig { episodes: 900, images: true },
                auto: ImageSplitConfig { images: 100_000 },
                test: EpisodeSplitConfig { episodes: 100, images: true },
            },
            preset: std::marker::PhantomData,
        }
    }
}

impl<P: Preset> WorldEntry for ReacherData<P> {
    const NAME: &'static str = if P::OBSTACLES { "arm-obstacles" } else { "reacher" };
    const ABOUT: &'static str = if P::OBSTACLES {
        "The reacher among 1-3 circles, its expert a cost-to-go on a joint-space lattice (beyond the paper)"
    } else {
        "The paper's 3-joint planar reacher, 64×64 top-down images (Section III-B)"
    };
    const PARAMS: &'static str = "reacher";
    const CONTINUOUS: bool = true;
    const SIM_KEY: Option<&'static str> = Some("reacher.sim.kind");
    const OBSTACLES: bool = P::OBSTACLES;
    const EPISODE_STEPS: usize = if P::OBSTACLES { 400 } else { 200 };
    const PAPER: Option<PaperTable> = if P::OBSTACLES { None } else { Some(PaperTable::III) };

    fn report_intro(expert: &str) -> String {
        if !P::OBSTACLES {
            return "Paper Section III-B, Table III".into();
        }
        format!(
            "Beyond the paper (which has no obstacles): Section III-B's reacher among circles. The expert is \
             {expert}, y holds the goal and every obstacle, and `collision %` is the share of \
             rollouts whose path touched an obstacle. Compare the image policies with `pi_mp` (the true y) and \
             `image_bc`; the paper's columns do not apply"
        )
    }

    fn image_side(&self) -> usize {
        self.reacher.image_size
    }
    fn validate_world(&self) -> Result<()> {
        self.reacher.validate()?;
        // Builds the simulator once: a missing or malformed MJCF, or MuJoCo asked of a build
        // without it, fails here, before anything is written.
        super::sim::reacher(&self.reacher)?;
        if !(self.expert_tolerance.is_finite() && self.expert_tolerance > 0.0) {
            return Err(ExperimentError::input(format!(
                "config key `expert_tolerance` = {}: expected a finite tolerance > 0 (radians)",
                self.expert_tolerance
            )));
        }
        self.planner.validate().map_err(ExperimentError::input)?;
        let space = pgvl_plan::BoxSpace::new(&self.reacher.arm.joint_limits);
        pgvl_plan::check_resolution(&space, "planner.resolution", self.planner.resolution)
            .map_err(|e| ExperimentError::input(e.to_string()))?;
        if self.planner.kind == pgvl_data::ArmPlannerKind::Lattice {
            let lattice = pgvl_plan::CostToGoConfig {
                spacing: self.planner.spacing,
                resolution: self.planner.resolution,
                penalty: self.planner.penalty,
            };
            lattice.validate(&space).map_err(|e| ExperimentError::input(format!("planner.{e}")))?;
        }
        if self.reacher.obstacles.enabled() && self.planner.margin > self.reacher.obstacles.clearance {
            return Err(ExperimentError::input(format!(
                "planner.margin = {}: expected at most reacher.obstacles.clearance = {} (the planner could not start)",
                self.planner.margin, self.reacher.obstacles.clearance
            )));
        }
        Ok(())
    }
    fn world(&self) -> Result<AnyWorld> {
        Ok(AnyWorld::Reacher(super::sim::reacher(&self.reacher)?))
    }
    fn expert(&self) -> WorldExpert {
        let tolerance = self.expert_tolerance;
        if self.reacher.obstacles.enabled() {
            WorldExpert::new::<ReacherWorld, _>(ArmPlannerExpert::new(self.planner.clone(), tolerance))
        } else {
            WorldExpert::new::<ReacherWorld, _>(StraightLineExpert { tolerance })
        }
    }
    fn world_config_json(&self) -> Result<String> {
        serde_json::to_string(&self.reacher).map_err(ExperimentError::json("world_config"))
    }

    fn reproduce_defaults(scale: Scale) -> ReproduceConfig<Self> {
        let mut c = ReproduceConfig::<Self>::default();
        // As on the grid: one "stay" step shows the policies the goal state.
        c.data.stay_steps = 1;
        // Continuous actions: every policy head regresses u (Eq. 1 and 4 as squared errors).
        c.policy.policy.head = Head::Regression;
        // As the paper (Section III-B); 900 trajectories are cheap. Among obstacles there are
        // 33 times as many, and π_mp must resolve the circles from y: three layers of 256 for 40
        // epochs (its best validation loss was still at epoch 39 of 40).
        c.policy.policy.hidden = if P::OBSTACLES { vec![256, 256, 256] } else { vec![256, 256] };
        c.policy.fit.epochs = if P::OBSTACLES { 40 } else { 100 };
        c.baseline.head = Head::Regression;
        // 64×64 images: a fourth stride-2 layer keeps the flattened features at 4×4×32.
        let encoder = EncoderConfig { channels: vec![8, 16, 32, 32], latent: 32 };
        c.autoencoder.encoder = encoder.clone();
        c.baseline.encoder = encoder;
        c.autoencoder.fit.epochs = 50; // the paper's count
        c.visuomotor.latent.epochs = 30;
        c.visuomotor.e2e.epochs = 30;
        c.baseline.fit.epochs = 30;
        if P::OBSTACLES {
            // The image policies drift into states no demonstration shows; the lattice's
            // expert labels them and the world renders them (docs/usage.md, "DAgger for the
            // image policies").
            c.dagger.rounds = 3;
        }
        if scale == Scale::Quick {
            c.data.splits.plan.episodes = if P::OBSTACLES { 500 } else { 300 };
            c.data.splits.demo.episodes = 200;
            c.data.splits.auto.images = 3000;
            c.data.splits.test.episodes = 20;
            c.policy.fit.epochs = if P::OBSTACLES { 20 } else { 30 };
            c.autoencoder.fit.epochs = 4;
            c.visuomotor.latent.epochs = 5;
            c.visuomotor.e2e.epochs = 3;
            c.baseline.fit.epochs = 3;
            if P::OBSTACLES {
                c.dagger.rounds = 1;
                c.dagger.episodes = 100;
            }
        }
        c
    }
}
