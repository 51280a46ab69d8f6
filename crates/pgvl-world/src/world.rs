use crate::Result;

/// The static shape of a world: what a dataset, a network or a rollout needs to know about it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorldSpec {
    /// The world's name as written in configs and dataset metadata (`grid`, `reacher`).
    pub name: &'static str,
    /// Length of the robot state `x`.
    pub state_dim: usize,
    /// Length of the environment state `y` (goal, obstacles).
    pub env_dim: usize,
    /// Length of the action `u`.
    pub action_dim: usize,
    /// Image height in pixels.
    pub image_height: usize,
    /// Image width in pixels.
    pub image_width: usize,
    /// Whether actions take discrete values (the grid's {-1, 0, 1} per component).
    pub discrete_actions: bool,
}

impl WorldSpec {
    /// Pixels in one image (`image_height * image_width`).
    pub fn image_len(&self) -> usize {
        self.image_height * self.image_width
    }
}

/// What one [`World::step`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The robot state after the action.
    pub x: Vec<f32>,
    /// Whether the episode ended: the goal test holds in the new state.
    pub done: bool,
    /// Whether the world refused (part of) the action, e.g. a move off the grid.
    pub refused: bool,
    /// Whether the motion of this step touched an obstacle (always false in a world without
    /// obstacles). The robot is not stopped: a rollout that collides carries on, and the
    /// evaluation counts it.
    pub collided: bool,
}

/// A world with a Gymnasium-like face: `reset(seed)`, `step(u)`, `render()`.
///
/// The state is `(x, y)`: the robot state and the environment state of the paper's Table I.
/// Implementations are cheap to clone, so parallel code gives each thread its own copy.
pub trait World: Clone + Send + Sync {
    /// The world's shapes.
    fn spec(&self) -> WorldSpec;

    /// Starts an episode: draws a start state and an environment (goal, obstacles) from `seed`.
    /// The same seed always gives the same episode.
    fn reset(&mut self, seed: u64);

    /// Draws a robot state and an environment independently of each other from `seed`, for
    /// unlabelled image sets (the autoencoder's `D_auto`): unlike [`World::reset`], the robot may
    /// already be at the goal.
    fn sample_scene(&mut self, seed: u64);

    /// Puts the world into state `(x, y)`, e.g. a dataset's step, checking shapes and ranges.
    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()>;

    /// The robot state `x`.
    fn x(&self) -> Vec<f32>;

    /// The environment state `y`.
    fn y(&self) -> Vec<f32>;

    /// Applies action `u` (length [`WorldSpec::action_dim`]) and returns the new state.
    fn step(&mut self, u: &[f32]) -> Result<Step>;

    /// Whether the robot is at the goal.
    fn at_goal(&self) -> bool;

    /// Draws the current state into `image` (row-major, `image_height * image_width` bytes).
    fn render(&self, image: &mut [u8]) -> Result<()>;

    /// Where robot state `x` appears in the image, as `(column, row)` pixel coordinates of its
    /// reference point (grid: the robot's centre cell), for drawing trajectories over frames.
    fn robot_pixel(&self, x: &[f32]) -> [f32; 2];

    /// The largest goal deviation (the distance in `x` between a rollout's end and the planner's,
    /// in the world's units) that counts as success: half a cell on the grid, the goal tolerance
    /// on the reacher, as in the paper's code.
    fn success_threshold(&self) -> f64;
}

/// Any of pgvl's worlds, for code that learns which one from a dataset's metadata.
// The reacher is larger than the grid; worlds are few (one per rollout), so boxing buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyWorld {
    /// The grid of the paper's first experiment.
    Grid(crate::GridWorld),
    /// The reacher of the paper's second experiment.
    Reacher(crate::ReacherWorld),
}

impl AnyWorld {
    /// Rebuilds the world that a dataset's metadata names: `name` (`grid`, `reacher`) and its
    /// parameters as JSON (`world_config`). The reacher comes on the analytic kinematic arm;
    /// swap in another simulator with [`crate::ReacherWorld::with_dynamics`].
    pub fn from_meta(name: &str, config_json: &str) -> Result<Self> {
        let parse_err = |e: serde_json::Error| crate::WorldError::InvalidConfig {
            world: "dataset",
            field: "world_config",
            value: format!("{config_json:.80}"),
            expected: format!("the `{name}` world's parameters as JSON ({e})"),
        };
        match name {
            "grid" => {
                Ok(Self::Grid(crate::GridWorld::new(serde_json::from_str(config_json).map_err(parse_err)?)?))
            }
            "reacher" => Ok(Self::Reacher(crate::ReacherWorld::kinematic(
                serde_json::from_str(config_json).map_err(parse_err)?,
            )?)),
            other => Err(crate::WorldError::InvalidConfig {
                world: "dataset",
                field: "world",
                value: other.to_string(),
                expected: "one of grid, reacher".into(),
            }),
        }
    }
}

macro_rules! each {
    ($self:expr, $w:ident => $e:expr) => {
        match $self {
            AnyWorld::Grid($w) => $e,
            AnyWorld::Reacher($w) => $e,
        }
    };
}

impl World for AnyWorld {
    fn spec(&self) -> WorldSpec {
        each!(self, w => w.spec())
    }
    fn reset(&mut self, seed: u64) {
        each!(self, w => w.reset(seed))
    }
    fn sample_scene(&mut self, seed: u64) {
        each!(self, w => w.sample_scene(seed))
    }
    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()> {
        each!(self, w => w.set_state(x, y))
    }
    fn x(&self) -> Vec<f32> {
        each!(self, w => w.x())
    }
    fn y(&self) -> Vec<f32> {
        each!(self, w => w.y())
    }
    fn step(&mut self, u: &[f32]) -> Result<Step> {
        each!(self, w => w.step(u))
    }
    fn at_goal(&self) -> bool {
        each!(self, w => w.at_goal())
    }
    fn render(&self, image: &mut [u8]) -> Result<()> {
        each!(self, w => w.render(image))
    }
    fn robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        each!(self, w => w.robot_pixel(x))
    }
    fn success_threshold(&self) -> f64 {
        each!(self, w => w.success_threshold())
    }
}
