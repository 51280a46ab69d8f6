//! `pgvl generate <world>`: the datasets of one world.

use std::path::Path;

use anyhow::Context;
use pgvl_data::{
    ArmPlannerConfig, ArmPlannerExpert, DatasetConfig, EpisodeSplitConfig, GenerateReport, GreedyGridExpert,
    GridAStarExpert, ImageSplitConfig, SplitsConfig, StraightLineExpert, generate_all,
};
use pgvl_world::{ArmObstacleConfig, GridConfig, GridObstacleConfig, GridWorld, ReacherConfig};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::output::{OutKind, OutPath, Staging, write_atomic};
use crate::progress::Bar;
use crate::{BadInput, GenerateArgs, WorldName, config};

/// Which of a world's two presets a config is: the paper's world, or the same world with
/// obstacles by default (beyond the paper).
pub(crate) trait Preset: std::fmt::Debug + Clone + Send + Sync + 'static {
    /// Whether obstacles are on by default.
    const OBSTACLES: bool;
}

/// The paper's world, no obstacles.
#[derive(Debug, Clone)]
pub(crate) struct Paper;
impl Preset for Paper {
    const OBSTACLES: bool = false;
}

/// The world with obstacles.
#[derive(Debug, Clone)]
pub(crate) struct WithObstacles;
impl Preset for WithObstacles {
    const OBSTACLES: bool = true;
}

/// The full, resolved configuration of `pgvl generate grid` (`OBSTACLES = false`) and of
/// `pgvl generate grid-obstacles` (`true`: the same grid with blocked rectangles by default),
/// saved as `config.json`. The expert is the paper's greedy planner on a free grid and A* when
/// the grid has obstacles (both give shortest paths; the greedy one keeps the paper's datasets).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, bound = "")]
pub(crate) struct GridData<P: Preset> {
    /// Always the world's name (`grid`, `grid-obstacles`), so that a saved `config.json` says
    /// what it configures.
    pub(crate) world: String,
    /// The master seed.
    pub(crate) seed: u64,
    /// "Stay" steps appended at the goal to every trajectory (see `DatasetConfig::stay_steps`).
    pub(crate) stay_steps: usize,
    /// The world's parameters (`grid.obstacles`: the blocked rectangles).
    pub(crate) grid: GridConfig,
    /// The split sizes.
    pub(crate) splits: SplitsConfig,
    #[serde(skip)]
    preset: std::marker::PhantomData<P>,
}

/// `pgvl generate grid`'s config: the paper's grid.
pub(crate) type GridGenerateConfig = GridData<Paper>;
/// `pgvl generate grid-obstacles`'s config: 1-3 blocked rectangles, every straight path blocked.
pub(crate) type GridObstaclesGenerateConfig = GridData<WithObstacles>;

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
            splits: SplitsConfig::default(),
            preset: std::marker::PhantomData,
        }
    }
}

/// A world's `generate` config: what `pgvl generate <world>` and `pgvl reproduce <world>` need.
pub(crate) trait WorldData: Serialize + DeserializeOwned + Default + Clone + Send + Sync {
    /// The world's name on the command line and in datasets.
    const NAME: &'static str;
    /// Whether the world's actions and goal deviations are continuous (the reacher: Table III,
    /// radians) rather than grid moves and cells (Table II).
    const CONTINUOUS: bool;
    /// The config key that `--sim` sets, for worlds with a choice of simulator.
    const SIM_KEY: Option<&'static str>;
    /// Whether the world has obstacles (reports then lead with the collision rate).
    const OBSTACLES: bool = false;

    /// `--sim`'s `key=value` override under `prefix` (`""` or `"data."`), or an error for a
    /// world without a choice of simulator.
    fn sim_set(sim: crate::SimName, prefix: &str) -> Result<String, BadInput> {
        match Self::SIM_KEY {
            Some(key) => Ok(format!("{prefix}{key}=\"{}\"", sim.name())),
            None => Err(BadInput(format!(
                "--sim: only the reacher has a choice of simulator, not `{}`",
                Self::NAME
            ))),
        }
    }
    /// The `world` key of the config.
    fn world_key(&self) -> &str;
    /// Checks the world's own parameters.
    fn validate_world(&self) -> anyhow::Result<()>;
    /// The dataset part of the config.
    fn dataset(&self) -> DatasetConfig;
    /// The side of the world's square images, in pixels.
    fn image_side(&self) -> usize;
    /// Generates every split into `dir` (which must exist).
    fn generate(&self, dir: &Path, progress: &dyn pgvl_data::Progress) -> anyhow::Result<GenerateReport>;

    /// Resolves and validates the config from the command line's layers.
    fn resolve(file: Option<&Path>, sets: &[String], seed: Option<u64>) -> anyhow::Result<Self> {
        let cfg: Self = config::resolve(file, sets, seed)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks the `world` key, the world and the dataset sizes.
    fn validate(&self) -> anyhow::Result<()> {
        if self.world_key() != Self::NAME {
            return Err(BadInput(format!(
                "config key `world` = \"{}\": expected \"{}\" for `pgvl generate {}`",
                self.world_key(),
                Self::NAME,
                Self::NAME
            ))
            .into());
        }
        self.validate_world()?;
        self.dataset().validate()?;
        Ok(())
    }
}

impl<P: Preset> WorldData for GridData<P> {
    const NAME: &'static str = if P::OBSTACLES { "grid-obstacles" } else { "grid" };
    const CONTINUOUS: bool = false;
    const SIM_KEY: Option<&'static str> = None;
    const OBSTACLES: bool = P::OBSTACLES;
    fn world_key(&self) -> &str {
        &self.world
    }
    fn validate_world(&self) -> anyhow::Result<()> {
        // Building the world also checks that its obstacle ranges leave free starts and goals.
        GridWorld::new(self.grid.clone())?;
        Ok(())
    }
    fn image_side(&self) -> usize {
        self.grid.size
    }
    fn dataset(&self) -> DatasetConfig {
        DatasetConfig { seed: self.seed, stay_steps: self.stay_steps, splits: self.splits.clone() }
    }
    fn generate(&self, dir: &Path, progress: &dyn pgvl_data::Progress) -> anyhow::Result<GenerateReport> {
        let world = GridWorld::new(self.grid.clone())?;
        let world_meta = serde_json::to_string(&self.grid)?;
        let d = self.dataset();
        Ok(if self.grid.obstacles.enabled() {
            generate_all(&world, &GridAStarExpert, &world_meta, &d, dir, progress)?
        } else {
            generate_all(&world, &GreedyGridExpert, &world_meta, &d, dir, progress)?
        })
    }
}

/// The full, resolved configuration of `pgvl generate reacher` (`OBSTACLES = false`) and of
/// `pgvl generate arm-obstacles` (`true`: the reacher among circles by default), saved as
/// `config.json`. The expert is the paper's straight-line planner when the arm has no obstacles
/// and RRT-Connect with shortcutting (`planner`) when it has.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, bound = "")]
pub(crate) struct ReacherData<P: Preset> {
    /// Always the world's name (`reacher`, `arm-obstacles`), so that a saved `config.json` says
    /// what it configures.
    pub(crate) world: String,
    /// The master seed.
    pub(crate) seed: u64,
    /// "Stay" steps appended at the goal to every trajectory (see `DatasetConfig::stay_steps`).
    pub(crate) stay_steps: usize,
    /// The world's parameters, the dataset variant (`reacher.task`), the simulator and the
    /// obstacles (`reacher.obstacles`).
    pub(crate) reacher: ReacherConfig,
    /// The expert's planner among obstacles (unused without them).
    pub(crate) planner: ArmPlannerConfig,
    /// The expert stops once every joint is within this many radians of the goal (and counts a
    /// waypoint of its path as reached the same way).
    pub(crate) expert_tolerance: f64,
    /// The split sizes. Default: the paper's 900 plan and demo trajectories, 100,000
    /// autoencoder images and 100 test trajectories (Section III-B); among obstacles 10,000
    /// planner trajectories (planning is cheap and π_mp sees no images: PGVL's point).
    pub(crate) splits: SplitsConfig,
    #[serde(skip)]
    preset: std::marker::PhantomData<P>,
}

/// `pgvl generate reacher`'s config: the paper's reacher.
pub(crate) type ReacherGenerateConfig = ReacherData<Paper>;
/// `pgvl generate arm-obstacles`'s config: the reacher among 1-3 circles, every straight motion
/// blocked.
pub(crate) type ArmObstaclesGenerateConfig = ReacherData<WithObstacles>;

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
            planner: ArmPlannerConfig::default(),
            expert_tolerance: StraightLineExpert::default().tolerance,
            splits: SplitsConfig {
                plan: EpisodeSplitConfig { episodes: if P::OBSTACLES { 10_000 } else { 900 }, images: false },
                demo: EpisodeSplitConfig { episodes: 900, images: true },
                auto: ImageSplitConfig { images: 100_000 },
                test: EpisodeSplitConfig { episodes: 100, images: true },
            },
            preset: std::marker::PhantomData,
        }
    }
}

impl<P: Preset> WorldData for ReacherData<P> {
    const NAME: &'static str = if P::OBSTACLES { "arm-obstacles" } else { "reacher" };
    const CONTINUOUS: bool = true;
    const SIM_KEY: Option<&'static str> = Some("reacher.sim.kind");
    const OBSTACLES: bool = P::OBSTACLES;
    fn world_key(&self) -> &str {
        &self.world
    }
    fn image_side(&self) -> usize {
        self.reacher.image_size
    }
    fn validate_world(&self) -> anyhow::Result<()> {
        self.reacher.validate()?;
        // Builds the simulator once: a missing or malformed MJCF, or MuJoCo asked of a build
        // without it, fails here, before anything is written.
        crate::world::reacher(&self.reacher)?;
        if !(self.expert_tolerance.is_finite() && self.expert_tolerance > 0.0) {
            return Err(BadInput(format!(
                "config key `expert_tolerance` = {}: expected a finite tolerance > 0 (radians)",
                self.expert_tolerance
            ))
            .into());
        }
        self.planner.validate().map_err(BadInput)?;
        let space = pgvl_plan::BoxSpace::new(&self.reacher.arm.joint_limits);
        pgvl_plan::check_resolution(&space, "planner.resolution", self.planner.resolution)
            .map_err(|e| BadInput(e.to_string()))?;
        if self.reacher.obstacles.enabled() && self.planner.margin > self.reacher.obstacles.clearance {
            return Err(BadInput(format!(
                "planner.margin = {}: expected at most reacher.obstacles.clearance = {} (the planner could not start)",
                self.planner.margin, self.reacher.obstacles.clearance
            ))
            .into());
        }
        Ok(())
    }
    fn dataset(&self) -> DatasetConfig {
        DatasetConfig { seed: self.seed, stay_steps: self.stay_steps, splits: self.splits.clone() }
    }
    fn generate(&self, dir: &Path, progress: &dyn pgvl_data::Progress) -> anyhow::Result<GenerateReport> {
        let world = crate::world::reacher(&self.reacher)?;
        let world_meta = serde_json::to_string(&self.reacher)?;
        let d = self.dataset();
        let tolerance = self.expert_tolerance;
        Ok(if self.reacher.obstacles.enabled() {
            let expert = ArmPlannerExpert { planner: self.planner.clone(), tolerance };
            generate_all(&world, &expert, &world_meta, &d, dir, progress)?
        } else {
            generate_all(&world, &StraightLineExpert { tolerance }, &world_meta, &d, dir, progress)?
        })
    }
}

/// What is worth saying about a split beyond its sizes: expert steps that touched an obstacle,
/// episodes redrawn because the planner found no path.
fn split_notes(s: &pgvl_data::SplitReport) -> String {
    let mut notes = Vec::new();
    if s.redraws > 0 {
        notes.push(format!("{} episodes redrawn, the planner finding no path", s.redraws));
    }
    if s.collisions > 0 {
        notes.push(format!("{} expert steps touched an obstacle", s.collisions));
    }
    if notes.is_empty() { String::new() } else { format!("  ({})", notes.join("; ")) }
}

/// Runs `pgvl generate`.
pub(crate) fn run(args: GenerateArgs, quiet: bool) -> anyhow::Result<()> {
    match args.world {
        WorldName::Grid => run_world::<GridGenerateConfig>(args, quiet),
        WorldName::Reacher => run_world::<ReacherGenerateConfig>(args, quiet),
        WorldName::ArmObstacles => run_world::<ArmObstaclesGenerateConfig>(args, quiet),
        WorldName::GridObstacles => run_world::<GridObstaclesGenerateConfig>(args, quiet),
    }
}

fn run_world<C: WorldData>(args: GenerateArgs, quiet: bool) -> anyhow::Result<()> {
    let mut sets = args.layers.sets.clone();
    if let Some(sim) = args.sim {
        sets.push(C::sim_set(sim, "")?);
    }
    let cfg = C::resolve(args.layers.config.as_deref(), &sets, args.seed)?;
    if args.print_config {
        print!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let config_input = args.layers.config.as_deref().map(|c| ("--config", c));
    let out = OutPath::claim("--out", &args.out, OutKind::Folder, config_input.as_slice(), args.force)?;
    let staging = Staging::new(&out)?;
    let report = {
        let bar = Bar::new(quiet);
        cfg.generate(staging.path(), &bar)?
    };
    let json = serde_json::to_string_pretty(&cfg)? + "\n";
    write_atomic(&staging.path().join("config.json"), json.as_bytes()).context("writing config.json")?;
    staging.commit().with_context(|| format!("moving the outputs into {}", args.out.display()))?;

    if !quiet {
        for s in &report.splits {
            eprintln!(
                "  {:<5} {:>7} episodes {:>8} {} {:>8.1} MB {:>7.3} s{}",
                s.split,
                s.episodes,
                s.steps,
                if s.episodes == 0 { "images" } else { "steps " },
                s.bytes as f64 / 1e6,
                s.seconds,
                split_notes(s)
            );
        }
    }
    let episodes: usize = report.splits.iter().map(|s| s.episodes).sum();
    let steps: usize = report.splits.iter().filter(|s| s.episodes > 0).map(|s| s.steps).sum();
    let images: usize = report.splits.iter().filter(|s| s.episodes == 0).map(|s| s.steps).sum();
    let bytes: u64 = report.splits.iter().map(|s| s.bytes).sum();
    println!(
        "generated {} datasets in {}: {episodes} episodes, {steps} steps, {images} autoencoder images; {} files ({:.1} MB) in {:.2} s",
        C::NAME,
        args.out.display(),
        report.splits.len() + 1,
        bytes as f64 / 1e6,
        report.seconds
    );
    Ok(())
}
