//! The grid's planner datasets generated, π_mp(x, y) trained on them (Eq. 1) and rolled out
//! from every test trajectory, scored with the paper's metrics: the library's whole
//! low-dimensional path in a few dozen lines.
//!
//! `cargo run --release -p pgvl-examples --example grid_policy [OUT_DIR]`

use pgvl_data::{
    DatasetConfig, EpisodeSplitConfig, GreedyGridExpert, ImageSplitConfig, SplitsConfig, generate_all,
};
use pgvl_eval::{
    Policy, RolloutConfig, RolloutKind, TestTrajectory, rollout_all, summarise, trajectory_metrics,
};
use pgvl_learn::{EpisodeSet, MpPolicy, PolicyTrainConfig, StageDir, train_policy};
use pgvl_world::{GridConfig, GridWorld, World};

/// π_mp behind the rollout engine's `Policy` trait: it sees the true environment state y.
struct PiMp(MpPolicy);

impl Policy for PiMp {
    fn needs_images(&self) -> bool {
        false
    }
    fn act(&self, x: &[f32], y: &[f32], _images: &[u8]) -> Vec<f32> {
        self.0.act(x, y)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir =
        std::env::args().nth(1).map_or_else(|| std::env::temp_dir().join("pgvl-grid-policy"), Into::into);
    std::fs::create_dir_all(&dir)?;

    // 1. Datasets: the paper's grid, the greedy planner as the expert, small splits.
    let world_config = GridConfig::default();
    let world = GridWorld::new(world_config.clone())?;
    let splits = SplitsConfig {
        plan: EpisodeSplitConfig { episodes: 2_000, images: false },
        demo: EpisodeSplitConfig { episodes: 10, images: true },
        auto: ImageSplitConfig { images: 10 },
        test: EpisodeSplitConfig { episodes: 200, images: false },
    };
    let data = DatasetConfig { seed: 0, stay_steps: 0, splits };
    let report =
        generate_all(&world, &GreedyGridExpert, &serde_json::to_string(&world_config)?, &data, &dir, &())?;
    println!(
        "generated {} steps into {}",
        report.splits.iter().map(|s| s.steps).sum::<usize>(),
        dir.display()
    );

    // 2. π_mp cloned from the planner's trajectories, with the default config.
    let plan = EpisodeSet::load(&dir.join("plan.safetensors"), false)?;
    let checkpoint = train_policy(&plan, &PolicyTrainConfig::default(), StageDir::new(&dir.join("policy")))?;
    let policy = PiMp(MpPolicy::load(&checkpoint)?);

    // 3. Rollouts from every test trajectory's start, as long as the planner's trajectory.
    let test = EpisodeSet::load(&dir.join("test.safetensors"), false)?;
    let tests =
        TestTrajectory::from_columns((&test.x, &test.u, &test.y), (test.dx, test.du, test.dy), &test.offsets);
    let rollouts =
        rollout_all(&world, &policy, &tests, &|i| tests[i].len(test.du), &RolloutConfig::default())?;
    let (discrete, threshold) = (world.spec().discrete_actions, world.success_threshold());
    let metrics: Vec<_> = rollouts
        .iter()
        .zip(&tests)
        .map(|(r, t)| trajectory_metrics(r, t, test.dx, test.du, discrete, threshold))
        .collect();
    let s = summarise("pi_mp", RolloutKind::Exact, &metrics);
    println!(
        "pi_mp on {} test trajectories: success {:.1} %, goal deviation avg {:.3} worst {:.3} cells",
        tests.len(),
        100.0 * s.success_rate,
        s.goal_deviation_avg,
        s.goal_deviation_worst
    );
    Ok(())
}
