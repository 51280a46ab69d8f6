//! [`AnyWorld`]: any world behind one type, the built-in ones by variant and the registered
//! ones (worlds defined outside this crate) by a boxed [`DynWorld`], rebuilt from a dataset's
//! metadata.

use crate::Result;
use crate::world::{DynWorld, Layout, Step, World, WorldSpec};

/// Builds a registered world from its parameters as JSON (a dataset's `world_config`), or says
/// why it cannot.
pub type WorldBuilder = fn(&str) -> std::result::Result<Box<dyn DynWorld>, String>;

static REGISTRY: std::sync::RwLock<Vec<(&'static str, WorldBuilder)>> = std::sync::RwLock::new(Vec::new());

/// Registers a world defined outside this crate under `name` (its [`WorldSpec::name`]), so that
/// [`AnyWorld::from_meta`] (and through it every dataset reader, checkpoint and evaluation)
/// rebuilds it from metadata. Registering a name again replaces its builder. Returns false (and
/// registers nothing) for the built-in names, `grid` and `reacher`.
///
/// ```ignore
/// pgvl_world::register_world("line", |json| Ok(Box::new(LineWorld::new(serde_json::from_str(json).map_err(|e| e.to_string())?))));
/// ```
pub fn register_world(name: &'static str, build: WorldBuilder) -> bool {
    if BUILT_IN.contains(&name) {
        return false;
    }
    let mut r = REGISTRY.write().unwrap_or_else(std::sync::PoisonError::into_inner);
    r.retain(|(n, _)| *n != name);
    r.push((name, build));
    true
}

/// The worlds of this crate, which [`register_world`] leaves alone.
const BUILT_IN: [&str; 2] = [crate::GridWorld::NAME, crate::ReacherWorld::NAME];

/// Any of pgvl's worlds, for code that learns which one from a dataset's metadata.
// The reacher is larger than the grid; worlds are few (one per rollout), so boxing buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyWorld {
    /// The grid of the paper's first experiment.
    Grid(crate::GridWorld),
    /// The reacher of the paper's second experiment.
    Reacher(crate::ReacherWorld),
    /// A world registered with [`register_world`].
    Other(Box<dyn DynWorld>),
}

impl AnyWorld {
    /// Rebuilds the world that a dataset's metadata names: `name` (`grid`, `reacher`, or one
    /// given to [`register_world`]) and its parameters as JSON (`world_config`). The reacher
    /// comes on the analytic kinematic arm; swap in another simulator with
    /// [`crate::ReacherWorld::with_dynamics`].
    pub fn from_meta(name: &str, config_json: &str) -> Result<Self> {
        let parse_err = |e: String| crate::WorldError::InvalidConfig {
            world: "dataset",
            field: "world_config",
            value: format!("{config_json:.80}"),
            expected: format!("the `{name}` world's parameters as JSON ({e})"),
        };
        let json = |e: serde_json::Error| parse_err(e.to_string());
        match name {
            crate::GridWorld::NAME => {
                Ok(Self::Grid(crate::GridWorld::new(serde_json::from_str(config_json).map_err(json)?)?))
            }
            crate::ReacherWorld::NAME => Ok(Self::Reacher(crate::ReacherWorld::kinematic(
                serde_json::from_str(config_json).map_err(json)?,
            )?)),
            other => {
                let (build, mut names) = {
                    let registry = REGISTRY.read().unwrap_or_else(std::sync::PoisonError::into_inner);
                    let build = registry.iter().find(|(n, _)| *n == other).map(|(_, b)| *b);
                    (build, registry.iter().map(|(n, _)| *n).collect::<Vec<_>>())
                };
                // Called without the lock held, so that a builder may register worlds itself.
                if let Some(build) = build {
                    let world = build(config_json).map_err(parse_err)?;
                    let built = world.dyn_spec().name;
                    if built != other {
                        return Err(parse_err(format!(
                            "the builder registered as `{other}` made a world named `{built}`"
                        )));
                    }
                    return Ok(Self::Other(world));
                }
                names.splice(0..0, BUILT_IN);
                Err(crate::WorldError::InvalidConfig {
                    world: "dataset",
                    field: "world",
                    value: other.to_string(),
                    expected: format!("one of {}", names.join(", ")),
                })
            }
        }
    }
}

impl AnyWorld {
    /// The world as its own type `W`, if it is one: how code written for one world (its expert)
    /// reaches it through `AnyWorld`.
    pub fn downcast_ref<W: 'static>(&self) -> Option<&W> {
        let any: &dyn std::any::Any = match self {
            Self::Grid(w) => w,
            Self::Reacher(w) => w,
            Self::Other(w) => w.dyn_as_any(),
        };
        any.downcast_ref()
    }
}

macro_rules! each {
    ($self:expr, $method:ident, $dyn_method:ident($($arg:expr),*)) => {
        match $self {
            AnyWorld::Grid(w) => w.$method($($arg),*),
            AnyWorld::Reacher(w) => w.$method($($arg),*),
            AnyWorld::Other(w) => w.$dyn_method($($arg),*),
        }
    };
}

impl World for AnyWorld {
    fn spec(&self) -> WorldSpec {
        each!(self, spec, dyn_spec())
    }
    fn reset(&mut self, seed: u64) -> Result<()> {
        each!(self, reset, dyn_reset(seed))
    }
    fn sample_scene(&mut self, seed: u64) {
        each!(self, sample_scene, dyn_sample_scene(seed))
    }
    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<()> {
        each!(self, set_state, dyn_set_state(x, y))
    }
    fn x(&self) -> Vec<f32> {
        each!(self, x, dyn_x())
    }
    fn y(&self) -> Vec<f32> {
        each!(self, y, dyn_y())
    }
    fn step(&mut self, u: &[f32]) -> Result<Step> {
        each!(self, step, dyn_step(u))
    }
    fn at_goal(&self) -> bool {
        each!(self, at_goal, dyn_at_goal())
    }
    fn render(&self, image: &mut [u8]) -> Result<()> {
        each!(self, render, dyn_render(image))
    }
    fn robot_pixel(&self, x: &[f32]) -> [f32; 2] {
        each!(self, robot_pixel, dyn_robot_pixel(x))
    }
    fn success_threshold(&self) -> f64 {
        each!(self, success_threshold, dyn_success_threshold())
    }
    fn layout(&self) -> Layout {
        each!(self, layout, dyn_layout())
    }
    fn render_rgb(&self, rgb: &mut [u8]) -> Result<bool> {
        each!(self, render_rgb, dyn_render_rgb(rgb))
    }
    fn hand_distance(&self, a: &[f32], b: &[f32]) -> Option<f64> {
        each!(self, hand_distance, dyn_hand_distance(a, b))
    }
}
