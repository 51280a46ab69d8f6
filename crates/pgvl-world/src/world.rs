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

/// Low and high bounds of a vector, one pair per component (infinite where the world does not
/// bound a value).
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Lower bounds.
    pub low: Vec<f32>,
    /// Upper bounds.
    pub high: Vec<f32>,
}

impl Bounds {
    /// `n` unbounded components.
    pub fn open(n: usize) -> Self {
        Self { low: vec![f32::NEG_INFINITY; n], high: vec![f32::INFINITY; n] }
    }
    /// `n` components within `[low, high]`.
    pub fn uniform(n: usize, low: f32, high: f32) -> Self {
        Self { low: vec![low; n], high: vec![high; n] }
    }
}

/// How a world's `y` divides into the goal and fixed-width obstacle slots, and what `x`, the
/// goal, a slot and an action range over: what a program that shows the state as named, bounded
/// fields reads (the Python package's observation and action spaces).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The goal's length: `y[..goal_dim]`.
    pub goal_dim: usize,
    /// One obstacle slot's length (0: no slots); `y[goal_dim..]` is the slots, one after another.
    pub slot_width: usize,
    /// Bounds of `x`.
    pub x: Bounds,
    /// Bounds of the goal.
    pub goal: Bounds,
    /// Bounds of one obstacle slot.
    pub slot: Bounds,
    /// The largest step per action component for continuous actions (`None`: discrete actions,
    /// or unbounded ones).
    pub max_step: Option<f64>,
}

impl Layout {
    /// The layout of a world that says nothing more than its spec: `y` is all goal, nothing is
    /// bounded.
    pub fn open(spec: &WorldSpec) -> Self {
        Self {
            goal_dim: spec.env_dim,
            slot_width: 0,
            x: Bounds::open(spec.state_dim),
            goal: Bounds::open(spec.env_dim),
            slot: Bounds::open(0),
            max_step: None,
        }
    }

    /// The number of obstacle slots in a `y` of `env_dim` values.
    pub fn slots(&self, env_dim: usize) -> usize {
        env_dim.saturating_sub(self.goal_dim).checked_div(self.slot_width).unwrap_or(0)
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

/// Episodes a world with obstacles draws when it is built, to check that its ranges leave
/// enough valid episodes ([`probe_draws`]).
pub(crate) const PROBE_EPISODES: usize = 8;

/// The rarest valid draw a world with obstacles accepts: one in this many. Below it, a reset's
/// bounded redraws would fail on some episode of a large split.
pub(crate) const MIN_ONE_IN: usize = 3_000;

/// Draws [`PROBE_EPISODES`] valid episodes with `draw(budget)` (the draws it used, or `None`
/// when none of `budget` draws was valid) within `PROBE_EPISODES * MIN_ONE_IN` draws in all.
/// `Err((found, draws))` when they did not fit.
pub(crate) fn probe_draws(
    mut draw: impl FnMut(usize) -> Option<usize>,
) -> std::result::Result<(), (usize, usize)> {
    let budget = PROBE_EPISODES * MIN_ONE_IN;
    let mut used = 0;
    for found in 0..PROBE_EPISODES {
        match draw(budget - used) {
            Some(n) => used += n,
            None => return Err((found, budget)),
        }
    }
    Ok(())
}

/// A world with a Gymnasium-like face: `reset(seed)`, `step(u)`, `render()`.
///
/// The state is `(x, y)`: the robot state and the environment state of the paper's Table I.
/// Implementations are cheap to clone, so parallel code gives each thread its own copy.
pub trait World: Clone + Send + Sync {
    /// The world's shapes.
    fn spec(&self) -> WorldSpec;

    /// Starts an episode: draws a start state and an environment (goal, obstacles) from `seed`.
    /// The same seed always gives the same episode. Fails (an `InvalidConfig` naming the
    /// world's field) when the config leaves no valid episode to draw from this seed.
    fn reset(&mut self, seed: u64) -> Result<()>;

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

    /// How `y` divides and what the state's values range over; by default `y` is all goal and
    /// nothing is bounded.
    fn layout(&self) -> Layout {
        Layout::open(&self.spec())
    }

    /// An RGB view of the current state to look at (`image_height * image_width * 3` bytes,
    /// row-major), for a world that has one besides the image its policies see (the Panda's
    /// shaded view beside its depth image); `Ok(false)` (the default) when it has none, and
    /// `rgb` is left alone.
    fn render_rgb(&self, rgb: &mut [u8]) -> Result<bool> {
        let _ = rgb;
        Ok(false)
    }

    /// The distance (metres) between where the robot's hand is at states `a` and `b`, for a world
    /// whose goal is also a place in the workspace (the Panda's tool centre point: MπNets'
    /// position error); `None` (the default) for the others.
    fn hand_distance(&self, a: &[f32], b: &[f32]) -> Option<f64> {
        let _ = (a, b);
        None
    }
}

/// A [`World`] behind a pointer, for worlds defined outside this crate: every `World` that is
/// `Debug + 'static` is one, and [`register_world`] makes [`AnyWorld::from_meta`] build it from a
/// dataset's or a checkpoint's metadata. Its methods carry a `dyn_` prefix, so that code with
/// both traits in scope calls a world's own methods unambiguously.
pub trait DynWorld: Send + Sync + std::fmt::Debug {
    /// [`World::spec`].
    fn dyn_spec(&self) -> WorldSpec;
    /// [`World::reset`].
    fn dyn_reset(&mut self, seed: u64) -> Result<()>;
    /// [`World::sample_scene`].
    fn dyn_sample_scene(&mut self, seed: u64);
    /// [`World::set_state`].
    fn dyn_set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()>;
    /// [`World::x`].
    fn dyn_x(&self) -> Vec<f32>;
    /// [`World::y`].
    fn dyn_y(&self) -> Vec<f32>;
    /// [`World::step`].
    fn dyn_step(&mut self, u: &[f32]) -> Result<Step>;
    /// [`World::at_goal`].
    fn dyn_at_goal(&self) -> bool;
    /// [`World::render`].
    fn dyn_render(&self, image: &mut [u8]) -> Result<()>;
    /// [`World::robot_pixel`].
    fn dyn_robot_pixel(&self, x: &[f32]) -> [f32; 2];
    /// [`World::success_threshold`].
    fn dyn_success_threshold(&self) -> f64;
    /// [`World::layout`].
    fn dyn_layout(&self) -> Layout;
    /// [`World::render_rgb`].
    fn dyn_render_rgb(&self, rgb: &mut [u8]) -> Result<bool>;
    /// [`World::hand_distance`].
    fn dyn_hand_distance(&self, a: &[f32], b: &[f32]) -> Option<f64>;
    /// The world as [`std::any::Any`], to recover its own type.
    fn dyn_as_any(&self) -> &dyn std::any::Any;
    /// A boxed copy.
    fn box_clone(&self) -> Box<dyn DynWorld>;
}

impl<W: World + std::fmt::Debug + 'static> DynWorld for W {
    fn dyn_spec(&self) -> WorldSpec {
        World::spec(self)
    }
    fn dyn_reset(&mut self, seed: u64) -> Result<()> {
        World::reset(self, seed)
    }
    fn dyn_sample_scene(&mut self, seed: u64) {
        World::sample_scene(self, seed)
    }
    fn dyn_set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()> {
        World::set_state(self, x, y)
    }
    fn dyn_x(&self) -> Vec<f32> {
        World::x(self)
    }
    fn dyn_y(&self) -> Vec<f32> {
        World::y(self)
    }
    fn dyn_step(&mut self, u: &[f32]) -> Result<Step> {
        World::step(self, u)
    }
    fn dyn_at_goal(&self) -> bool {
        World::at_goal(self)
    }
    fn dyn_render(&self, image: &mut [u8]) -> Result<()> {
        World::render(self, image)
    }
    fn dyn_robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        World::robot_pixel(self, x)
    }
    fn dyn_success_threshold(&self) -> f64 {
        World::success_threshold(self)
    }
    fn dyn_layout(&self) -> Layout {
        World::layout(self)
    }
    fn dyn_render_rgb(&self, rgb: &mut [u8]) -> Result<bool> {
        World::render_rgb(self, rgb)
    }
    fn dyn_hand_distance(&self, a: &[f32], b: &[f32]) -> Option<f64> {
        World::hand_distance(self, a, b)
    }
    fn dyn_as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn box_clone(&self) -> Box<dyn DynWorld> {
        Box::new(self.clone())
    }
}

impl Clone for Box<dyn DynWorld> {
    fn clone(&self) -> Self {
        self.box_clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A draw that is valid once in every `one_in` draws.
    fn every(one_in: usize) -> impl FnMut(usize) -> Option<usize> {
        move |budget| (one_in <= budget).then_some(one_in)
    }

    #[test]
    fn the_probe_accepts_draws_down_to_its_rate_and_no_rarer() {
        assert_eq!(probe_draws(every(1)), Ok(()));
        assert_eq!(probe_draws(every(MIN_ONE_IN)), Ok(()));
        let budget = PROBE_EPISODES * MIN_ONE_IN;
        // Seven episodes fit the budget, the eighth does not.
        assert_eq!(probe_draws(every(MIN_ONE_IN + 400)), Err((7, budget)));
        assert_eq!(probe_draws(|_| None), Err((0, budget)));
    }
}
