//! The cores of the Gymnasium environments: [`World`] (one world and its expert) and [`VecWorld`]
//! (many, stepped and rendered together with the interpreter detached).

use pgvl_data::{Expert, start_episode};
use pgvl_experiment::WorldExpert;
use pgvl_experiment::worlds::ExpertEpisode;
use pgvl_world::{AnyWorld, Step, World as _};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rayon::prelude::*;

use crate::{f32_bytes, f32s, guarded, keywords, py_err};

/// A world built from its name and keywords, with its expert and resolved config.
struct Built {
    world: AnyWorld,
    expert: WorldExpert,
    config: String,
}

fn build(name: &str, keywords_json: &str) -> PyResult<Built> {
    let origin = format!("pgvl world `{name}`: ");
    let table = keywords(keywords_json, &origin)?;
    (|| {
        let cfg = pgvl_experiment::plugin(name)?.resolve_keywords(table, &origin)?;
        Ok(Built { world: cfg.world()?, expert: cfg.expert(), config: cfg.to_json(false)? })
    })()
    .map_err(py_err)
}

/// One world and its expert's episode: what a single environment holds.
#[derive(Clone)]
struct Sim {
    world: AnyWorld,
    expert: WorldExpert,
    /// The expert's plan for the current episode, while the world follows it.
    plan: Option<ExpertEpisode>,
    /// The expert's answer for the current state, once asked (`Some(None)`: at its goal).
    asked: Option<Option<Vec<f32>>>,
}

impl Sim {
    fn reset(&mut self, seed: u64) -> Result<(), String> {
        let (plan, _) = start_episode(&mut self.world, &self.expert, seed).map_err(|e| e.to_string())?;
        self.plan = Some(plan);
        self.asked = None;
        Ok(())
    }

    fn set_state(&mut self, x: &[f32], y: &[f32]) -> Result<(), String> {
        self.world.set_state(x, y).map_err(|e| e.to_string())?;
        self.plan = None;
        self.asked = None;
        Ok(())
    }

    /// Steps the world; an action other than the expert's last answer ends the expert's plan (it
    /// plans again from the state reached when next asked).
    fn step(&mut self, u: &[f32]) -> Result<Step, String> {
        let followed = matches!(&self.asked, Some(Some(a)) if a.as_slice() == u);
        let step = self.world.step(u).map_err(|e| e.to_string())?;
        if !followed {
            self.plan = None;
        }
        self.asked = None;
        Ok(step)
    }

    /// The expert's action from the current state, or `None` once it considers the goal reached.
    fn expert_action(&mut self) -> Result<Option<Vec<f32>>, String> {
        if let Some(a) = &self.asked {
            return Ok(a.clone());
        }
        let plan = match &mut self.plan {
            Some(p) => p,
            None => {
                let (x, y) = (self.world.x(), self.world.y());
                // Seeded by the state: the expert answers a state the same way whenever asked.
                let seed = pgvl_experiment::state_seed(&x, &y);
                self.plan.insert(self.expert.begin(&self.world, seed)?)
            }
        };
        let a = self.expert.next(plan, &self.world);
        self.asked = Some(a.clone());
        Ok(a)
    }
}

/// How `y` divides into the goal and the obstacle slots: `(goal_dim, slots, slot_width)`.
fn layout(world: &AnyWorld) -> (usize, usize, usize) {
    let l = world.layout();
    (l.goal_dim, l.slots(world.spec().env_dim), l.slot_width)
}

/// Bounds of `x`, of the goal and of one obstacle slot, low and high, as the world keeps them
/// (infinite where it does not bound a value: a fixed circle's centre).
type Bounds = [(Vec<f32>, Vec<f32>); 3];

fn bounds(world: &AnyWorld) -> Bounds {
    let l = world.layout();
    [(l.x.low, l.x.high), (l.goal.low, l.goal.high), (l.slot.low, l.slot.high)]
}

/// The Rust core of one environment: a pgvl world, its expert and its resolved config.
///
/// `World(name, keywords_json)` builds the world `name` (`grid`, `reacher`, `grid-obstacles`,
/// `arm-obstacles`) from the defaults of `pgvl generate <name>` and the keywords (JSON text):
/// a key of the world's own parameters (`size`, `max_step`, `obstacles`, ...) or a top-level key
/// of the generate config (`planner`, `expert_tolerance`). An unknown key or a bad value raises
/// `ValueError` naming it.
#[pyclass(module = "pgvl._pgvl")]
pub(crate) struct World {
    sim: Sim,
    config: String,
}

#[pymethods]
impl World {
    #[new]
    fn new(name: &str, keywords_json: &str) -> PyResult<Self> {
        guarded(|| {
            let b = build(name, keywords_json)?;
            Ok(Self {
                sim: Sim { world: b.world, expert: b.expert, plan: None, asked: None },
                config: b.config,
            })
        })
    }

    /// The world's name as its datasets record it (`grid`, `reacher`).
    #[getter]
    fn name(&self) -> &'static str {
        self.sim.world.spec().name
    }
    /// The resolved generate config, as JSON text.
    #[getter]
    fn config(&self) -> &str {
        &self.config
    }
    /// The expert's name (`greedy`, `a-star`, `straight-line`, `rrt-connect`, `lattice`).
    #[getter]
    fn expert_name(&self) -> &'static str {
        self.sim.expert.name()
    }
    /// `(state_dim, env_dim, action_dim, image_height, image_width, discrete_actions)`.
    #[getter]
    fn spec(&self) -> (usize, usize, usize, usize, usize, bool) {
        let s = self.sim.world.spec();
        (s.state_dim, s.env_dim, s.action_dim, s.image_height, s.image_width, s.discrete_actions)
    }
    /// `(goal_dim, obstacle_slots, slot_width)`: `y` is the goal, then the slots.
    #[getter]
    fn layout(&self) -> PyResult<(usize, usize, usize)> {
        guarded(|| Ok(layout(&self.sim.world)))
    }
    /// `((x_low, x_high), (goal_low, goal_high), (slot_low, slot_high))`.
    #[getter]
    fn bounds(&self) -> PyResult<Bounds> {
        guarded(|| Ok(bounds(&self.sim.world)))
    }
    /// The largest step per action component of a world with continuous actions (the reacher's
    /// joint step, radians); `None` on the grid.
    #[getter]
    fn max_step(&self) -> Option<f64> {
        self.sim.world.layout().max_step
    }
    /// The largest goal deviation that counts as success (cells or radians).
    #[getter]
    fn success_threshold(&self) -> f64 {
        self.sim.world.success_threshold()
    }

    /// Starts the episode of `seed`, as dataset generation does (an episode whose planner finds
    /// no path is redrawn from the seed's own stream).
    fn reset(&mut self, py: Python<'_>, seed: u64) -> PyResult<()> {
        let sim = &mut self.sim;
        guarded(|| py.detach(|| guarded(|| sim.reset(seed).map_err(PyRuntimeError::new_err))))
    }
    /// Puts the world into state `(x, y)`; the expert plans afresh from there.
    fn set_state(&mut self, x: Vec<f32>, y: Vec<f32>) -> PyResult<()> {
        guarded(|| self.sim.set_state(&x, &y).map_err(PyValueError::new_err))
    }
    /// The robot state `x`.
    fn x(&self) -> PyResult<Vec<f32>> {
        guarded(|| Ok(self.sim.world.x()))
    }
    /// The environment state `y`.
    fn y(&self) -> PyResult<Vec<f32>> {
        guarded(|| Ok(self.sim.world.y()))
    }
    /// Applies action `u`: `(done, refused, collided)`.
    fn step(&mut self, u: Vec<f32>) -> PyResult<(bool, bool, bool)> {
        guarded(|| {
            let s = self.sim.step(&u).map_err(PyValueError::new_err)?;
            Ok((s.done, s.refused, s.collided))
        })
    }
    /// Whether the robot is at the goal.
    fn at_goal(&self) -> PyResult<bool> {
        guarded(|| Ok(self.sim.world.at_goal()))
    }
    /// The current image, `image_height * image_width` bytes, row-major.
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        guarded(|| {
            let mut image = vec![0; self.sim.world.spec().image_len()];
            self.sim.world.render(&mut image).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            Ok(PyBytes::new(py, &image))
        })
    }
    /// The world's RGB view of the current state (`image_height * image_width * 3` bytes), or
    /// `None` for a world without one.
    fn render_rgb<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyBytes>>> {
        guarded(|| {
            let mut rgb = vec![0; 3 * self.sim.world.spec().image_len()];
            let has =
                self.sim.world.render_rgb(&mut rgb).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            Ok(has.then(|| PyBytes::new(py, &rgb)))
        })
    }
    /// The expert's action from the current state, or `None` once it considers the goal reached.
    fn expert_action(&mut self, py: Python<'_>) -> PyResult<Option<Vec<f32>>> {
        let sim = &mut self.sim;
        guarded(|| py.detach(|| guarded(|| sim.expert_action().map_err(PyRuntimeError::new_err))))
    }
}

/// The Rust core of a vector environment: `n` copies of one world, stepped, reset and rendered
/// together on all cores with the interpreter detached.
#[pyclass(module = "pgvl._pgvl")]
pub(crate) struct VecWorld {
    sims: Vec<Sim>,
    config: String,
}

/// The most sub-worlds one vector environment holds (their images alone: 256 MiB at 64×64).
const MAX_SUB_WORLDS: usize = 65_536;

/// Sub-worlds per parallel task: small worlds step in microseconds.
const MIN_PER_TASK: usize = 4;

impl VecWorld {
    fn dims(&self) -> (usize, usize, usize, usize) {
        let s = self.sims[0].world.spec();
        (s.state_dim, s.env_dim, s.action_dim, s.image_len())
    }

    /// `(x, y)` of every sub-world as bytes.
    fn states(&self) -> (Vec<u8>, Vec<u8>) {
        let (dx, dy, _, _) = self.dims();
        let n = self.sims.len();
        let (mut x, mut y) = (Vec::with_capacity(n * dx), Vec::with_capacity(n * dy));
        for s in &self.sims {
            x.extend(s.world.x());
            y.extend(s.world.y());
        }
        (f32_bytes(&x), f32_bytes(&y))
    }

    /// `(x, y, images)` of every sub-world as bytes.
    fn observe(&self) -> PyResult<(Vec<u8>, Vec<u8>, Vec<u8>)> {
        let hw = self.dims().3;
        let mut images = vec![0u8; self.sims.len() * hw];
        self.sims
            .par_iter()
            .zip(images.par_chunks_mut(hw.max(1)))
            .with_min_len(MIN_PER_TASK)
            .try_for_each(|(s, img)| s.world.render(img))
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let (x, y) = self.states();
        Ok((x, y, images))
    }
}

type Observation<'py> = (Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>);
/// An observation and the flags of a step.
type StepResult<'py> = (Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>);

fn to_py<'py>(py: Python<'py>, (x, y, i): (Vec<u8>, Vec<u8>, Vec<u8>)) -> Observation<'py> {
    (PyBytes::new(py, &x), PyBytes::new(py, &y), PyBytes::new(py, &i))
}

#[pymethods]
impl VecWorld {
    #[new]
    fn new(name: &str, keywords_json: &str, n: usize) -> PyResult<Self> {
        if n == 0 || n > MAX_SUB_WORLDS {
            return Err(PyValueError::new_err(format!(
                "num_envs = {n}: expected 1 to {MAX_SUB_WORLDS} sub-environments"
            )));
        }
        guarded(|| {
            let b = build(name, keywords_json)?;
            let sim = Sim { world: b.world, expert: b.expert, plan: None, asked: None };
            Ok(Self { sims: vec![sim; n], config: b.config })
        })
    }

    /// The number of sub-worlds.
    fn __len__(&self) -> usize {
        self.sims.len()
    }
    /// The resolved generate config, as JSON text.
    #[getter]
    fn config(&self) -> &str {
        &self.config
    }

    /// Resets sub-world `i` to the episode of `seeds[i]`, for every `i`; returns the observation
    /// bytes `(x, y, images)`.
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Vec<u64>) -> PyResult<Observation<'py>> {
        guarded(|| self.reset_all(py, &seeds))
    }

    /// Steps every sub-world with its row of `actions` (`n * action_dim` float32 bytes), except
    /// those named in `resets` as `(index, seed)`, which start the episode of their seed instead.
    /// Returns `(x, y, images, flags)`; `flags` holds `(done, refused, collided)` per sub-world as
    /// bytes 0 or 1 (all 0 for a reset one).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
        resets: Vec<(usize, u64)>,
    ) -> PyResult<StepResult<'py>> {
        guarded(|| self.step_all(py, actions, resets))
    }

    /// Puts every sub-world into its row of `x` and `y` (float32 bytes); returns the observation.
    fn set_states<'py>(&mut self, py: Python<'py>, x: &[u8], y: &[u8]) -> PyResult<Observation<'py>> {
        guarded(|| self.set_all(py, x, y))
    }

    /// The expert's action for every sub-world (`n * action_dim` float32 bytes, zeros where it
    /// gives none) and whether it gave one (`n` bytes 0 or 1: not where it considers the goal
    /// reached, nor where its planner finds no path from the state, e.g. inside an obstacle),
    /// planned in parallel.
    fn expert_actions<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
        guarded(|| self.ask_all(py))
    }
}

impl VecWorld {
    fn reset_all<'py>(&mut self, py: Python<'py>, seeds: &[u64]) -> PyResult<Observation<'py>> {
        if seeds.len() != self.sims.len() {
            return Err(PyValueError::new_err(format!(
                "seeds: {} values for {} sub-environments",
                seeds.len(),
                self.sims.len()
            )));
        }
        let obs = py.detach(|| {
            guarded(|| {
                self.sims
                    .par_iter_mut()
                    .zip(seeds)
                    .with_min_len(MIN_PER_TASK)
                    .try_for_each(|(s, &seed)| s.reset(seed))
                    .map_err(PyRuntimeError::new_err)?;
                self.observe()
            })
        })?;
        Ok(to_py(py, obs))
    }

    fn step_all<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
        resets: Vec<(usize, u64)>,
    ) -> PyResult<StepResult<'py>> {
        let (_, _, du, _) = self.dims();
        let n = self.sims.len();
        let u = f32s(actions, "actions")?;
        if u.len() != n * du {
            return Err(PyValueError::new_err(format!(
                "actions: {} values, expected {n} sub-environments × {du}",
                u.len()
            )));
        }
        let mut reset: Vec<Option<u64>> = vec![None; n];
        for (i, seed) in resets {
            *reset.get_mut(i).ok_or_else(|| {
                PyValueError::new_err(format!("resets: index {i} of {n} sub-environments"))
            })? = Some(seed);
        }
        let hw = self.dims().3;
        let (obs, flags) = py.detach(|| {
            guarded(|| {
                let mut flags = vec![0u8; 3 * n];
                let mut images = vec![0u8; n * hw];
                // One parallel pass: each sub-world steps (or resets) and renders its image.
                self.sims
                    .par_iter_mut()
                    .zip(u.par_chunks(du.max(1)))
                    .zip(reset.par_iter())
                    .zip(flags.par_chunks_mut(3))
                    .zip(images.par_chunks_mut(hw.max(1)))
                    .with_min_len(MIN_PER_TASK)
                    .enumerate()
                    .try_for_each(|(i, ((((s, u), reset), f), img))| {
                        match reset {
                            Some(seed) => s.reset(*seed).map_err(PyRuntimeError::new_err)?,
                            None => {
                                let st = s.step(u).map_err(|e| {
                                    PyValueError::new_err(format!("sub-environment {i}: {e}"))
                                })?;
                                f.copy_from_slice(&[
                                    u8::from(st.done),
                                    u8::from(st.refused),
                                    u8::from(st.collided),
                                ]);
                            }
                        }
                        s.world.render(img).map_err(|e| PyRuntimeError::new_err(e.to_string()))
                    })?;
                let (x, y) = self.states();
                Ok(((x, y, images), flags))
            })
        })?;
        let (x, y, i) = to_py(py, obs);
        Ok((x, y, i, PyBytes::new(py, &flags)))
    }

    fn set_all<'py>(&mut self, py: Python<'py>, x: &[u8], y: &[u8]) -> PyResult<Observation<'py>> {
        let (dx, dy, _, _) = self.dims();
        let n = self.sims.len();
        let (x, y) = (f32s(x, "x")?, f32s(y, "y")?);
        if x.len() != n * dx || y.len() != n * dy {
            return Err(PyValueError::new_err(format!(
                "x, y: {} and {} values, expected {n} sub-environments × {dx} and × {dy}",
                x.len(),
                y.len()
            )));
        }
        for (i, s) in self.sims.iter_mut().enumerate() {
            s.set_state(&x[i * dx..(i + 1) * dx], &y[i * dy..(i + 1) * dy])
                .map_err(|e| PyValueError::new_err(format!("sub-environment {i}: {e}")))?;
        }
        let obs = py.detach(|| guarded(|| self.observe()))?;
        Ok(to_py(py, obs))
    }

    fn ask_all<'py>(&mut self, py: Python<'py>) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
        let (_, _, du, _) = self.dims();
        let answers: Vec<Option<Vec<f32>>> = py.detach(|| {
            guarded(|| Ok(self.sims.par_iter_mut().map(|s| s.expert_action().ok().flatten()).collect()))
        })?;
        let mut u = vec![0f32; answers.len() * du];
        let mut given = vec![0u8; answers.len()];
        for (i, a) in answers.into_iter().enumerate() {
            if let Some(a) = a {
                u[i * du..(i + 1) * du].copy_from_slice(&a);
                given[i] = 1;
            }
        }
        Ok((PyBytes::new(py, &f32_bytes(&u)), PyBytes::new(py, &given)))
    }
}

/// Every world: `(name, about, env_id, episode_steps)`.
#[pyfunction]
pub(crate) fn worlds() -> Vec<(&'static str, &'static str, String, usize)> {
    pgvl_experiment::worlds().into_iter().map(|w| (w.name, w.about, w.env_id, w.episode_steps)).collect()
}
