//! A world defined outside pgvl's crates, as a plug-in: a robot on a line of cells moving one
//! cell at a time towards its goal, with a trivial planner. This file is all of it: the world
//! ([`LineWorld`], a [`World`]), its expert ([`Towards`]), its `generate` config ([`LineData`],
//! declared with [`pgvl_experiment::generate_config!`]) and its entry ([`WorldEntry`]). One line
//! registers it ([`register`]); `pgvl-line`, the `pgvl` command line with this world added, is
//! the four lines of `pgvl_line.rs`.

use pgvl_data::{EpisodeSplitConfig, Expert, ImageSplitConfig, SplitsConfig};
use pgvl_experiment::reproduce::{ReproduceConfig, Scale};
use pgvl_experiment::{ExperimentError, WorldEntry, WorldExpert};
use pgvl_world::{AnyWorld, Bounds, Layout, SplitMix64, Step, World, WorldError, WorldSpec};
use serde::{Deserialize, Serialize};

/// The line's parameters, as the datasets' `world_config` records them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LineConfig {
    /// Cells on the line, and the side of the square image.
    pub cells: usize,
}

impl Default for LineConfig {
    fn default() -> Self {
        Self { cells: 16 }
    }
}

/// A robot at cell `x` of `cells`, its goal at cell `y`; actions -1, 0, 1. The image is
/// `cells × cells`: the robot's column lit in the top half, the goal's in the bottom half.
#[derive(Debug, Clone)]
pub struct LineWorld {
    cells: usize,
    x: f32,
    goal: f32,
}

impl LineWorld {
    /// The world's name in configs and dataset metadata.
    pub const NAME: &'static str = "line";

    /// The line of `c`; fewer than 4 or more than 256 cells are refused.
    pub fn new(c: LineConfig) -> pgvl_world::Result<Self> {
        if !(4..=256).contains(&c.cells) {
            return Err(WorldError::InvalidConfig {
                world: Self::NAME,
                field: "cells",
                value: c.cells.to_string(),
                expected: "4 to 256 cells".into(),
            });
        }
        Ok(Self { cells: c.cells, x: 0.0, goal: 1.0 })
    }

    fn draw(&mut self, seed: u64, distinct: bool) {
        let mut rng = SplitMix64::new(seed);
        self.x = rng.below(self.cells as u64) as f32;
        loop {
            self.goal = rng.below(self.cells as u64) as f32;
            if !distinct || self.goal != self.x {
                break;
            }
        }
    }
}

impl World for LineWorld {
    fn spec(&self) -> WorldSpec {
        WorldSpec {
            name: Self::NAME,
            state_dim: 1,
            env_dim: 1,
            action_dim: 1,
            image_height: self.cells,
            image_width: self.cells,
            discrete_actions: true,
        }
    }
    fn reset(&mut self, seed: u64) -> pgvl_world::Result<()> {
        self.draw(seed, true);
        Ok(())
    }
    fn sample_scene(&mut self, seed: u64) {
        self.draw(seed, false);
    }
    fn set_state(&mut self, x: &[f32], y: &[f32]) -> pgvl_world::Result<()> {
        let inside = |v: f32| v >= 0.0 && v < self.cells as f32 && v.fract() == 0.0;
        if x.len() != 1 || y.len() != 1 || !inside(x[0]) || !inside(y[0]) {
            return Err(WorldError::InvalidConfig {
                world: Self::NAME,
                field: "state",
                value: format!("{x:?} {y:?}"),
                expected: format!("one cell in 0..{} each", self.cells),
            });
        }
        (self.x, self.goal) = (x[0], y[0]);
        Ok(())
    }
    fn x(&self) -> Vec<f32> {
        vec![self.x]
    }
    fn y(&self) -> Vec<f32> {
        vec![self.goal]
    }
    fn step(&mut self, u: &[f32]) -> pgvl_world::Result<Step> {
        let to = self.x + u[0].round().clamp(-1.0, 1.0);
        let refused = to < 0.0 || to >= self.cells as f32;
        if !refused {
            self.x = to;
        }
        Ok(Step { x: vec![self.x], done: self.at_goal(), refused, collided: false })
    }
    fn at_goal(&self) -> bool {
        self.x == self.goal
    }
    fn render(&self, image: &mut [u8]) -> pgvl_world::Result<()> {
        let n = self.cells;
        image.fill(0);
        for row in 0..n {
            let (column, value) = if row < n / 2 { (self.x, 255) } else { (self.goal, 128) };
            image[row * n + column as usize] = value;
        }
        Ok(())
    }
    fn robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        [x[0], (self.cells / 4) as f32]
    }
    fn success_threshold(&self) -> f64 {
        0.5
    }
    fn layout(&self) -> Layout {
        let cells = Bounds::uniform(1, 0.0, (self.cells - 1) as f32);
        Layout {
            goal_dim: 1,
            slot_width: 0,
            x: cells.clone(),
            goal: cells,
            slot: Bounds::open(0),
            max_step: None,
        }
    }
}

/// The planner: one cell towards the goal, every step.
#[derive(Debug, Clone, Copy)]
pub struct Towards;

impl Expert<LineWorld> for Towards {
    type Episode = ();
    fn name(&self) -> &'static str {
        "towards"
    }
    fn begin(&self, _: &LineWorld, _: u64) -> Result<(), String> {
        Ok(())
    }
    fn next(&self, _: &mut (), w: &LineWorld) -> Option<Vec<f32>> {
        (!w.at_goal()).then(|| vec![(w.goal - w.x).signum()])
    }
}

pgvl_experiment::generate_config! {
    /// `pgvl-line generate line`'s config, saved as `config.json`.
    pub struct LineData {
        /// The line's parameters.
        pub line: LineConfig,
    }
}

impl Default for LineData {
    fn default() -> Self {
        let episodes = |episodes, images| EpisodeSplitConfig { episodes, images };
        Self {
            world: Self::NAME.into(),
            seed: 0,
            stay_steps: 0,
            line: LineConfig::default(),
            splits: SplitsConfig {
                plan: episodes(2000, false),
                demo: episodes(200, true),
                auto: ImageSplitConfig { images: 2000 },
                test: episodes(100, true),
            },
        }
    }
}

impl WorldEntry for LineData {
    const NAME: &'static str = LineWorld::NAME;
    const ABOUT: &'static str = "A robot on a line of cells (a world defined outside pgvl's crates)";
    const CONTINUOUS: bool = false;
    const PARAMS: &'static str = "line";
    const SIM_KEY: Option<&'static str> = None;
    const EPISODE_STEPS: usize = 64;

    fn validate_world(&self) -> pgvl_experiment::Result<()> {
        LineWorld::new(self.line.clone())?;
        Ok(())
    }
    fn image_side(&self) -> usize {
        self.line.cells
    }
    fn world(&self) -> pgvl_experiment::Result<AnyWorld> {
        Ok(AnyWorld::Other(Box::new(LineWorld::new(self.line.clone())?)))
    }
    fn expert(&self) -> WorldExpert {
        WorldExpert::new::<LineWorld, _>(Towards)
    }
    fn world_config_json(&self) -> pgvl_experiment::Result<String> {
        serde_json::to_string(&self.line).map_err(ExperimentError::json("world_config"))
    }
    fn reproduce_defaults(scale: Scale) -> ReproduceConfig<Self> {
        let mut c = ReproduceConfig::<Self>::default();
        c.data.stay_steps = 1;
        // 16×16 images: two stride-2 layers leave 4×4 features.
        c.autoencoder.encoder.channels = vec![8, 16];
        c.baseline.encoder.channels = vec![8, 16];
        let epochs = if scale == Scale::Quick { 3 } else { 10 };
        c.policy.fit.epochs = 20;
        c.autoencoder.fit.epochs = epochs;
        c.visuomotor.latent.epochs = epochs;
        c.visuomotor.e2e.epochs = epochs;
        c.baseline.fit.epochs = epochs;
        if scale == Scale::Quick {
            c.data.splits.plan.episodes = 1000;
            c.data.splits.demo.episodes = 60;
            c.data.splits.auto.images = 300;
            c.data.splits.test.episodes = 20;
        }
        c
    }
}

/// Adds the line world to pgvl's list of worlds: the one line a program needs.
pub fn register() -> pgvl_experiment::Result<()> {
    pgvl_experiment::register::<LineData>()
}
