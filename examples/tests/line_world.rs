//! A world defined outside pgvl's crates (a robot on a line of cells, moving one cell at a time
//! towards its goal, with a trivial planner) goes through generation, π_mp training, evaluation
//! and a report through the public API, registered with one line.

use pgvl_data::{DatasetConfig, EpisodeSplitConfig, Expert, ImageSplitConfig, SplitsConfig, generate_all};
use pgvl_eval::{
    Policy, RolloutConfig, RolloutKind, TestTrajectory, rollout_all, summarise, trajectory_metrics,
};
use pgvl_learn::{Checkpoint, EpisodeSet, MpPolicy, PolicyTrainConfig, StageDir, train_policy};
use pgvl_world::{AnyWorld, DynWorld, SplitMix64, Step, World, WorldError, WorldSpec};
use serde::{Deserialize, Serialize};

/// The line's parameters, as the dataset's `world_config` records them.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct LineConfig {
    cells: usize,
}

/// A robot at cell `x` of `cells`, its goal at cell `y`; actions -1, 0, 1.
#[derive(Debug, Clone)]
struct LineWorld {
    cells: usize,
    x: f32,
    goal: f32,
}

impl LineWorld {
    fn new(c: LineConfig) -> Self {
        Self { cells: c.cells.max(2), x: 0.0, goal: 1.0 }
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
            name: "line",
            state_dim: 1,
            env_dim: 1,
            action_dim: 1,
            image_height: 1,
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
        let inside = |v: f32| v >= 0.0 && v < self.cells as f32;
        if x.len() != 1 || y.len() != 1 || !inside(x[0]) || !inside(y[0]) {
            return Err(WorldError::InvalidConfig {
                world: "line",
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
        image.fill(0);
        image[self.goal as usize] = 128;
        image[self.x as usize] = 255;
        Ok(())
    }
    fn robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        [x[0], 0.0]
    }
    fn success_threshold(&self) -> f64 {
        0.5
    }
}

/// The planner: one cell towards the goal, every step.
struct Towards;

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

/// π_mp behind the rollout engine's `Policy` trait.
struct PiMp(MpPolicy);

impl Policy for PiMp {
    fn needs_images(&self) -> bool {
        false
    }
    fn act(&self, x: &[f32], y: &[f32], _: &[u8]) -> Vec<f32> {
        self.0.act(x, y)
    }
}

#[test]
fn a_world_from_outside_the_library_goes_through_the_whole_pipeline() {
    // The one line that makes pgvl's readers, checkpoints and evaluation know the world.
    let registered = pgvl_world::register_world("line", |json| {
        serde_json::from_str(json)
            .map(|c| Box::new(LineWorld::new(c)) as Box<dyn DynWorld>)
            .map_err(|e| e.to_string())
    });
    assert!(registered);

    let dir = std::env::temp_dir().join(format!("pgvl-line-world-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = LineConfig { cells: 12 };
    let meta = serde_json::to_string(&config).unwrap();
    let splits = SplitsConfig {
        plan: EpisodeSplitConfig { episodes: 600, images: false },
        demo: EpisodeSplitConfig { episodes: 20, images: true },
        auto: ImageSplitConfig { images: 20 },
        test: EpisodeSplitConfig { episodes: 100, images: true },
    };
    let data = DatasetConfig { seed: 4, stay_steps: 0, splits };
    generate_all(&LineWorld::new(config), &Towards, &meta, &data, &dir, &()).unwrap();

    // Training: the dataset names its world, which the registry rebuilds (so the classification
    // head is accepted: the world's actions are discrete).
    let plan = EpisodeSet::load(&dir.join("plan.safetensors"), false).unwrap();
    assert!(plan.discrete_actions);
    let trained =
        train_policy(&plan, &PolicyTrainConfig::default(), StageDir::new(&dir.join("policy"))).unwrap();
    let checkpoint = Checkpoint::open(&trained.dir).unwrap();
    let policy = PiMp(MpPolicy::load(&checkpoint).unwrap());

    // Evaluation in the world rebuilt from the test split's metadata, as `pgvl eval` does.
    let test = EpisodeSet::load(&dir.join("test.safetensors"), true).unwrap();
    let world = AnyWorld::from_meta(&test.world, &test.world_config).unwrap();
    assert!(matches!(world, AnyWorld::Other(_)));
    let tests = TestTrajectory::from_columns((&test.x, &test.u, &test.y), (1, 1, 1), &test.offsets);
    let rollouts =
        rollout_all(&world, &policy, &tests, &|i| tests[i].len(1), &RolloutConfig::default()).unwrap();
    let metrics: Vec<_> = rollouts
        .iter()
        .zip(&tests)
        .map(|(r, t)| {
            trajectory_metrics(r, t, 1, 1, world.spec().discrete_actions, world.success_threshold())
        })
        .collect();
    let s = summarise("pi_mp", RolloutKind::Exact, &metrics);
    let report = format!(
        "| method | success | accuracy | worst goal deviation |\n|---|---|---|---|\n| {} | {:.1} % | {:.2} % | {:.2} |\n",
        s.name,
        100.0 * s.success_rate,
        100.0 * s.policy_accuracy_avg.unwrap_or(0.0),
        s.goal_deviation_worst
    );
    std::fs::write(dir.join("report.md"), &report).unwrap();
    println!("{report}");
    assert!(s.success_rate >= 0.99, "{report}");
    std::fs::remove_dir_all(&dir).unwrap();
}
