//! The 7-DoF Franka Panda among tables, shelves, boxes, cages, cubbies and dressers (`pgvl-panda`'s
//! [`PandaWorld`]), its expert (RRT-Connect with shortcutting on the sphere model, the path
//! followed in clipped joint steps) and its entry.

use pgvl_data::{EpisodeSplitConfig, Expert, ImageSplitConfig, SplitsConfig};
use pgvl_learn::{EncoderConfig, Head};
use pgvl_panda::{Motions, PandaChecker, PandaConfig, PandaPlannerConfig, PandaWorld};
use pgvl_plan::{BoxSpace, MotionCheck, StraightLinePlanner};
use pgvl_world::AnyWorld;
use serde::{Deserialize, Serialize};

use super::{WorldEntry, WorldExpert};
use crate::settings::{ReproduceConfig, Scale};
use crate::{ExperimentError, Result};

/// How the Panda's expert follows its planner's path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PandaFollow {
    /// A full step along the path every time: the point of the path a whole step (`max_step`
    /// on the joint that moves most) ahead of the arm, through a vertex where the straight
    /// chord to it keeps half the planner's margin (the path hugs the margin after
    /// shortcutting, so a chord that cuts a corner comes a little closer); where it does not, the
    /// step ends at the vertex. Every step but the last is then as long as the world allows.
    #[default]
    Path,
    /// Straight to each vertex in turn, stopping on it: the step before a vertex is as short as
    /// what is left of the segment.
    Waypoints,
}

/// The Panda's expert: [`PandaPlannerConfig::plan`]'s path from the episode's start to its goal,
/// followed in straight joint-space steps of at most the world's `max_step` (`follow`: whole steps
/// along the path, or vertex by vertex), until every joint is within `tolerance` of the goal.
/// Deterministic: the planner's random stream comes from the episode's seed.
#[derive(Debug, Clone, PartialEq)]
pub struct PandaExpert {
    /// The planner's settings.
    pub planner: PandaPlannerConfig,
    /// When a waypoint (and the goal) counts as reached, per joint (radians).
    pub tolerance: f64,
    /// How the path is followed.
    pub follow: PandaFollow,
}

/// A [`PandaExpert`]'s plan for one episode.
#[derive(Debug, Clone)]
pub struct PandaPlan {
    /// The simplified path, start first, goal last.
    pub path: Vec<Vec<f64>>,
    /// Index into `path` of the waypoint being approached.
    pub next: usize,
    /// A checker with half the planner's margin, for the chords of [`PandaFollow::Path`].
    checker: PandaChecker,
}

/// The first point of the polyline `q`, `path[next]`, `path[next + 1]`, .. whose largest joint
/// offset from `q` is `step`, and the index of the vertex it lies before (or on); the last vertex
/// when the whole polyline is nearer than that.
fn point_ahead(q: &[f64], path: &[Vec<f64>], next: usize, step: f64) -> (Vec<f64>, usize) {
    let far = |p: &[f64]| q.iter().zip(p).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
    let mut from = q.to_vec();
    for (k, end) in path.iter().enumerate().skip(next) {
        if far(end) >= step {
            // The offset from q along from -> end is convex in t and below `step` at t = 0: the
            // first joint to reach +-step gives the point.
            let mut t_hit = 1.0f64;
            for j in 0..q.len() {
                let (o, d) = (from[j] - q[j], end[j] - from[j]);
                for target in [step, -step] {
                    if d != 0.0 {
                        let t = (target - o) / d;
                        if (0.0..=1.0).contains(&t) {
                            t_hit = t_hit.min(t);
                        }
                    }
                }
            }
            let point = from.iter().zip(end).map(|(a, b)| a + (b - a) * t_hit).collect();
            return (point, k);
        }
        from.clone_from(end);
    }
    let last = path.len() - 1;
    (path[last].clone(), last)
}

impl Expert<PandaWorld> for PandaExpert {
    type Episode = PandaPlan;

    fn name(&self) -> &'static str {
        "rrt-connect"
    }

    fn begin(&self, world: &PandaWorld, seed: u64) -> std::result::Result<PandaPlan, String> {
        let checker = PandaChecker::with_margin(world.obstacles(), self.planner.margin / 2.0)
            .map_err(|e| e.to_string())?;
        Ok(PandaPlan { path: self.planner.plan(world, seed)?, next: 1, checker })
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
        let max_step = world.config().max_step;
        let step = StraightLinePlanner { max_step };
        if self.follow == PandaFollow::Path && plan.next < plan.path.len() {
            let (point, k) = point_ahead(q, &plan.path, plan.next, max_step);
            let space = BoxSpace::new(plan.checker.limits());
            if k == plan.next || Motions(&plan.checker).motion(&space, q, &point, world.config().resolution) {
                plan.next = k;
                return Some(step.action(q, &point).into_iter().map(|v| v as f32).collect());
            }
        }
        let target = plan.path.get(plan.next).map_or(world.goal().as_slice(), Vec::as_slice);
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
        /// How the expert follows its path: `path` (whole steps along it) or `waypoints` (vertex
        /// by vertex).
        pub expert_follow: PandaFollow,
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
            expert_follow: PandaFollow::Path,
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
            follow: self.expert_follow,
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
        // π_mp's collisions fall with every doubling of the planner data (docs/results.md, "The
        // Panda's π_mp"); at this size twelve epochs reach the best validation loss.
        c.data.splits.plan.episodes = 100_000;
        c.policy.fit.epochs = 12;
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
    fn a_rollout_gif_shows_the_colour_view_beside_the_depth_image() {
        let cfg = PandaData::default();
        let (mut world, expert) = (cfg.world().unwrap(), cfg.expert());
        let (mut plan, _) = pgvl_data::start_episode(&mut world, &expert, 1).unwrap();
        let (y, mut states, mut actions) = (world.y(), world.x(), Vec::new());
        let start = world.clone();
        while let Some(u) = expert.next(&mut plan, &world) {
            states.extend(world.step(&u).unwrap().x);
            actions.extend(u);
        }
        let truth = pgvl_eval::TestTrajectory { y, states, actions };
        let r = pgvl_eval::Rollout {
            states: truth.states.clone(),
            actions: truth.actions.clone(),
            collisions: 0,
        };
        let bytes = pgvl_eval::rollout_gif(&start, &truth, &r, 2).unwrap();
        let mut decoder = gif::DecodeOptions::new();
        decoder.set_color_output(gif::ColorOutput::Indexed);
        let mut decoder = decoder.read_info(bytes.as_slice()).unwrap();
        let side = 2 * cfg.panda.camera.width;
        assert_eq!((decoder.width() as usize, decoder.height() as usize), (2 * side, side));
        let frame = decoder.read_next_frame().unwrap().unwrap().buffer.to_vec();
        // The left half is the shaded view, in the colour cube (indices from 19); the right half
        // the depth image, in the 16 greys and the paths' three colours.
        let half = |left: bool| {
            frame
                .chunks(2 * side)
                .flat_map(move |row| if left { &row[..side] } else { &row[side..] }.to_vec())
        };
        assert!(
            half(true).filter(|&i| i >= 19).count() > side * side / 2,
            "the colour view is mostly colour"
        );
        assert!(half(false).all(|i| i < 19), "the depth half holds greys and paths only");
        let mut frames = 1;
        while decoder.read_next_frame().unwrap().is_some() {
            frames += 1;
        }
        assert_eq!(frames, truth.states.len() / 7, "one frame per state");
    }

    #[test]
    fn the_point_ahead_is_a_whole_step_along_the_path() {
        // An L: 0.05 along joint 0, then 1 along joint 1; a step of 0.1 turns the corner.
        let path = vec![vec![0.0, 0.0], vec![0.05, 0.0], vec![0.05, 1.0]];
        let (p, k) = point_ahead(&[0.0, 0.0], &path, 1, 0.1);
        assert_eq!(k, 2);
        assert!((p[0] - 0.05).abs() < 1e-12 && (p[1] - 0.1).abs() < 1e-12, "{p:?}");
        // On a straight stretch the point stays on the current segment.
        let (p, k) = point_ahead(&[0.05, 0.2], &path, 2, 0.1);
        assert_eq!(k, 2);
        assert!((p[0] - 0.05).abs() < 1e-12 && (p[1] - 0.3).abs() < 1e-12, "{p:?}");
        // Nearer than a step to the end: the end.
        assert_eq!(point_ahead(&[0.05, 0.95], &path, 2, 0.1), (vec![0.05, 1.0], 2));
    }

    #[test]
    fn following_the_path_takes_whole_steps_and_fewer_of_them() {
        let mut counts = [0usize; 2];
        let mut short_steps = [0usize; 2];
        for (i, follow) in [PandaFollow::Path, PandaFollow::Waypoints].into_iter().enumerate() {
            let cfg = PandaData { expert_follow: follow, ..PandaData::default() };
            let (mut world, expert) = (cfg.world().unwrap(), cfg.expert());
            for seed in 0..20 {
                let (mut plan, _) = pgvl_data::start_episode(&mut world, &expert, seed).unwrap();
                let mut steps = Vec::new();
                while let Some(u) = expert.next(&mut plan, &world) {
                    let s = world.step(&u).unwrap();
                    assert!(!s.collided && !s.refused, "{follow:?} seed {seed}");
                    steps.push(u.iter().map(|v| v.abs()).fold(0.0f32, f32::max));
                }
                assert!(world.at_goal(), "{follow:?} seed {seed}");
                counts[i] += steps.len();
                // Every step but the last one.
                short_steps[i] += steps[..steps.len() - 1].iter().filter(|&&m| m < 0.1 - 1e-5).count();
            }
        }
        eprintln!(
            "steps: path {} waypoints {}; shorter than max_step (the last of each episode not counted): path {} waypoints {}",
            counts[0], counts[1], short_steps[0], short_steps[1]
        );
        assert!(counts[0] < counts[1], "steps: path {} waypoints {}", counts[0], counts[1]);
        assert!(
            short_steps[0] * 5 < short_steps[1],
            "steps shorter than max_step: path {} waypoints {}",
            short_steps[0],
            short_steps[1]
        );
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
