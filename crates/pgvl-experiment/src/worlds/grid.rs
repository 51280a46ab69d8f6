//! The grid (Section III-A, Table II) and the grid among rectangles.

use pgvl_data::{GreedyGridExpert, GridAStarExpert, GridPlannerConfig, SplitsConfig};
use pgvl_world::{AnyWorld, GridConfig, GridObstacleConfig, GridWorld};

use super::{Paper, Preset, WithObstacles, WorldEntry, WorldExpert};
use crate::settings::{PaperTable, ReproduceConfig, Scale};
use crate::{ExperimentError, Result};

crate::generate_config! {
    /// The full, resolved configuration of `pgvl generate grid` (`OBSTACLES = false`) and of
    /// `pgvl generate grid-obstacles` (`true`: the same grid with blocked rectangles by default),
    /// saved as `config.json`. The expert is the paper's greedy planner on a free grid and A* when
    /// the grid has obstacles (both give shortest paths; the greedy one keeps the paper's datasets).
    pub struct GridData<P: Preset> {
        /// The world's parameters (`grid.obstacles`: the blocked rectangles).
        pub grid: GridConfig,
        /// The A* expert's settings (read only when the grid has obstacles).
        pub planner: GridPlannerConfig,
    }
}

/// `pgvl generate grid`'s config: the paper's grid.
pub type GridGenerateConfig = GridData<Paper>;
/// `pgvl generate grid-obstacles`'s config: 1-3 blocked rectangles, every straight path blocked.
pub type GridObstaclesGenerateConfig = GridData<WithObstacles>;

impl<P: Preset> Default for GridData<P> {
    fn default() -> Self {
        let obstacles = if P::OBSTACLES {
            GridObstacleConfig { count: [1, 3], size: [3, 8], detour: true }
        } else {
            GridObstacleConfig::default()
        };
        Self {
            world: Self::NAME.into(),
            seed: 0,
            stay_steps: 0,
            grid: GridConfig { obstacles, ..GridConfig::default() },
            planner: GridPlannerConfig::default(),
            splits: if P::OBSTACLES {
                // Planning is cheap and π_mp sees no images: five times the paper's planner data
                // is what lets it read the rectangles to the cell (docs/results.md has the
                // collision rates with less data and smaller networks).
                let mut s = SplitsConfig::default();
                s.plan.episodes = 50_000;
                s
            } else {
                SplitsConfig::default()
            },
            preset: std::marker::PhantomData,
        }
    }
}

impl<P: Preset> WorldEntry for GridData<P> {
    const NAME: &'static str = if P::OBSTACLES { "grid-obstacles" } else { "grid" };
    const ABOUT: &'static str = if P::OBSTACLES {
        "The grid with 1-3 blocked rectangles, its expert A* (beyond the paper)"
    } else {
        "The paper's 32×32 grid with a point robot (Section III-A)"
    };
    const PARAMS: &'static str = "grid";
    const CONTINUOUS: bool = false;
    const SIM_KEY: Option<&'static str> = None;
    const OBSTACLES: bool = P::OBSTACLES;
    const BENCH_IMAGES: usize = 400_000;
    const EPISODE_STEPS: usize = if P::OBSTACLES { 200 } else { 100 };
    const PAPER: Option<PaperTable> = if P::OBSTACLES { None } else { Some(PaperTable::II) };

    fn report_intro(expert: &str) -> String {
        if !P::OBSTACLES {
            return "Paper Section III-A, Table II".into();
        }
        format!(
            "Beyond the paper (which has no obstacles): Section III-A's grid with blocked rectangles. The expert is \
             {expert}, y holds the goal and every rectangle, and \
             `collision %` is the share of rollouts that entered a blocked cell. Compare the image policies with \
             `pi_mp` (the true y) and `image_bc`; the paper's columns do not apply"
        )
    }

    fn validate_world(&self) -> Result<()> {
        // Building the world also checks that its obstacle ranges leave free starts and goals.
        GridWorld::new(self.grid.clone())?;
        self.planner.validate().map_err(ExperimentError::input)?;
        Ok(())
    }
    fn image_side(&self) -> usize {
        self.grid.size
    }
    fn world(&self) -> Result<AnyWorld> {
        Ok(AnyWorld::Grid(GridWorld::new(self.grid.clone())?))
    }
    fn expert(&self) -> WorldExpert {
        if self.grid.obstacles.enabled() {
            WorldExpert::new::<GridWorld, _>(GridAStarExpert { planner: self.planner })
        } else {
            WorldExpert::new::<GridWorld, _>(GreedyGridExpert)
        }
    }
    fn world_config_json(&self) -> Result<String> {
        serde_json::to_string(&self.grid).map_err(ExperimentError::json("world_config"))
    }

    fn reproduce_defaults(scale: Scale) -> ReproduceConfig<Self> {
        let mut c = ReproduceConfig::<Self>::default();
        // One "stay" step at the goal per trajectory: without it no policy ever sees the robot
        // on its goal, and the fixed-horizon rollouts wander off it (docs/results.md). The
        // paper's 130,000 steps become 140,000.
        c.data.stay_steps = 1;
        // The Latent variants read the frozen autoencoder's latent alone, so it is trained until
        // its loss stops falling, not for 30 epochs (docs/results.md).
        c.autoencoder.fit.epochs = 100;
        if !P::OBSTACLES && scale == Scale::Paper {
            // f_latent on the frozen latents overfits early at 3e-3 for 30 epochs and then
            // freezes on a wrong "stay"; a lower rate for longer does better on every seed
            // (docs/results.md, "Why the Latent variants fail").
            c.visuomotor.latent.lr = 1e-3;
            c.visuomotor.latent.epochs = 60;
        }
        if P::OBSTACLES {
            // Among rectangles π_mp must tell which neighbouring cell is blocked from y to the
            // cell: three layers of 256 on 50,000 planner trajectories, for 15 epochs.
            c.policy.policy.hidden = vec![256, 256, 256];
            c.policy.fit.epochs = 15;
            // The image policies drift into states no demonstration shows; the A* expert
            // labels them and the world renders them (docs/usage.md, "DAgger for the image
            // policies").
            c.dagger.rounds = 3;
        }
        if scale == Scale::Quick {
            c.data.splits.plan.episodes = 2000;
            c.data.splits.demo.episodes = 1000;
            c.data.splits.auto.images = 5000;
            c.data.splits.test.episodes = 100;
            c.policy.fit.epochs = 15;
            c.autoencoder.fit.epochs = 15; // it leaves the mean-image plateau after ~300 steps
            c.visuomotor.latent.epochs = 10;
            c.visuomotor.e2e.epochs = 4;
            c.baseline.fit.epochs = 4;
            if P::OBSTACLES {
                c.dagger.rounds = 1;
                c.dagger.episodes = 100;
            }
        }
        c
    }
}
