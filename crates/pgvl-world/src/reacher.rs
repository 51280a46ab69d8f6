//! The reacher of the paper's second experiment (Section III-B): a planar arm of revolute
//! joints that moves from a start configuration to a goal configuration, seen from above.

use serde::{Deserialize, Serialize};

use crate::render::ArmCanvas;
use crate::{ArmDynamics, KinematicArm, PlanarArm, Result, SplitMix64, Step, World, WorldError, WorldSpec};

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
    /// The name written in configs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Kinematic => "kinematic",
            Self::Mujoco => "mujoco",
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
        Ok(())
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
    // Scratch for the simulator's target and result.
    target: Vec<f64>,
}

fn f32_exact(v: f64) -> f64 {
    f64::from(v as f32)
}

impl ReacherWorld {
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
        let target = vec![0.0; q.len()];
        let mut w = Self { config, dynamics, canvas, q, goal, target };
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
            name: "reacher",
            state_dim: n,
            env_dim: n,
            action_dim: n,
            image_height: self.config.image_size,
            image_width: self.config.image_size,
            discrete_actions: false,
        }
    }

    /// Draws start and goal as [`ReacherConfig::task`] says, redrawing the uniform ones until
    /// the start is outside the goal tolerance, so that every episode has at least one step.
    fn reset(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        loop {
            self.draw_episode(&mut rng);
            if !self.at_goal() {
                break;
            }
        }
        self.dynamics.reset(&self.q).expect("the arm's own joint count");
    }

    fn sample_scene(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        self.draw_episode(&mut rng);
        self.dynamics.reset(&self.q).expect("the arm's own joint count");
    }

    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()> {
        let q = self.angles_from("x", x)?;
        self.goal = self.angles_from("y", y)?;
        self.q = q;
        self.dynamics.reset(&self.q)
    }

    fn x(&self) -> Vec<f32> {
        self.q.iter().map(|&v| v as f32).collect()
    }

    fn y(&self) -> Vec<f32> {
        self.goal.iter().map(|&v| v as f32).collect()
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
        let mut reached = std::mem::take(&mut self.q);
        self.dynamics.step(&self.target, &mut reached)?;
        for v in &mut reached {
            *v = f32_exact(*v);
        }
        self.q = reached;
        Ok(Step { x: self.x(), done: self.at_goal(), refused })
    }

    fn at_goal(&self) -> bool {
        let d2: f64 = self.q.iter().zip(&self.goal).map(|(a, b)| (a - b) * (a - b)).sum();
        d2.sqrt() <= self.config.goal_tolerance
    }

    fn render(&self, image: &mut [u8]) -> Result<()> {
        let goal = self.config.ghost.then_some(self.goal.as_slice());
        self.canvas.draw(&self.config.arm, &self.q, &self.goal, goal, image)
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
            a.reset(seed);
            b.reset(seed);
            assert_eq!((a.x(), a.y()), (b.x(), b.y()));
            assert_eq!(a.y(), cfg.goal.iter().map(|&v| v as f32).collect::<Vec<_>>());
            assert!(!a.at_goal());
            assert!(cfg.arm.within_limits(a.q()));
        }
        let mut s = world(ReacherTask::FixedStart);
        s.reset(3);
        assert_eq!(s.x(), cfg.start.iter().map(|&v| v as f32).collect::<Vec<_>>());
        let mut r = world(ReacherTask::Random);
        r.reset(3);
        let y0 = r.y();
        r.reset(4);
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
}
