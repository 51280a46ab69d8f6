//! Evaluation: roll a trained policy out in the world from every test trajectory and score it
//! with the paper's metrics (`pgvl eval`, and every method of `pgvl reproduce`).

use pgvl_eval::{
    MethodSummary, Policy, RolloutConfig, RolloutKind, TestTrajectory, arrival, clean_success_rate,
    end_states, rollout_all, summarise, trajectory_metrics,
};
use pgvl_learn::{Checkpoint, CheckpointKind, EpisodeSet, ImagePolicyRunner, MpPolicy};
use pgvl_world::World;
use serde::Serialize;

use crate::{ExperimentError, Result};

/// A trained policy behind `pgvl_eval::Policy`.
pub enum Trained {
    /// π_mp, which sees the true y.
    Mp(Box<MpPolicy>),
    /// An image policy (visuomotor variant or baseline).
    Image(Box<ImagePolicyRunner>),
}

impl Policy for Trained {
    fn needs_images(&self) -> bool {
        matches!(self, Self::Image(_))
    }
    fn act(&self, x: &[f32], y: &[f32], images: &[u8]) -> Vec<f32> {
        match self {
            Self::Mp(p) => p.act(x, y),
            Self::Image(p) => p.act(x, images),
        }
    }
}

impl Trained {
    /// Loads any policy checkpoint.
    pub fn load(ckpt: &Checkpoint) -> Result<Self> {
        Ok(match ckpt.config.kind() {
            CheckpointKind::Policy => Self::Mp(Box::new(MpPolicy::load(ckpt)?)),
            CheckpointKind::Autoencoder => {
                return Err(ExperimentError::input(format!(
                    "--checkpoint {}: an autoencoder is not a policy (evaluate π_mp, a visuomotor variant or a baseline)",
                    ckpt.dir.display()
                )));
            }
            _ => Self::Image(Box::new(ImagePolicyRunner::load(ckpt)?)),
        })
    }
}

/// The method name of a checkpoint in results (`pi_mp`, `finetune_y`, `image_bc`, ...).
pub fn method_name(ckpt: &Checkpoint) -> String {
    match ckpt.config.kind() {
        CheckpointKind::Policy => "pi_mp".into(),
        CheckpointKind::EnvDecoder => "env_decoder".into(),
        CheckpointKind::ImageBc => "image_bc".into(),
        CheckpointKind::Autoencoder => "autoencoder".into(),
        CheckpointKind::Visuomotor => ckpt.config.variant.clone().unwrap_or_default().replace('/', "_"),
    }
}

/// The test trajectories of an episode split.
pub fn test_trajectories(set: &EpisodeSet) -> Vec<TestTrajectory> {
    TestTrajectory::from_columns((&set.x, &set.u, &set.y), (set.dx, set.du, set.dy), &set.offsets)
}

/// The longest rollout `--horizon` may ask for.
pub const MAX_HORIZON: usize = 100_000;

/// Everything `pgvl eval` writes.
#[derive(Debug, Serialize)]
pub struct EvalReport {
    /// The world's name.
    pub world: String,
    /// The checkpoint's folder.
    pub checkpoint: String,
    /// The test split's file.
    pub data: String,
    /// The fixed rollout length of the `horizon` rollouts.
    pub horizon: usize,
    /// A rollout succeeds when it ends this close to its goal (cells or radians).
    pub success_threshold: f64,
    /// The summary of the `exact` and of the `horizon` rollouts.
    pub methods: Vec<MethodSummary>,
    /// Per trajectory and rollout kind, for finding and showing worst cases.
    pub per_trajectory: Vec<PerTrajectory>,
}

/// One trajectory's metrics for both rollout lengths.
#[derive(Debug, Serialize)]
pub struct PerTrajectory {
    /// The test episode.
    pub episode: usize,
    /// Its length in steps.
    pub length: usize,
    /// The metrics of the rollout as long as the trajectory.
    pub exact: pgvl_eval::TrajectoryMetrics,
    /// The metrics of the fixed-horizon rollout.
    pub horizon: pgvl_eval::TrajectoryMetrics,
}

/// Evaluates `ckpt` on the episode split `test`.
pub fn evaluate(ckpt: &Checkpoint, test: &EpisodeSet, cfg: &RolloutConfig) -> Result<EvalReport> {
    if test.world != ckpt.config.world {
        return Err(ExperimentError::input(format!(
            "--data {}: a `{}` dataset, but the checkpoint was trained on `{}`",
            test.path.display(),
            test.world,
            ckpt.config.world
        )));
    }
    let world = crate::worlds::of_dataset(test)?;
    let d = ckpt.config.dims;
    if (test.dx, test.du, test.dy) != (d.dx, d.du, d.dy) {
        return Err(ExperimentError::input(format!(
            "--data {}: x, u and y have {}, {} and {} columns, the checkpoint was trained on {}, {} and {} \
             (a dataset of another world config, e.g. with obstacle slots?)",
            test.path.display(),
            test.dx,
            test.du,
            test.dy,
            d.dx,
            d.du,
            d.dy
        )));
    }
    if ckpt.config.kind() != CheckpointKind::Policy
        && (d.h, d.w) != (world.spec().image_height, world.spec().image_width)
    {
        return Err(ExperimentError::input(format!(
            "--data {}: the world renders {}×{} images, the checkpoint takes {}×{}",
            test.path.display(),
            world.spec().image_height,
            world.spec().image_width,
            d.h,
            d.w
        )));
    }
    let policy = Trained::load(ckpt)?;
    let tests = test_trajectories(test);
    let du = test.du;
    let longest = tests.iter().map(|t| t.len(du)).max().unwrap_or(0);
    let horizon = if cfg.horizon == 0 { longest + 10 } else { cfg.horizon };
    if horizon > MAX_HORIZON {
        return Err(ExperimentError::input(format!(
            "--horizon {horizon}: expected at most {MAX_HORIZON} steps (every rollout keeps its whole trajectory)"
        )));
    }
    if horizon < longest {
        return Err(ExperimentError::input(format!(
            "--horizon {horizon}: shorter than the longest test trajectory ({longest} steps)"
        )));
    }
    let threshold = world.success_threshold();
    let discrete = world.spec().discrete_actions;
    let exact = rollout_all(&world, &policy, &tests, &|i| tests[i].len(du), cfg)?;
    let long = rollout_all(&world, &policy, &tests, &|_| horizon, cfg)?;
    let score = |rs: &[pgvl_eval::Rollout]| -> Vec<pgvl_eval::TrajectoryMetrics> {
        rs.iter()
            .zip(&tests)
            .map(|(r, t)| {
                let mut m = trajectory_metrics(r, t, test.dx, du, discrete, threshold);
                let (end, goal) = end_states(r, t, test.dx, du);
                m.hand_error = world.hand_distance(end, goal);
                if m.hand_error.is_some() {
                    (m.steps_to_goal, m.path_ratio) = arrival(r, t, test.dx, du, threshold);
                }
                m
            })
            .collect()
    };
    let (me, mh) = (score(&exact), score(&long));
    let name = method_name(ckpt);
    // Worlds with obstacle slots in y also report the successes without a collision.
    let obstacles = world.spec().env_dim > world.layout().goal_dim;
    let summary = |kind, per: &[pgvl_eval::TrajectoryMetrics]| {
        let mut s = summarise(&name, kind, per);
        s.clean_success_rate = obstacles.then(|| clean_success_rate(per));
        s
    };
    Ok(EvalReport {
        world: test.world.clone(),
        checkpoint: ckpt.dir.display().to_string(),
        data: test.path.display().to_string(),
        horizon,
        success_threshold: threshold,
        methods: vec![summary(RolloutKind::Exact, &me), summary(RolloutKind::Horizon, &mh)],
        per_trajectory: me
            .into_iter()
            .zip(mh)
            .enumerate()
            .map(|(i, (exact, horizon))| PerTrajectory {
                episode: i,
                length: tests[i].len(du),
                exact,
                horizon,
            })
            .collect(),
    })
}

/// One line per method and rollout kind, for the terminal.
pub fn summary_line(m: &MethodSummary) -> String {
    let acc = m
        .policy_accuracy_avg
        .map(|a| format!(" accuracy {:.2}%", a * 100.0))
        .unwrap_or_else(|| format!(" policy error {:.2e}", m.policy_error_avg));
    format!(
        "{:<12} {:<7} success {:6.2}%{acc} goal deviation avg {:.4} worst {:.4} trajectory error {:.4}{}{}{}",
        m.name,
        m.rollout.name(),
        m.success_rate * 100.0,
        m.goal_deviation_avg,
        m.goal_deviation_worst,
        m.trajectory_error_avg,
        match (m.clean_success_rate, m.collision_rate > 0.0) {
            (Some(clean), _) => format!(
                " collisions {:.1}% success without collision {:.1}%",
                m.collision_rate * 100.0,
                clean * 100.0
            ),
            (None, true) => format!(" collisions {:.1}%", m.collision_rate * 100.0),
            (None, false) => String::new(),
        },
        m.hand_error_avg.map(|h| format!(" hand error avg {:.2} cm", h * 100.0)).unwrap_or_default(),
        m.path_ratio_avg.map(|p| format!(" path {p:.2}× the planner's")).unwrap_or_default(),
    )
}
