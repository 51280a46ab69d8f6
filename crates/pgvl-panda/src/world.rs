//! The Panda as a pgvl [`World`]: `x` the seven joint angles, `u` a joint-space step clipped per
//! joint, `y` the goal configuration and the scene's obstacles in padded, masked slots, and the
//! image a depth image from the scene's camera.
//!
//! An episode is a scene of one of the configured [`Family`]s with a start near the ready pose
//! and a goal whose tool centre point lies in the scene's target region (both at least
//! `clearance` from every obstacle). A step moves the joints by the clipped action and reports
//! whether the straight motion touched an obstacle or the arm itself (the sphere model, checked
//! at states `resolution` apart); the episode's goal test is `‖x − goal‖₂ ≤ goal_tolerance`.

use std::sync::Arc;

use pgvl_plan::{BoxSpace, MotionCheck, RrtConnectConfig, reduce_vertices, rrt_connect, shortcut};
use pgvl_world::{Bounds, Layout, SplitMix64, Step, World, WorldError, WorldSpec};
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, DepthImage};
use crate::checker::{Motions, PandaChecker};
use crate::kinematics::{DOF, JOINT_LIMITS};
use crate::obstacle::Obstacle;
use crate::scene::{DrawConfig, Family, draw_in_families};

/// Values per obstacle slot in `y`: the kind one-hot (cuboid, cylinder, sphere), the centre
/// (3), the orientation quaternion `[x, y, z, w]` (4, unit), the size (3: a cuboid's half sides;
/// a cylinder's radius, radius and half length; a sphere's radius three times) and the mask
/// (1 for an obstacle, 0 for an empty slot, whose other values are 0).
pub const SLOT_WIDTH: usize = 14;

/// The world's parameters, as a dataset's `world_config` records them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PandaConfig {
    /// The scene families episodes are drawn from, each equally likely (names as
    /// [`Family::name`]).
    pub families: Vec<String>,
    /// Obstacle slots in `y`; a scene with more obstacles is refused.
    pub slots: usize,
    /// Each action component is clipped to `±max_step` radians.
    pub max_step: f64,
    /// The goal test: `‖x − goal‖₂ ≤ goal_tolerance` radians.
    pub goal_tolerance: f64,
    /// Starts and goals keep at least this much room (metres) between the sphere model and
    /// every obstacle, so that a planner with a margin up to it can start.
    pub clearance: f64,
    /// A step's motion is checked for contact at states this far apart (radians, the largest
    /// joint change between them).
    pub resolution: f64,
    /// The camera (its `width` and `height`, equal, are the image's side).
    pub camera: Camera,
    /// Depths mapped to the image's grey levels (metres): `near` and closer to 255, `far` and
    /// beyond to 1; a pixel that sees nothing is 0.
    pub depth_range: [f64; 2],
    /// Goals tried per scene before another scene is drawn.
    pub goal_attempts: usize,
}

impl Default for PandaConfig {
    fn default() -> Self {
        Self {
            families: Family::ALL.iter().map(|f| f.name().to_string()).collect(),
            slots: 16,
            max_step: 0.1,
            goal_tolerance: 0.05,
            clearance: 0.01,
            resolution: 1.0 / 32.0,
            camera: Camera::default(),
            depth_range: [0.8, 2.8],
            goal_attempts: 100,
        }
    }
}

/// Scenes drawn for one episode before the families count as leaving no episode.
const SCENE_TRIES: usize = 32;

impl PandaConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> pgvl_world::Result<()> {
        self.families()?;
        let bad = |field: &'static str, value: String, expected: &str| WorldError::InvalidConfig {
            world: PandaWorld::NAME,
            field,
            value,
            expected: expected.into(),
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(1..=64).contains(&self.slots) {
            return Err(bad("slots", self.slots.to_string(), "1 to 64 obstacle slots"));
        }
        if !positive(self.max_step) {
            return Err(bad("max_step", self.max_step.to_string(), "a finite step > 0 (radians)"));
        }
        if !positive(self.goal_tolerance) {
            return Err(bad(
                "goal_tolerance",
                self.goal_tolerance.to_string(),
                "a finite tolerance > 0 (radians)",
            ));
        }
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return Err(bad("clearance", self.clearance.to_string(), "a finite room >= 0 (metres)"));
        }
        if !(positive(self.resolution) && self.resolution <= self.max_step) {
            return Err(bad(
                "resolution",
                self.resolution.to_string(),
                "a finite spacing > 0 and at most max_step (radians)",
            ));
        }
        self.camera
            .validate()
            .map_err(|e| bad("camera", e.value.clone(), &format!("{}: {}", e.field, e.expected)))?;
        if self.camera.width != self.camera.height {
            return Err(bad(
                "camera",
                format!("{}×{}", self.camera.width, self.camera.height),
                "square images: camera.width = camera.height",
            ));
        }
        let [near, far] = self.depth_range;
        if !(near.is_finite() && far.is_finite() && 0.0 <= near && near < far) {
            return Err(bad(
                "depth_range",
                format!("{:?}", self.depth_range),
                "[near, far] with 0 <= near < far (metres)",
            ));
        }
        if self.goal_attempts == 0 {
            return Err(bad("goal_attempts", "0".into(), "at least 1 goal per scene"));
        }
        Ok(())
    }

    /// The families named in [`PandaConfig::families`].
    fn families(&self) -> pgvl_world::Result<Vec<Family>> {
        Family::parse_list(&self.families).map_err(|(value, expected)| WorldError::InvalidConfig {
            world: PandaWorld::NAME,
            field: "families",
            value,
            expected,
        })
    }

    /// `y`'s length: the goal and the slots.
    pub fn env_dim(&self) -> usize {
        DOF + self.slots * SLOT_WIDTH
    }
}

/// The Panda among a scene's obstacles, with a goal configuration.
#[derive(Debug, Clone)]
pub struct PandaWorld {
    config: PandaConfig,
    families: Vec<Family>,
    q: [f64; DOF],
    goal: [f64; DOF],
    obstacles: Vec<Obstacle>,
    /// The checker of `obstacles` with no margin: what a step's contact is.
    checker: Arc<PandaChecker>,
}

impl PandaWorld {
    /// The world's name in configs and dataset metadata.
    pub const NAME: &'static str = "panda";

    /// The world of `config`, checked; the arm at the ready pose, no obstacles, until a reset.
    pub fn new(config: PandaConfig) -> pgvl_world::Result<Self> {
        config.validate()?;
        let families = config.families()?;
        let checker = Arc::new(PandaChecker::new(&[]).map_err(|e| checker_error(&e))?);
        Ok(Self {
            config,
            families,
            q: crate::scene::READY,
            goal: crate::scene::READY,
            obstacles: Vec::new(),
            checker,
        })
    }

    /// The parameters.
    pub fn config(&self) -> &PandaConfig {
        &self.config
    }
    /// The joint angles.
    pub fn q(&self) -> &[f64; DOF] {
        &self.q
    }
    /// The goal configuration.
    pub fn goal(&self) -> &[f64; DOF] {
        &self.goal
    }
    /// The scene's obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    /// The checker of the obstacles, no margin.
    pub fn checker(&self) -> &PandaChecker {
        &self.checker
    }

    /// The hand's (tool centre point's) distance from where it is at the goal (metres): MπNets'
    /// position criterion.
    pub fn hand_error(&self, x: &[f64; DOF]) -> f64 {
        crate::math::norm(crate::math::sub(crate::tcp(x).pos, crate::tcp(&self.goal).pos))
    }

    /// The depth image of the current state, in metres.
    pub fn depth(&self) -> DepthImage {
        self.config.camera.depth(&self.obstacles, &self.q, 0.0)
    }

    fn set_obstacles(&mut self, obstacles: Vec<Obstacle>) -> pgvl_world::Result<()> {
        self.checker = Arc::new(PandaChecker::new(&obstacles).map_err(|e| checker_error(&e))?);
        self.obstacles = obstacles;
        Ok(())
    }

    /// A scene and a problem in it from `seed`, or `None` when none of [`SCENE_TRIES`] scenes
    /// gave one.
    fn draw(&self, seed: u64) -> pgvl_world::Result<Option<Episode>> {
        let draw =
            DrawConfig { attempts: self.config.goal_attempts, connect: false, ..DrawConfig::default() };
        let slots = self.config.slots;
        let drawn =
            draw_in_families(&self.families, seed, SCENE_TRIES, self.config.clearance, &draw, |f, scene| {
                if scene.obstacles.len() <= slots {
                    return Ok(());
                }
                Err(WorldError::InvalidConfig {
                    world: Self::NAME,
                    field: "slots",
                    value: slots.to_string(),
                    expected: format!(
                        "at least {} (a `{}` scene's obstacles)",
                        scene.obstacles.len(),
                        f.name()
                    ),
                })
            })?;
        Ok(drawn.ok().map(|(_, scene, p)| Episode {
            obstacles: scene.obstacles,
            start: p.start,
            goal: p.goal,
        }))
    }

    /// Writes obstacle `o` into a slot.
    fn write_slot(o: &Obstacle, slot: &mut [f32]) {
        let unit = |q: &[f64; 4]| {
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            q.map(|v| v / n)
        };
        let (kind, centre, q, size) = match o {
            Obstacle::Cuboid { centre, half_extents, orientation } => {
                (0, centre, unit(orientation), *half_extents)
            }
            Obstacle::Cylinder { centre, radius, half_length, orientation } => {
                (1, centre, unit(orientation), [*radius, *radius, *half_length])
            }
            Obstacle::Sphere { centre, radius } => (2, centre, [0.0, 0.0, 0.0, 1.0], [*radius; 3]),
        };
        slot.fill(0.0);
        slot[kind] = 1.0;
        let values = centre.iter().chain(&q).chain(&size);
        for (s, v) in slot[3..13].iter_mut().zip(values) {
            *s = *v as f32;
        }
        slot[13] = 1.0;
    }

    /// The obstacle in a slot, `None` for an empty one, or what is wrong with it.
    fn read_slot(slot: &[f32], index: usize) -> Result<Option<Obstacle>, String> {
        if slot.iter().any(|v| !v.is_finite()) {
            return Err(format!("slot {index} holds a value that is not finite"));
        }
        match slot[13] {
            0.0 if slot.iter().all(|&v| v == 0.0) => return Ok(None),
            0.0 => return Err(format!("slot {index} is masked (0) but not all zeros")),
            1.0 => {}
            m => return Err(format!("slot {index}'s mask is {m}, expected 0 or 1")),
        }
        let v = |k: usize| f64::from(slot[k]);
        let centre = [v(3), v(4), v(5)];
        let orientation = [v(6), v(7), v(8), v(9)];
        let o = match [slot[0], slot[1], slot[2]] {
            [1.0, 0.0, 0.0] => Obstacle::Cuboid { centre, half_extents: [v(10), v(11), v(12)], orientation },
            [0.0, 1.0, 0.0] => Obstacle::Cylinder { centre, radius: v(10), half_length: v(12), orientation },
            [0.0, 0.0, 1.0] => Obstacle::Sphere { centre, radius: v(10) },
            k => {
                return Err(format!(
                    "slot {index}'s kind is {k:?}, expected one of the one-hots (cuboid, cylinder, sphere)"
                ));
            }
        };
        o.validate(index).map_err(|e| e.to_string())?;
        Ok(Some(o))
    }

    /// The error for a state that is not one: what was given and what was expected.
    fn bad_state(&self, what: &str, expected: String) -> WorldError {
        WorldError::InvalidConfig { world: Self::NAME, field: "state", value: what.into(), expected }
    }
}

/// A drawn episode: the scene's obstacles, the start and the goal.
struct Episode {
    obstacles: Vec<Obstacle>,
    start: [f64; DOF],
    goal: [f64; DOF],
}

fn checker_error(e: &crate::CheckerError) -> WorldError {
    WorldError::InvalidConfig {
        world: PandaWorld::NAME,
        field: "obstacles",
        value: "the scene's".into(),
        expected: e.to_string(),
    }
}

impl World for PandaWorld {
    fn spec(&self) -> WorldSpec {
        WorldSpec {
            name: Self::NAME,
            state_dim: DOF,
            env_dim: self.config.env_dim(),
            action_dim: DOF,
            image_height: self.config.camera.height,
            image_width: self.config.camera.width,
            discrete_actions: false,
        }
    }

    fn reset(&mut self, seed: u64) -> pgvl_world::Result<()> {
        match self.draw(seed)? {
            Some(Episode { obstacles, start, goal }) => {
                // As `y` and `x` hold them (f32), so that `set_state` of a dataset's step rebuilds
                // this very world.
                let mut slot = [0.0f32; SLOT_WIDTH];
                let mut rounded = Vec::with_capacity(obstacles.len());
                for (i, o) in obstacles.iter().enumerate() {
                    Self::write_slot(o, &mut slot);
                    rounded.extend(Self::read_slot(&slot, i).map_err(|e| self.bad_state("scene", e))?);
                }
                self.set_obstacles(rounded)?;
                let f32_of = |q: [f64; DOF]| q.map(|v| f64::from(v as f32));
                (self.q, self.goal) = (f32_of(start), f32_of(goal));
                Ok(())
            }
            None => Err(WorldError::InvalidConfig {
                world: Self::NAME,
                field: "families",
                value: self.config.families.join(", "),
                expected: format!(
                    "families whose targets the arm reaches: {SCENE_TRIES} scenes drawn from seed {seed}, none with a valid goal in its target"
                ),
            }),
        }
    }

    fn sample_scene(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        let family = self.families[rng.below(self.families.len() as u64) as usize];
        let scene = family.generate(rng.next_u64());
        let mut obstacles = scene.obstacles;
        obstacles.truncate(self.config.slots);
        let checker =
            PandaChecker::new(&obstacles).unwrap_or_else(|_| PandaChecker::new(&[]).expect("no obstacles"));
        let uniform = |rng: &mut SplitMix64| -> [f64; DOF] {
            let mut q = crate::scene::READY;
            for _ in 0..64 {
                q = std::array::from_fn(|j| {
                    JOINT_LIMITS[j][0] + rng.uniform() * (JOINT_LIMITS[j][1] - JOINT_LIMITS[j][0])
                });
                if pgvl_plan::ValidityChecker::is_valid(&checker, &q) {
                    break;
                }
            }
            q
        };
        self.q = uniform(&mut rng);
        self.goal = uniform(&mut rng);
        self.checker = Arc::new(checker);
        self.obstacles = obstacles;
    }

    fn set_state(&mut self, x: &[f32], y: &[f32]) -> pgvl_world::Result<()> {
        let dim = self.config.env_dim();
        if x.len() != DOF {
            return Err(WorldError::Shape { what: "x", expected: DOF, got: x.len() });
        }
        if y.len() != dim {
            return Err(WorldError::Shape { what: "y", expected: dim, got: y.len() });
        }
        let joints = |v: &[f32], what: &str| -> pgvl_world::Result<[f64; DOF]> {
            let q: [f64; DOF] = std::array::from_fn(|j| f64::from(v[j]));
            // f32 rounds a limit by up to one ulp.
            let inside = q.iter().zip(&JOINT_LIMITS).all(|(v, [lo, hi])| *v >= lo - 1e-6 && *v <= hi + 1e-6);
            if !inside {
                return Err(self.bad_state(
                    &format!("{what} {q:?}"),
                    "joint angles within the Panda's limits (radians)".into(),
                ));
            }
            Ok(q)
        };
        let q = joints(x, "x")?;
        let goal = joints(&y[..DOF], "goal")?;
        let mut obstacles = Vec::new();
        for (i, slot) in y[DOF..].chunks(SLOT_WIDTH).enumerate() {
            if let Some(o) = Self::read_slot(slot, i).map_err(|e| self.bad_state("y", e))? {
                obstacles.push(o);
            }
        }
        self.set_obstacles(obstacles)?;
        (self.q, self.goal) = (q, goal);
        Ok(())
    }

    fn x(&self) -> Vec<f32> {
        self.q.iter().map(|&v| v as f32).collect()
    }

    fn y(&self) -> Vec<f32> {
        let mut y = vec![0.0f32; self.config.env_dim()];
        for (j, g) in self.goal.iter().enumerate() {
            y[j] = *g as f32;
        }
        for (o, slot) in self.obstacles.iter().zip(y[DOF..].chunks_mut(SLOT_WIDTH)) {
            Self::write_slot(o, slot);
        }
        y
    }

    fn step(&mut self, u: &[f32]) -> pgvl_world::Result<Step> {
        if u.len() != DOF {
            return Err(WorldError::Shape { what: "u", expected: DOF, got: u.len() });
        }
        if let Some(index) = u.iter().position(|v| !v.is_finite()) {
            return Err(WorldError::OutOfRange {
                what: "u",
                index,
                value: u[index],
                expected: "a finite joint step (radians)".into(),
            });
        }
        let m = self.config.max_step;
        let mut refused = false;
        let to: [f64; DOF] = std::array::from_fn(|j| {
            let t = self.q[j] + f64::from(u[j]).clamp(-m, m);
            let c = t.clamp(JOINT_LIMITS[j][0], JOINT_LIMITS[j][1]);
            // A step aimed at a limit may round past it (an action is f32): clamped, not refused.
            refused |= (c - t).abs() > 1e-6;
            c
        });
        let space = BoxSpace::new(&JOINT_LIMITS);
        let collided = !Motions(&self.checker).motion(&space, &self.q, &to, self.config.resolution);
        self.q = to;
        Ok(Step { x: self.x(), done: self.at_goal(), refused, collided })
    }

    fn at_goal(&self) -> bool {
        let d2: f64 = self.q.iter().zip(&self.goal).map(|(a, b)| (a - b) * (a - b)).sum();
        d2.sqrt() <= self.config.goal_tolerance
    }

    fn render(&self, image: &mut [u8]) -> pgvl_world::Result<()> {
        let spec = self.spec();
        if image.len() != spec.image_len() {
            return Err(WorldError::InvalidConfig {
                world: Self::NAME,
                field: "image",
                value: format!("{} bytes", image.len()),
                expected: format!("{} bytes ({}×{})", spec.image_len(), spec.image_height, spec.image_width),
            });
        }
        let d = self.depth();
        let [near, far] = self.config.depth_range;
        for ((p, depth), label) in image.iter_mut().zip(&d.depth).zip(&d.labels) {
            *p = if *label == crate::Label::None { 0 } else { grey(f64::from(*depth), near, far) };
        }
        Ok(())
    }

    /// The camera's shaded view: the arm orange, obstacles blue-grey, nearer brighter.
    fn render_rgb(&self, rgb: &mut [u8]) -> pgvl_world::Result<bool> {
        let spec = self.spec();
        if rgb.len() != 3 * spec.image_len() {
            return Err(WorldError::Shape {
                what: "rgb buffer",
                expected: 3 * spec.image_len(),
                got: rgb.len(),
            });
        }
        for (out, px) in rgb.chunks_exact_mut(3).zip(self.depth().shaded()) {
            out.copy_from_slice(&px);
        }
        Ok(true)
    }

    fn robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        let q: [f64; DOF] = std::array::from_fn(|j| x.get(j).map_or(0.0, |&v| f64::from(v)));
        self.config.camera.project(crate::tcp(&q).pos).map_or([-1.0, -1.0], |p| p.map(|v| v as f32))
    }

    fn success_threshold(&self) -> f64 {
        self.config.goal_tolerance
    }

    /// The tool centre points' distance.
    fn hand_distance(&self, a: &[f32], b: &[f32]) -> Option<f64> {
        let q = |x: &[f32]| -> Option<[f64; DOF]> {
            (x.len() == DOF).then(|| std::array::from_fn(|j| f64::from(x[j])))
        };
        let (a, b) = (q(a)?, q(b)?);
        Some(crate::math::norm(crate::math::sub(crate::tcp(&a).pos, crate::tcp(&b).pos)))
    }

    fn layout(&self) -> Layout {
        let joints = Bounds {
            low: JOINT_LIMITS.iter().map(|l| l[0] as f32).collect(),
            high: JOINT_LIMITS.iter().map(|l| l[1] as f32).collect(),
        };
        let inf = f32::INFINITY;
        let mut slot = Bounds { low: vec![0.0; SLOT_WIDTH], high: vec![1.0; SLOT_WIDTH] };
        for k in 3..6 {
            (slot.low[k], slot.high[k]) = (-inf, inf);
        }
        for k in 6..10 {
            slot.low[k] = -1.0;
        }
        for k in 10..13 {
            slot.high[k] = inf;
        }
        Layout {
            goal_dim: DOF,
            slot_width: SLOT_WIDTH,
            x: joints.clone(),
            goal: joints,
            slot,
            max_step: Some(self.config.max_step),
        }
    }
}

/// A depth's grey level: `near` and closer 255, `far` and beyond 1.
fn grey(depth: f64, near: f64, far: f64) -> u8 {
    let t = ((far - depth) / (far - near)).clamp(0.0, 1.0);
    (1.0 + 254.0 * t).round() as u8
}

/// The Panda's planner: RRT-Connect (OMPL's semantics) on the sphere model among the obstacles
/// grown by `margin`, the path's vertices reduced and then shortcut until `shortcut` tries in a
/// row gain nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PandaPlannerConfig {
    /// Room (metres) kept between the sphere model and every obstacle; at most
    /// `panda.clearance`, so that every start and goal is valid for the planner.
    pub margin: f64,
    /// The longest step a tree grows by (radians, Euclidean in joint space).
    pub range: f64,
    /// Samples before the planner gives up (the episode is then redrawn); no clock, so the
    /// datasets never depend on timing.
    pub max_iterations: usize,
    /// Random shortcuts tried in a row without gain before the simplification stops.
    pub shortcut: usize,
}

impl Default for PandaPlannerConfig {
    fn default() -> Self {
        Self { margin: 0.01, range: 1.0, max_iterations: 20_000, shortcut: 20 }
    }
}

impl PandaPlannerConfig {
    /// Checks the settings; the error names the key.
    pub fn validate(&self, clearance: f64) -> std::result::Result<(), String> {
        if !(self.margin.is_finite() && self.margin >= 0.0 && self.margin <= clearance) {
            return Err(format!(
                "config key `planner.margin` = {}: expected a finite margin from 0 to panda.clearance = {clearance} (metres)",
                self.margin
            ));
        }
        if !(self.range.is_finite() && self.range > 0.0) {
            return Err(format!(
                "config key `planner.range` = {}: expected a finite step > 0 (radians)",
                self.range
            ));
        }
        if self.max_iterations == 0 {
            return Err("config key `planner.max_iterations` = 0: expected at least 1 sample".into());
        }
        Ok(())
    }

    /// The simplified path from `world`'s state to its goal, planned from `seed`, or why there
    /// is none.
    pub fn plan(&self, world: &PandaWorld, seed: u64) -> std::result::Result<Vec<Vec<f64>>, String> {
        let checker = PandaChecker::with_margin(world.obstacles(), self.margin).map_err(|e| e.to_string())?;
        let space = BoxSpace::new(checker.limits());
        let resolution = world.config().resolution;
        let cfg = RrtConnectConfig {
            range: Some(self.range),
            resolution,
            max_iterations: self.max_iterations,
            max_time: std::time::Duration::MAX,
        };
        let mut rng = SplitMix64::new(seed);
        let motions = Motions(&checker);
        let solution = rrt_connect(&space, &motions, world.q(), world.goal(), &cfg, &mut rng)
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("RRT-Connect found no path in {} samples", self.max_iterations))?;
        let mut path = solution.path;
        reduce_vertices(&space, &motions, &mut path, resolution);
        shortcut(&space, &motions, &mut path, resolution, self.shortcut, &mut rng);
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_round_trips_through_set_state_and_the_same_seed_gives_the_same_episode() {
        let mut w = PandaWorld::new(PandaConfig::default()).unwrap();
        for seed in 0..6 {
            w.reset(seed).unwrap();
            let (x, y) = (w.x(), w.y());
            assert_eq!(y.len(), w.spec().env_dim);
            assert!(!w.at_goal(), "seed {seed}: the start is at the goal");
            // Drawn with the clearance, then rounded to f32 as `x` and `y` hold it.
            assert!(w.checker().obstacle_clearance(w.q()) >= w.config().clearance - 1e-6, "seed {seed}");
            let mut v = PandaWorld::new(PandaConfig::default()).unwrap();
            v.set_state(&x, &y).unwrap();
            assert_eq!(v.y(), y, "seed {seed}");
            assert_eq!(v.obstacles().len(), w.obstacles().len());
            let mut again = PandaWorld::new(PandaConfig::default()).unwrap();
            again.reset(seed).unwrap();
            assert_eq!((again.x(), again.y()), (x, y), "seed {seed}");
        }
    }

    #[test]
    fn steps_are_clipped_refused_at_the_limits_and_contacts_reported() {
        let mut w = PandaWorld::new(PandaConfig::default()).unwrap();
        w.reset(1).unwrap();
        let q0 = *w.q();
        let s = w.step(&[1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(
            (f64::from(s.x[0]) - (q0[0] + 0.1)).abs() < 1e-6
                && (f64::from(s.x[1]) - (q0[1] - 0.1)).abs() < 1e-6
        );
        // Pushed past joint 4's upper limit (-0.0698): clipped there and refused.
        let mut x = w.x();
        x[3] = -0.1;
        let y = w.y();
        w.set_state(&x, &y).unwrap();
        let s = w.step(&[0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]).unwrap();
        assert!(s.refused && (f64::from(s.x[3]) - JOINT_LIMITS[3][1]).abs() < 1e-6);
        // A box around the hand: every step touches it.
        let hand = crate::tcp(w.q()).pos;
        let mut y = vec![0.0; w.spec().env_dim];
        y[..DOF].copy_from_slice(&w.x());
        PandaWorld::write_slot(
            &Obstacle::Sphere { centre: hand, radius: 0.1 },
            &mut y[DOF..DOF + SLOT_WIDTH],
        );
        let x = w.x();
        w.set_state(&x, &y).unwrap();
        assert!(w.step(&[0.0; DOF]).unwrap().collided);
        assert!(w.step(&[f32::NAN; DOF]).is_err());
    }

    #[test]
    fn bad_states_and_configs_are_refused_naming_the_field() {
        let mut w = PandaWorld::new(PandaConfig::default()).unwrap();
        w.reset(0).unwrap();
        let (x, mut y) = (w.x(), w.y());
        assert!(w.set_state(&x[..6], &y).unwrap_err().to_string().starts_with("x: expected 7"));
        y[DOF + 13] = 0.5;
        let e = w.set_state(&x, &y).unwrap_err().to_string();
        assert!(e.contains("mask"), "{e}");
        let e = PandaWorld::new(PandaConfig { families: vec!["kitchen".into()], ..PandaConfig::default() })
            .unwrap_err()
            .to_string();
        assert!(e.contains("families") && e.contains("kitchen"), "{e}");
        let e = PandaWorld::new(PandaConfig {
            slots: 8,
            families: vec!["cage".into()],
            ..PandaConfig::default()
        })
        .and_then(|mut w| w.reset(0))
        .unwrap_err()
        .to_string();
        assert!(e.contains("slots"), "{e}");
        let camera = Camera { width: 32, ..Camera::default() };
        let e = PandaWorld::new(PandaConfig { camera, ..PandaConfig::default() }).unwrap_err().to_string();
        assert!(e.contains("camera"), "{e}");
    }

    #[test]
    fn the_image_sees_the_arm_and_the_hand_projects_onto_it() {
        let mut w = PandaWorld::new(PandaConfig::default()).unwrap();
        w.reset(2).unwrap();
        let mut image = vec![0u8; w.spec().image_len()];
        w.render(&mut image).unwrap();
        let d = w.depth();
        let robot = d.labels.iter().filter(|l| matches!(l, crate::Label::Robot(_))).count();
        assert!(robot > 50, "{robot} robot pixels");
        for (p, l) in image.iter().zip(&d.labels) {
            assert_eq!(*p == 0, *l == crate::Label::None);
        }
        let [c, r] = w.robot_pixel(&w.x());
        let side = w.spec().image_width as f32;
        assert!((0.0..side).contains(&c) && (0.0..side).contains(&r), "{c} {r}");
        // The hand's distance: 0 to itself, the goal's hand error from the start.
        let (x, goal) = (w.x(), w.y()[..DOF].to_vec());
        assert_eq!(w.hand_distance(&x, &x), Some(0.0));
        let d = w.hand_distance(&x, &goal).unwrap();
        let q: [f64; DOF] = std::array::from_fn(|j| f64::from(x[j]));
        assert!((d - w.hand_error(&q)).abs() < 1e-12 && d > 0.05, "{d}");
        assert_eq!(w.hand_distance(&x[..3], &goal), None);
        let mut rgb = vec![0u8; 3 * image.len()];
        assert!(w.render_rgb(&mut rgb).unwrap());
        // Coloured: some pixel's channels differ.
        assert!(rgb.chunks(3).any(|p| p[0] != p[2]));
        assert!(w.render_rgb(&mut rgb[1..]).is_err());
    }
}
