//! The reacher of the paper's second experiment (Section III-B): a planar arm of revolute
//! joints that moves from a start configuration to a goal configuration, seen from above.

use serde::{Deserialize, Serialize};

use crate::render::ArmCanvas;
use crate::{
    ArmDynamics, Bounds, Circle, KinematicArm, Layout, PlanarArm, Result, SplitMix64, Step, World,
    WorldError, WorldSpec,
};

/// Which of the paper's reacher datasets an episode is drawn from (Section III-B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReacherTask {
    /// Start and goal uniform within the joint limits.
    Random,
    /// The start is [`ReacherConfig::start`]; the goal is uniform.
    FixedStart,
    /// The goal is [`ReacherConfig::goal`]; the start is uniform (the paper's reported set).
    #[default]
    FixedGoal,
}

/// The simulator behind the world's dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SimKind {
    /// The analytic arm ([`KinematicArm`]): each clipped step is realised exactly.
    #[default]
    Kinematic,
    /// MuJoCo with position actuators (the `mujoco` cargo feature, `pgvl-mujoco`).
    Mujoco,
}

impl SimKind {
    /// Every simulator.
    pub const ALL: [SimKind; 2] = [SimKind::Kinematic, SimKind::Mujoco];

    /// The name written in configs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Kinematic => "kinematic",
            Self::Mujoco => "mujoco",
        }
    }

    /// One line for `--help`.
    pub fn about(self) -> &'static str {
        match self {
            Self::Kinematic => "The analytic arm: each clipped step is realised exactly (no install needed)",
            Self::Mujoco => "MuJoCo 3.17 with position actuators (builds with `--features mujoco` only)",
        }
    }
}

/// The simulator's settings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Which simulator steps the arm.
    pub kind: SimKind,
    /// MuJoCo only: an MJCF file to load instead of the built-in `assets/reacher3.xml` (empty:
    /// the built-in one).
    pub mjcf: String,
    /// MuJoCo only: physics steps per control step.
    pub substeps: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self { kind: SimKind::Kinematic, mjcf: String::new(), substeps: 5 }
    }
}

/// Circular obstacles in the arm's plane (beyond the paper, whose reacher has none). With
/// `count = [0, 0]` (the default) the world is the paper's and `y` is the goal alone; otherwise
/// `y` is the goal followed by `count[1]` obstacle slots of `(cx, cy, r, present)`, the unused
/// slots all zeros (`present` = 0), so every `y` has the same length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArmObstacleConfig {
    /// Circles per episode, `[min, max]`; `max` is also the number of slots in `y`.
    pub count: [usize; 2],
    /// Circle radii, `[min, max]`, in the arm's length units.
    pub radius: [f64; 2],
    /// Distance of a circle's centre from the base, as fractions of the arm's reach `[min, max]`.
    pub distance: [f64; 2],
    /// Keep only episodes whose straight joint-space motion from start to goal touches an
    /// obstacle, so that every trajectory must go around one.
    pub detour: bool,
    /// The collision flag of each step ([`Step::collided`]) checks the step's motion at joint
    /// states this far apart (radians), as a planner's motion validator does.
    pub resolution: f64,
    /// Start and goal keep at least this distance between the arm's capsules and every
    /// obstacle (length units), so that a planner with a safety margin up to it can start.
    pub clearance: f64,
    /// A fixed layout instead of random circles: these `[cx, cy, r]` in every episode (then
    /// `count` must be `[n, n]` for the `n` circles given, and `radius`/`distance` are unused).
    /// The obstacle analogue of the paper's fixed goal: `y`'s obstacle slots are constant.
    pub fixed: Vec<[f64; 3]>,
}

impl Default for ArmObstacleConfig {
    fn default() -> Self {
        Self {
            count: [0, 0],
            radius: [0.15, 0.3],
            distance: [0.55, 0.95],
            detour: false,
            resolution: 0.02,
            clearance: 0.05,
            fixed: Vec::new(),
        }
    }
}

/// Most obstacle slots a reacher's `y` may carry.
pub const MAX_ARM_OBSTACLES: usize = 16;

impl ArmObstacleConfig {
    /// Whether every field has its default (no obstacles).
    pub fn is_unset(&self) -> bool {
        *self == Self::default()
    }

    /// Whether the world has obstacles at all.
    pub fn enabled(&self) -> bool {
        self.count[1] > 0
    }

    fn validate(&self) -> Result<()> {
        if self.count[0] > self.count[1] || self.count[1] > MAX_ARM_OBSTACLES {
            return Err(bad(
                "obstacles.count",
                format!("{:?}", self.count),
                format!("[min, max] with min <= max <= {MAX_ARM_OBSTACLES}"),
            ));
        }
        if !(self.radius[0] >= 0.0 && self.radius[0] <= self.radius[1] && self.radius[1].is_finite()) {
            return Err(bad(
                "obstacles.radius",
                format!("{:?}", self.radius),
                "[min, max] with 0 <= min <= max",
            ));
        }
        if !(self.distance[0] >= 0.0 && self.distance[0] <= self.distance[1] && self.distance[1] <= 2.0) {
            return Err(bad(
                "obstacles.distance",
                format!("{:?}", self.distance),
                "[min, max] with 0 <= min <= max <= 2 (fractions of the arm's reach)",
            ));
        }
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(bad("obstacles.resolution", self.resolution, "a finite number > 0 (radians)"));
        }
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return Err(bad("obstacles.clearance", self.clearance, "a finite distance >= 0"));
        }
        if !self.fixed.is_empty() {
            let n = self.fixed.len();
            if self.count != [n, n] {
                return Err(bad(
                    "obstacles.count",
                    format!("{:?}", self.count),
                    format!("[{n}, {n}] for the {n} circles of obstacles.fixed"),
                ));
            }
            for &[cx, cy, r] in &self.fixed {
                Circle { center: [cx, cy], radius: r }.validate("obstacles.fixed").map_err(|e| match e {
                    WorldError::InvalidConfig { field, value, expected, .. } => {
                        WorldError::InvalidConfig { world: "reacher", field, value, expected }
                    }
                    e => e,
                })?;
            }
        }
        Ok(())
    }
}

/// Draws before [`ReacherWorld::reset`] gives up on finding a collision-free start and goal.
const MAX_DRAWS: usize = 100_000;

/// The reacher's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReacherConfig {
    /// The arm: link lengths, the drawn capsule radius, base and joint limits.
    pub arm: PlanarArm,
    /// Each action component is clipped to `±max_step` radians (the paper's 0.15).
    pub max_step: f64,
    /// The goal test: `‖x − goal‖₂ ≤ goal_tolerance` radians (0.1, as in the paper's code).
    pub goal_tolerance: f64,
    /// Which dataset variant episodes come from.
    pub task: ReacherTask,
    /// The start of every episode when `task = "fixed-start"`.
    pub start: Vec<f64>,
    /// The goal of every episode when `task = "fixed-goal"`.
    pub goal: Vec<f64>,
    /// Side of the square grayscale image in pixels: 64 (default), 128 or 256.
    pub image_size: usize,
    /// Whether to draw a faint "ghost" arm at the goal configuration, as the paper's code did.
    pub ghost: bool,
    /// The simulator.
    pub sim: SimConfig,
    /// Obstacles (none by default, as in the paper). Left out of the saved
    /// config when unset, so that datasets of the paper's world keep their bytes.
    #[serde(skip_serializing_if = "ArmObstacleConfig::is_unset")]
    pub obstacles: ArmObstacleConfig,
}

impl Default for ReacherConfig {
    fn default() -> Self {
        Self {
            // Joint 0 within ±2.5 like the others, not ±π: an image cannot tell q0 = π from
            // q0 = −π, so the /xy variants could not read x off the image near that seam.
            arm: PlanarArm {
                link_radius: 0.08,
                joint_limits: vec![[-2.5, 2.5]; 3],
                ..PlanarArm::three_link()
            },
            max_step: 0.15,
            goal_tolerance: 0.1,
            task: ReacherTask::FixedGoal,
            start: vec![-2.0, -1.2, 1.5],
            goal: vec![0.6, 1.1, -0.9],
            image_size: 64,
            ghost: false,
            sim: SimConfig::default(),
            obstacles: ArmObstacleConfig::default(),
        }
    }
}

/// The image sides the renderer and the default encoders are sized for.
pub const REACHER_IMAGE_SIZES: [usize; 4] = [32, 64, 128, 256];

fn bad(field: &'static str, value: impl ToString, expected: impl Into<String>) -> WorldError {
    WorldError::InvalidConfig { world: "reacher", field, value: value.to_string(), expected: expected.into() }
}

impl ReacherConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.arm.validate().map_err(|e| match e {
            WorldError::InvalidConfig { field, value, expected, .. } => {
                WorldError::InvalidConfig { world: "reacher.arm", field, value, expected }
            }
            e => e,
        })?;
        if !(self.max_step.is_finite() && self.max_step > 0.0) {
            return Err(bad("max_step", self.max_step, "a finite step > 0 (radians)"));
        }
        if !(self.goal_tolerance.is_finite() && self.goal_tolerance > 0.0) {
            return Err(bad("goal_tolerance", self.goal_tolerance, "a finite tolerance > 0 (radians)"));
        }
        for (field, q) in [("start", &self.start), ("goal", &self.goal)] {
            if q.len() != self.arm.dof() {
                return Err(bad(field, format!("{q:?}"), format!("{} joint angles", self.arm.dof())));
            }
            if !self.arm.within_limits(q) {
                return Err(bad(field, format!("{q:?}"), "angles within arm.joint_limits"));
            }
        }
        if !REACHER_IMAGE_SIZES.contains(&self.image_size) {
            return Err(bad("image_size", self.image_size, format!("one of {REACHER_IMAGE_SIZES:?}")));
        }
        if self.sim.substeps == 0 || self.sim.substeps > 1000 {
            return Err(bad("sim.substeps", self.sim.substeps, "between 1 and 1000"));
        }
        self.obstacles.validate()
    }

    /// Length of `y`: the goal's joint angles, then four values per obstacle slot.
    pub fn env_dim(&self) -> usize {
        self.arm.dof() + 4 * self.obstacles.count[1]
    }
}

/// The reacher world: `x` the joint angles (radians), `y` the goal configuration, `u` the
/// desired change of each joint, clipped to `±max_step`; the commanded target `x + u` is
/// clamped to the joint limits (the step is then [`Step::refused`]) and handed to the
/// simulator. States are kept at `f32` precision, so that a dataset's `x` is the world's state
/// exactly. The image is a top-down view: the goal's end-effector position as a grey disc,
/// optionally a faint ghost arm at the goal, and the arm as white anti-aliased capsules.
#[derive(Debug, Clone)]
pub struct ReacherWorld {
    config: ReacherConfig,
    dynamics: Box<dyn ArmDynamics>,
    canvas: ArmCanvas,
    q: Vec<f64>,
    goal: Vec<f64>,
    obstacles: Vec<Circle>,
    // Scratch for the simulator's target, and the state before the step (for its collision test).
    target: Vec<f64>,
    prev: Vec<f64>,
}

fn f32_exact(v: f64) -> f64 {
    f64::from(v as f32)
}

impl ReacherWorld {
    /// The world's name in datasets and checkpoints (`WorldSpec::name`).
    pub const NAME: &'static str = "reacher";

    /// A world on the analytic [`KinematicArm`], whatever `config.sim` says (rendering and
    /// geometry do not depend on the simulator).
    pub fn kinematic(config: ReacherConfig) -> Result<Self> {
        let n = config.arm.dof();
        Self::with_dynamics(config, Box::new(KinematicArm::new(n)))
    }

    /// A world stepped by `dynamics`, which must simulate as many joints as the arm has.
    pub fn with_dynamics(config: ReacherConfig, dynamics: Box<dyn ArmDynamics>) -> Result<Self> {
        config.validate()?;
        if dynamics.joints() != config.arm.dof() {
            return Err(bad(
                "sim",
                format!("{} with {} joints", dynamics.name(), dynamics.joints()),
                format!("a simulator of the arm's {} joints", config.arm.dof()),
            ));
        }
        let canvas = ArmCanvas::new(&config.arm, config.image_size);
        let (q, goal) = (config.start.clone(), config.goal.clone());
        let (target, prev) = (vec![0.0; q.len()], vec![0.0; q.len()]);
        let mut w = Self { config, dynamics, canvas, q, goal, obstacles: Vec::new(), target, prev };
        if w.config.obstacles.enabled() {
            // Ranges that leave too few collision-free episodes fail here, not in `reset`.
            let mut rng = SplitMix64::new(0);
            if let Err((found, draws)) = crate::world::probe_draws(|b| w.draw_free_episode(&mut rng, b)) {
                return Err(bad(
                    "obstacles",
                    format!("{:?}", w.config.obstacles),
                    format!(
                        "ranges that leave a collision-free start and goal in at least one draw of {} \
                         ({found} of {} episodes found in {draws} draws)",
                        crate::world::MIN_ONE_IN,
                        crate::world::PROBE_EPISODES
                    ),
                ));
            }
            w.q = w.config.start.clone();
            w.goal = w.config.goal.clone();
            w.obstacles.clear();
        }
        w.dynamics.reset(&w.q)?;
        Ok(w)
    }

    /// The world's parameters.
    pub fn config(&self) -> &ReacherConfig {
        &self.config
    }

    /// The joint angles.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// The goal configuration.
    pub fn goal(&self) -> &[f64] {
        &self.goal
    }

    /// The simulator's name.
    pub fn sim_name(&self) -> &'static str {
        self.dynamics.name()
    }

    /// The obstacles of the current episode.
    pub fn obstacles(&self) -> &[Circle] {
        &self.obstacles
    }

    /// Whether the straight joint-space motion from `a` to `b` touches an obstacle, checked at
    /// `b` and at the `n - 1` states between, `n = ceil(‖b − a‖₂ / obstacles.resolution)`.
    pub fn motion_collides(&self, a: &[f64], b: &[f64]) -> bool {
        if self.obstacles.is_empty() {
            return false;
        }
        let arm = &self.config.arm;
        let d: f64 = a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
        let n = ((d / self.config.obstacles.resolution).ceil() as usize).max(1);
        let mut q = vec![0.0; a.len()];
        (1..=n).any(|i| {
            let t = i as f64 / n as f64;
            for ((o, p), e) in q.iter_mut().zip(a).zip(b) {
                *o = p + (e - p) * t;
            }
            arm.collides(&q, &self.obstacles)
        })
    }

    fn draw_obstacles(&mut self, rng: &mut SplitMix64) {
        let o = &self.config.obstacles;
        let arm = &self.config.arm;
        let reach: f64 = arm.link_lengths.iter().sum();
        if !o.fixed.is_empty() {
            self.obstacles = o
                .fixed
                .iter()
                .map(|&[cx, cy, r]| Circle { center: [f32_exact(cx), f32_exact(cy)], radius: f32_exact(r) })
                .collect();
            return;
        }
        let n = o.count[0] + rng.below((o.count[1] - o.count[0] + 1) as u64) as usize;
        self.obstacles = (0..n)
            .map(|_| {
                let d = reach * (o.distance[0] + (o.distance[1] - o.distance[0]) * rng.uniform());
                let a = std::f64::consts::TAU * rng.uniform();
                let r = o.radius[0] + (o.radius[1] - o.radius[0]) * rng.uniform();
                Circle {
                    center: [f32_exact(arm.base[0] + d * a.cos()), f32_exact(arm.base[1] + d * a.sin())],
                    radius: f32_exact(r),
                }
            })
            .collect();
    }

    /// Draws obstacles, start and goal until start and goal are `clearance` clear of them, apart, and (with
    /// `detour`) their straight motion collides, at most `budget` times: the draws used, or `None`.
    fn draw_free_episode(&mut self, rng: &mut SplitMix64, budget: usize) -> Option<usize> {
        let arm = PlanarArm {
            link_radius: self.config.arm.link_radius + self.config.obstacles.clearance,
            ..self.config.arm.clone()
        };
        for n in 1..=budget {
            self.draw_obstacles(rng);
            self.draw_episode(rng);
            if arm.collides(&self.q, &self.obstacles)
                || arm.collides(&self.goal, &self.obstacles)
                || self.at_goal()
            {
                continue;
            }
            if self.config.obstacles.detour && !self.motion_collides(&self.q, &self.goal) {
                continue;
            }
            return Some(n);
        }
        None
    }

    fn uniform_q(&self, rng: &mut SplitMix64) -> Vec<f64> {
        self.config
            .arm
            .joint_limits
            .iter()
            .map(|[lo, hi]| f32_exact(lo + (hi - lo) * rng.uniform()))
            .collect()
    }

    fn draw_episode(&mut self, rng: &mut SplitMix64) {
        match self.config.task {
            ReacherTask::Random => {
                self.goal = self.uniform_q(rng);
                self.q = self.uniform_q(rng);
            }
            ReacherTask::FixedStart => {
                self.goal = self.uniform_q(rng);
                self.q = self.config.start.iter().map(|&v| f32_exact(v)).collect();
            }
            ReacherTask::FixedGoal => {
                self.goal = self.config.goal.iter().map(|&v| f32_exact(v)).collect();
                self.q = self.uniform_q(rng);
            }
        }
    }

    fn angles_from(&self, what: &'static str, v: &[f32]) -> Result<Vec<f64>> {
        let n = self.config.arm.dof();
        if v.len() != n {
            return Err(WorldError::Shape { what, expected: n, got: v.len() });
        }
        let mut q = Vec::with_capacity(n);
        for (i, (&a, &[lo, hi])) in v.iter().zip(&self.config.arm.joint_limits).enumerate() {
            let a64 = f64::from(a);
            // Limits are compared at f32 precision: a limit of ±π is stored as the nearest f32.
            if !(a.is_finite() && a64 >= f32_exact(lo).min(lo) && a64 <= f32_exact(hi).max(hi)) {
                return Err(WorldError::OutOfRange {
                    what,
                    index: i,
                    value: a,
                    expected: format!("an angle within the joint limits [{lo}, {hi}]"),
                });
            }
            q.push(a64);
        }
        Ok(q)
    }

    /// The end effector's position for configuration `q`, in the plane.
    pub fn end_effector(&self, q: &[f64]) -> [f64; 2] {
        self.config.arm.links(q).last().map_or(self.config.arm.base, |(_, to)| to)
    }
}

impl World for ReacherWorld {
    fn spec(&self) -> WorldSpec {
        let n = self.config.arm.dof();
        WorldSpec {
            name: Self::NAME,
            state_dim: n,
            env_dim: self.config.env_dim(),
            action_dim: n,
            image_height: self.config.image_size,
            image_width: self.config.image_size,
            discrete_actions: false,
        }
    }

    /// Draws start and goal as [`ReacherConfig::task`] says, redrawing the uniform ones until
    /// the start is outside the goal tolerance, so that every episode has at least one step.
    /// With obstacles, the obstacles are drawn first and everything is redrawn until start and
    /// goal are free of them (and, with `detour`, the straight motion between them is not).
    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut rng = SplitMix64::new(seed);
        if self.config.obstacles.enabled() {
            // The constructor found one valid draw; ranges that leave very few fail here.
            if self.draw_free_episode(&mut rng, MAX_DRAWS).is_none() {
                return Err(bad(
                    "obstacles",
                    format!("{:?}", self.config.obstacles),
                    format!(
                        "ranges that leave a collision-free start and goal (none in {MAX_DRAWS} draws for episode seed {seed})"
                    ),
                ));
            }
        } else {
            loop {
                self.draw_episode(&mut rng);
                if !self.at_goal() {
                    break;
                }
            }
        }
        self.dynamics.reset(&self.q)
    }

    /// Obstacles, start and goal drawn independently: the arm may touch an obstacle or sit on
    /// its goal, so the autoencoder sees those pictures too.
    fn sample_scene(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        if self.config.obstacles.enabled() {
            self.draw_obstacles(&mut rng);
        }
        self.draw_episode(&mut rng);
        self.dynamics.reset(&self.q).expect("the arm's own joint count");
    }

    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()> {
        let n = self.config.arm.dof();
        let dy = self.config.env_dim();
        if y.len() != dy {
            return Err(WorldError::Shape { what: "y", expected: dy, got: y.len() });
        }
        let q = self.angles_from("x", x)?;
        let goal = self.angles_from("y", &y[..n])?;
        let mut obstacles = Vec::new();
        for (k, slot) in y[n..].chunks_exact(4).enumerate() {
            let at = n + 4 * k;
            let out_of_range = |index: usize, expected: &str| WorldError::OutOfRange {
                what: "y",
                index,
                value: y[index],
                expected: expected.into(),
            };
            match slot[3] {
                0.0 => {}
                1.0 => {
                    if !(slot[0].is_finite() && slot[1].is_finite()) {
                        let i = if slot[0].is_finite() { at + 1 } else { at };
                        return Err(out_of_range(i, "a finite obstacle centre"));
                    }
                    if !(slot[2].is_finite() && slot[2] >= 0.0) {
                        return Err(out_of_range(at + 2, "a finite obstacle radius >= 0"));
                    }
                    obstacles.push(Circle {
                        center: [f64::from(slot[0]), f64::from(slot[1])],
                        radius: f64::from(slot[2]),
                    });
                }
                _ => return Err(out_of_range(at + 3, "an obstacle slot's present flag, 0 or 1")),
            }
        }
        self.q = q;
        self.goal = goal;
        self.obstacles = obstacles;
        self.dynamics.reset(&self.q)
    }

    fn x(&self) -> Vec<f32> {
        self.q.iter().map(|&v| v as f32).collect()
    }

    fn y(&self) -> Vec<f32> {
        let mut y: Vec<f32> = self.goal.iter().map(|&v| v as f32).collect();
        for k in 0..self.config.obstacles.count[1] {
            match self.obstacles.get(k) {
                Some(c) => y.extend([c.center[0] as f32, c.center[1] as f32, c.radius as f32, 1.0]),
                None => y.extend([0.0; 4]),
            }
        }
        y
    }

    /// Non-finite components are an error; others are clipped to `±max_step`.
    fn step(&mut self, u: &[f32]) -> Result<Step> {
        let n = self.q.len();
        if u.len() != n {
            return Err(WorldError::Shape { what: "u", expected: n, got: u.len() });
        }
        let m = self.config.max_step;
        let mut refused = false;
        for (i, &c) in u.iter().enumerate() {
            if !c.is_finite() {
                return Err(WorldError::OutOfRange {
                    what: "u",
                    index: i,
                    value: c,
                    expected: "a finite joint change".into(),
                });
            }
            let [lo, hi] = self.config.arm.joint_limits[i];
            let t = self.q[i] + f64::from(c).clamp(-m, m);
            refused |= t < lo || t > hi;
            self.target[i] = t.clamp(lo, hi);
        }
        self.prev.copy_from_slice(&self.q);
        let mut reached = std::mem::take(&mut self.q);
        self.dynamics.step(&self.target, &mut reached)?;
        for v in &mut reached {
            *v = f32_exact(*v);
        }
        self.q = reached;
        let collided = self.motion_collides(&self.prev, &self.q);
        Ok(Step { x: self.x(), done: self.at_goal(), refused, collided })
    }

    fn at_goal(&self) -> bool {
        let d2: f64 = self.q.iter().zip(&self.goal).map(|(a, b)| (a - b) * (a - b)).sum();
        d2.sqrt() <= self.config.goal_tolerance
    }

    fn render(&self, image: &mut [u8]) -> Result<()> {
        let goal = self.config.ghost.then_some(self.goal.as_slice());
        self.canvas.draw(&self.config.arm, &self.q, &self.goal, goal, &self.obstacles, image)
    }

    fn success_threshold(&self) -> f64 {
        self.config.goal_tolerance
    }

    /// The goal angles, then one slot per circle: `(cx, cy, r, present)`; the joints within
    /// their limits, each action component within `±max_step`.
    fn layout(&self) -> Layout {
        let limits = &self.config.arm.joint_limits;
        let joints = Bounds {
            low: limits.iter().map(|l| l[0] as f32).collect(),
            high: limits.iter().map(|l| l[1] as f32).collect(),
        };
        let inf = f32::INFINITY;
        Layout {
            goal_dim: limits.len(),
            slot_width: 4,
            x: joints.clone(),
            goal: joints,
            slot: Bounds { low: vec![-inf, -inf, 0.0, 0.0], high: vec![inf, inf, inf, 1.0] },
            max_step: Some(self.config.max_step),
        }
    }

    /// The end effector's pixel.
    fn robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        let q: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
        let p = self.canvas.to_pixel(self.end_effector(&q));
        [p[0] as f32, p[1] as f32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world(task: ReacherTask) -> ReacherWorld {
        ReacherWorld::kinematic(ReacherConfig { task, ..ReacherConfig::default() }).unwrap()
    }

    #[test]
    fn steps_are_clipped_and_limits_refuse() {
        let mut w = world(ReacherTask::FixedGoal);
        w.set_state(&[0.0, 2.4, 0.0], &[0.6, 1.1, -0.9]).unwrap();
        let s = w.step(&[0.5, 0.3, -0.1]).unwrap();
        assert!(s.refused, "joint 1 would pass its limit 2.5");
        assert_eq!(s.x, vec![0.15, 2.5, -0.1]);
        let s = w.step(&[-0.1, -0.1, 0.0]).unwrap();
        assert!(!s.refused);
        assert!((s.x[0] - 0.05).abs() < 1e-6 && (s.x[1] - 2.4).abs() < 1e-6);
        assert!(w.step(&[f32::NAN, 0.0, 0.0]).is_err());
        assert!(w.step(&[0.0, 0.0]).is_err());
        w.set_state(&[0.6, 1.1, -0.85], &[0.6, 1.1, -0.9]).unwrap();
        assert!(w.at_goal());
        assert!(w.set_state(&[0.0, 2.6, 0.0], &[0.0; 3]).is_err());
        assert!(w.set_state(&[0.0, 0.0, 0.0], &[0.0, f32::NAN, 0.0]).is_err());
    }

    #[test]
    fn tasks_fix_what_they_say_and_reset_is_seeded() {
        let cfg = ReacherConfig::default();
        let mut a = world(ReacherTask::FixedGoal);
        let mut b = world(ReacherTask::FixedGoal);
        for seed in 0..200 {
            a.reset(seed).unwrap();
            b.reset(seed).unwrap();
            assert_eq!((a.x(), a.y()), (b.x(), b.y()));
            assert_eq!(a.y(), cfg.goal.iter().map(|&v| v as f32).collect::<Vec<_>>());
            assert!(!a.at_goal());
            assert!(cfg.arm.within_limits(a.q()));
        }
        let mut s = world(ReacherTask::FixedStart);
        s.reset(3).unwrap();
        assert_eq!(s.x(), cfg.start.iter().map(|&v| v as f32).collect::<Vec<_>>());
        let mut r = world(ReacherTask::Random);
        r.reset(3).unwrap();
        let y0 = r.y();
        r.reset(4).unwrap();
        assert_ne!(r.y(), y0);
    }

    #[test]
    fn config_errors_name_the_field() {
        let e = ReacherWorld::kinematic(ReacherConfig { image_size: 100, ..Default::default() }).unwrap_err();
        assert!(e.to_string().starts_with("reacher.image_size = 100"), "{e}");
        let e = ReacherWorld::kinematic(ReacherConfig { goal: vec![0.0, 3.0, 0.0], ..Default::default() })
            .unwrap_err();
        assert!(e.to_string().contains("reacher.goal"), "{e}");
        let mut cfg = ReacherConfig::default();
        cfg.arm.link_lengths[1] = -1.0;
        let e = ReacherWorld::kinematic(cfg).unwrap_err();
        assert!(e.to_string().starts_with("reacher.arm.link_lengths"), "{e}");
        let e = ReacherWorld::with_dynamics(ReacherConfig::default(), Box::new(KinematicArm::new(2)))
            .unwrap_err();
        assert!(e.to_string().contains("reacher.sim"), "{e}");
    }

    fn obstacle_world(detour: bool) -> ReacherWorld {
        let mut cfg = ReacherConfig::default();
        cfg.obstacles.count = [1, 3];
        cfg.obstacles.detour = detour;
        ReacherWorld::kinematic(cfg).unwrap()
    }

    #[test]
    fn obstacle_episodes_are_free_at_both_ends_and_y_carries_the_slots() {
        let mut w = obstacle_world(true);
        assert_eq!(w.spec().env_dim, 3 + 4 * 3);
        for seed in 0..500 {
            w.reset(seed).unwrap();
            let n = w.obstacles().len();
            assert!((1..=3).contains(&n));
            // Start and goal keep the clearance (0.05) from every obstacle.
            let arm = PlanarArm { link_radius: 0.08 + 0.049, ..w.config().arm.clone() };
            assert!(
                !arm.collides(w.q(), w.obstacles()) && !arm.collides(w.goal(), w.obstacles()),
                "seed {seed}"
            );
            assert!(w.motion_collides(w.q(), w.goal()), "detour: the straight motion must collide");
            let y = w.y();
            assert_eq!(y.len(), 15);
            for k in 0..3 {
                assert_eq!(y[3 + 4 * k + 3], if k < n { 1.0 } else { 0.0 });
            }
            // set_state round-trips (x, y) exactly.
            let (x0, y0) = (w.x(), w.y());
            let mut v = obstacle_world(false);
            v.set_state(&x0, &y0).unwrap();
            assert_eq!((v.x(), v.y(), v.obstacles().to_vec()), (x0, y0, w.obstacles().to_vec()));
        }
    }

    #[test]
    fn obstacle_ranges_that_leave_no_free_episode_are_errors_not_panics() {
        let mut cfg = ReacherConfig::default();
        cfg.obstacles.count = [1, 3];
        cfg.obstacles.radius = [2.0, 3.0];
        cfg.obstacles.detour = true;
        let e = ReacherWorld::kinematic(cfg).unwrap_err().to_string();
        assert!(e.contains("reacher.obstacles") && e.contains("0 of 8 episodes"), "{e}");
        // A reset that finds no free draw (its ranges changed after the check) fails the same way.
        let mut w = obstacle_world(true);
        w.config.obstacles.radius = [2.0, 3.0];
        let e = w.reset(3).unwrap_err().to_string();
        assert!(e.contains("reacher.obstacles") && e.contains("episode seed 3"), "{e}");
    }

    #[test]
    fn steps_through_an_obstacle_are_flagged_and_bad_slots_refused() {
        let mut w = obstacle_world(false);
        // Arm straight along +x; a circle of radius 0.2 at (1.5, 0.45) is 0.45 > 0.2 + 0.08 from
        // it. Turning joint 0 by +0.15 rad lifts the arm's point at 1.5 to (1.483, 0.224), 0.23
        // from the centre: a contact.
        let y = [0.6, 1.1, -0.9, 1.5, 0.45, 0.2, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        w.set_state(&[0.0, 0.0, 0.0], &y).unwrap();
        assert!(!w.config().arm.collides(w.q(), w.obstacles()));
        let s = w.step(&[0.15, 0.0, 0.0]).unwrap();
        assert!(s.collided, "the links sweep through the circle at (1.5, 0.45)");
        let s = w.step(&[-0.15, 0.0, 0.0]).unwrap();
        assert!(s.collided);
        let s = w.step(&[-0.15, 0.0, 0.0]).unwrap();
        assert!(!s.collided, "moving away, below the x axis");
        // The obstacle is drawn, the free space is not.
        let mut img = vec![0u8; 64 * 64];
        w.render(&mut img).unwrap();
        let canvas = ArmCanvas::new(&w.config().arm, 64);
        let [c, r] = canvas.to_pixel([1.5, 0.5]);
        assert_eq!(img[r as usize * 64 + c as usize], crate::OBSTACLE);
        let mut bad = y;
        bad[6] = 0.5;
        assert!(w.set_state(&[0.0; 3], &bad).unwrap_err().to_string().contains("y[6]"));
        let mut bad = y;
        bad[5] = -0.1;
        assert!(w.set_state(&[0.0; 3], &bad).unwrap_err().to_string().contains("radius"));
        assert!(w.set_state(&[0.0; 3], &y[..3]).is_err(), "y without its slots");
        // A fixed layout: the same circles in every episode.
        let mut cfg = ReacherConfig::default();
        cfg.obstacles.count = [2, 2];
        cfg.obstacles.fixed = vec![[1.2, 1.2, 0.25], [-1.4, 0.6, 0.2]];
        let mut f = ReacherWorld::kinematic(cfg.clone()).unwrap();
        for seed in 0..20 {
            f.reset(seed).unwrap();
            assert_eq!(f.obstacles().len(), 2);
            assert_eq!(f.y()[3..], [1.2, 1.2, 0.25, 1.0, -1.4, 0.6, 0.2, 1.0]);
        }
        cfg.obstacles.count = [1, 2];
        let e = ReacherWorld::kinematic(cfg.clone()).unwrap_err();
        assert!(e.to_string().starts_with("reacher.obstacles.count"), "{e}");
        cfg.obstacles.count = [2, 2];
        cfg.obstacles.fixed[1][2] = -0.2;
        let e = ReacherWorld::kinematic(cfg).unwrap_err();
        assert!(e.to_string().starts_with("reacher.obstacles.fixed"), "{e}");
        // A range that leaves no free goal is refused when the world is built.
        let mut cfg = ReacherConfig::default();
        cfg.obstacles.count = [16, 16];
        cfg.obstacles.radius = [2.0, 2.0];
        let e = ReacherWorld::kinematic(cfg).unwrap_err();
        assert!(e.to_string().starts_with("reacher.obstacles"), "{e}");
    }
}
