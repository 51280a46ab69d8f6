use std::sync::Arc;

use pgvl_plan::arm::{ArmBatchChecker, ArmProblem, CheckerKind, solve_best_of};
use pgvl_plan::{
    BoxSpace, CostToGo, CostToGoConfig, GreedyGridPlanner, GridAStar, RrtConnectConfig, StraightLinePlanner,
};
use pgvl_world::{GridWorld, PlanarArm, ReacherWorld, World};
use serde::{Deserialize, Serialize};

/// An expert that plans in the low-dimensional world (paper Section II-A), asked for one action
/// at a time from the world's current state (closed loop), so that it also steers simulators
/// that realise less than the commanded step (MuJoCo's position actuators). A planner that
/// plans a whole path once per episode keeps it in its [`Expert::Episode`].
pub trait Expert<W: World>: Sync {
    /// What the expert remembers within one episode (its plan); `()` for reactive experts.
    type Episode;

    /// The expert's name, recorded in dataset metadata.
    fn name(&self) -> &'static str;

    /// Starts an episode from `world`'s start state; `seed` is the episode's own seed, for
    /// randomised planners. An `Err` says why no plan was found.
    fn begin(&self, world: &W, seed: u64) -> Result<Self::Episode, String>;

    /// The next action (`action_dim` values) from `world`'s current state, or `None` once the
    /// expert considers the goal reached.
    fn next(&self, episode: &mut Self::Episode, world: &W) -> Option<Vec<f32>>;
}

/// The grid experiment's greedy planner ([`GreedyGridPlanner`]) as an expert.
#[derive(Debug, Clone, Copy, Default)]
pub struct GreedyGridExpert;

impl Expert<GridWorld> for GreedyGridExpert {
    type Episode = ();

    fn name(&self) -> &'static str {
        "greedy"
    }

    fn begin(&self, _: &GridWorld, _: u64) -> Result<(), String> {
        Ok(())
    }

    fn next(&self, _: &mut (), world: &GridWorld) -> Option<Vec<f32>> {
        (world.robot() != world.goal())
            .then(|| GreedyGridPlanner::action(world.robot(), world.goal()).map(|c| c as f32).to_vec())
    }
}

/// Settings of [`GridAStarExpert`]: what passing close to a blocked cell costs the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridPlannerConfig {
    /// Cells within this many cells (Chebyshev distance) of a blocked cell cost `penalty` more
    /// to enter; 0 plans shortest paths.
    pub clearance: u32,
    /// The extra cost, in steps, of entering such a cell.
    pub penalty: u32,
}

impl GridPlannerConfig {
    /// The largest accepted `clearance` (cells).
    pub const MAX_CLEARANCE: u32 = 8;
    /// The largest accepted `penalty` (steps).
    pub const MAX_PENALTY: u32 = 1000;

    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        if self.clearance > Self::MAX_CLEARANCE {
            return Err(format!(
                "planner.clearance = {}: expected at most {} cells",
                self.clearance,
                Self::MAX_CLEARANCE
            ));
        }
        if self.penalty > Self::MAX_PENALTY {
            return Err(format!(
                "planner.penalty = {}: expected at most {} steps",
                self.penalty,
                Self::MAX_PENALTY
            ));
        }
        Ok(())
    }
}

/// The expert of the grid with blocked rectangles: a cheapest eight-connected path around the
/// blocked cells ([`GridAStar`], no corner cutting; shortest unless [`GridPlannerConfig`] makes
/// cells beside the obstacles dearer), planned once per episode and followed.
#[derive(Debug, Clone, Copy, Default)]
pub struct GridAStarExpert {
    /// The planner's settings.
    pub planner: GridPlannerConfig,
}

/// A [`GridAStarExpert`]'s plan: the moves and how many were taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridPlan {
    /// The moves from start to goal.
    pub moves: Vec<[i32; 2]>,
    /// Moves already taken.
    pub taken: usize,
}

impl Expert<GridWorld> for GridAStarExpert {
    type Episode = GridPlan;

    fn name(&self) -> &'static str {
        "a-star"
    }

    fn begin(&self, world: &GridWorld, _: u64) -> Result<GridPlan, String> {
        let planner = GridAStar {
            lo: world.config().lo(),
            hi: world.config().hi(),
            clearance: self.planner.clearance as i32,
            penalty: self.planner.penalty,
        };
        let moves = planner
            .plan(world.robot(), world.goal(), &|c| world.blocked(c))
            .ok_or_else(|| "A* found no path: the goal is walled off".to_string())?;
        Ok(GridPlan { moves, taken: 0 })
    }

    fn next(&self, plan: &mut GridPlan, world: &GridWorld) -> Option<Vec<f32>> {
        if world.robot() == world.goal() {
            return None;
        }
        let m = plan.moves.get(plan.taken)?;
        plan.taken += 1;
        Some(vec![m[0] as f32, m[1] as f32])
    }
}

/// The reacher experiment's expert: [`StraightLinePlanner`] in steps of the world's
/// `max_step`, until every joint is within `tolerance` radians of the goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightLineExpert {
    /// When the expert stops, per joint (radians). The kinematic arm lands on the goal to
    /// f32 precision; MuJoCo's position actuators approach it geometrically.
    pub tolerance: f64,
}

impl Default for StraightLineExpert {
    fn default() -> Self {
        Self { tolerance: 1e-3 }
    }
}

impl Expert<ReacherWorld> for StraightLineExpert {
    type Episode = ();

    fn name(&self) -> &'static str {
        "straight-line"
    }

    fn begin(&self, _: &ReacherWorld, _: u64) -> Result<(), String> {
        Ok(())
    }

    fn next(&self, _: &mut (), world: &ReacherWorld) -> Option<Vec<f32>> {
        let (q, g) = (world.q(), world.goal());
        if q.iter().zip(g).all(|(a, b)| (a - b).abs() <= self.tolerance) {
            return None;
        }
        let p = StraightLinePlanner { max_step: world.config().max_step };
        Some(p.action(q, g).into_iter().map(|v| v as f32).collect())
    }
}

/// Which planner [`ArmPlannerExpert`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ArmPlannerKind {
    /// RRT-Connect plus shortcutting, the shortest of `attempts` runs, its path followed
    /// waypoint by waypoint: the waypoint heading for is part of the plan, so the action is not
    /// a function of the state.
    #[default]
    RrtConnect,
    /// A cost-to-go from the goal over a joint-space lattice of `spacing` ([`CostToGo`]),
    /// descended from the current state at every step: the action is a function of the state
    /// and the layout, the same whenever it is asked.
    Lattice,
}

/// Settings of [`ArmPlannerExpert`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArmPlannerConfig {
    /// The planner: `"rrt-connect"` or `"lattice"`.
    pub kind: ArmPlannerKind,
    /// Motions are checked at joint states this far apart (radians, OMPL's default resolution).
    pub resolution: f64,
    /// The obstacles are inflated by this much while planning (length units), so that the
    /// executed steps, checked at other states than the planner's, keep clear of contact.
    pub margin: f64,
    /// A wider inflation (length units; 0 for none) that paths keep where they can, room for a
    /// policy's errors. RRT-Connect tries it first: where the start and goal keep this clear of
    /// every obstacle and a path is found with it, that path is used; otherwise the episode is
    /// planned with `margin`, so no episode is lost to it. The lattice charges `penalty` for
    /// every motion that comes within it of an obstacle.
    pub preferred_margin: f64,
    /// The lattice's spacing in radians (`kind = "lattice"`).
    pub spacing: f64,
    /// The lattice's extra cost, as a multiple of its length, of a motion that comes within
    /// `preferred_margin` of an obstacle (`kind = "lattice"`; 0: shortest paths).
    pub penalty: f64,
    /// Whether each found path is shortened ([`pgvl_plan::shortcut`], until
    /// [`pgvl_plan::arm::SHORTCUT_PATIENCE`] attempts in a row gain nothing).
    pub shortcut: bool,
    /// Independent RRT-Connect + shortcut runs per episode; the shortest path is kept. One run
    /// picks a side of an obstacle at random; the shortest of several is closer to a function of
    /// the state, which behavioural cloning needs (docs/results.md, "Learning among obstacles
    /// (beyond the paper)", compares one run with four).
    pub attempts: usize,
    /// RRT-Connect gives up after this many samples; the episode is then redrawn (its start
    /// may be cut off from the goal: joint 0 cannot pass an obstacle that its link sweeps).
    pub max_iterations: usize,
}

impl Default for ArmPlannerConfig {
    fn default() -> Self {
        Self {
            kind: ArmPlannerKind::RrtConnect,
            resolution: 0.02,
            margin: 0.05,
            preferred_margin: 0.0,
            spacing: 0.2,
            penalty: 5.0,
            attempts: 4,
            shortcut: true,
            max_iterations: 20_000,
        }
    }
}

impl ArmPlannerConfig {
    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(format!("planner.resolution = {}: expected a number > 0 (radians)", self.resolution));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(format!("planner.margin = {}: expected a number >= 0", self.margin));
        }
        let p = self.preferred_margin;
        if !(p.is_finite() && (p == 0.0 || p >= self.margin)) {
            return Err(format!(
                "planner.preferred_margin = {p}: expected 0 (none) or a number >= planner.margin = {}",
                self.margin
            ));
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(format!("planner.spacing = {}: expected a number > 0 (radians)", self.spacing));
        }
        if !(self.penalty.is_finite() && self.penalty >= 0.0) {
            return Err(format!("planner.penalty = {}: expected a number >= 0", self.penalty));
        }
        if self.attempts == 0 {
            return Err("planner.attempts = 0: expected at least 1".into());
        }
        if self.max_iterations == 0 {
            return Err("planner.max_iterations = 0: expected at least 1".into());
        }
        Ok(())
    }
}

/// The obstacle reacher's expert: RRT-Connect (OMPL's semantics) from the episode's start to its
/// goal among the obstacles inflated by `margin`, shortened, the shortest of `attempts` runs
/// ([`solve_best_of`]), then followed waypoint by waypoint in straight joint-space steps of at most the
/// world's `max_step` ([`StraightLinePlanner`]'s rule), until every joint is within `tolerance`
/// of the goal. Deterministic: the planner's random stream comes from the episode's seed.
/// With `kind = "lattice"` it descends a [`CostToGo`] instead (see [`ArmPlannerKind::Lattice`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmPlannerExpert {
    /// The planner's settings.
    pub planner: ArmPlannerConfig,
    /// When the expert counts a waypoint (and the goal) as reached, per joint (radians).
    pub tolerance: f64,
    /// The lattice's fields already built, shared by the expert's clones.
    fields: FieldCache,
}

impl Default for ArmPlannerExpert {
    fn default() -> Self {
        Self::new(ArmPlannerConfig::default(), StraightLineExpert::default().tolerance)
    }
}

/// Most cost-to-go fields an [`ArmPlannerExpert`] keeps (about 90 kB each at the default
/// spacing): more than the layouts of a DAgger round's rollouts, which ask from every state of
/// each layout, a row of states of different layouts at a time.
const FIELD_CACHE: usize = 2048;

/// Cost-to-go fields by everything they depend on (the lattice's settings, the arm, the goal, the
/// circles), the oldest dropped first beyond [`FIELD_CACHE`]. A field is a function of its key,
/// so the cache changes no answer, only how often one is computed.
#[derive(Clone, Default)]
struct FieldCache(Arc<std::sync::Mutex<FieldMap>>);

#[derive(Default)]
struct FieldMap {
    fields: std::collections::HashMap<Vec<u64>, Arc<LatticeField>>,
    order: std::collections::VecDeque<Vec<u64>>,
}

impl PartialEq for FieldCache {
    fn eq(&self, _: &Self) -> bool {
        true // a memo, not part of the expert's settings
    }
}

impl std::fmt::Debug for FieldCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.0.lock().map_or(0, |m| m.fields.len());
        write!(f, "FieldCache({n} fields)")
    }
}

impl FieldCache {
    fn get_or(
        &self,
        key: Vec<u64>,
        build: impl FnOnce() -> Result<LatticeField, String>,
    ) -> Result<Arc<LatticeField>, String> {
        if let Some(f) = self.0.lock().ok().and_then(|m| m.fields.get(&key).cloned()) {
            return Ok(f);
        }
        let field = Arc::new(build()?);
        if let Ok(mut m) = self.0.lock()
            && !m.fields.contains_key(&key)
        {
            if m.order.len() >= FIELD_CACHE
                && let Some(old) = m.order.pop_front()
            {
                m.fields.remove(&old);
            }
            m.order.push_back(key.clone());
            m.fields.insert(key, field.clone());
        }
        Ok(field)
    }
}

/// An [`ArmPlannerExpert`]'s plan for one episode.
#[derive(Debug, Clone, PartialEq)]
pub enum ArmPlan {
    /// RRT-Connect's path and the waypoint being approached.
    Path {
        /// The shortened path, start first, goal last.
        path: Vec<Vec<f64>>,
        /// Index into `path` of the waypoint being approached.
        next: usize,
    },
    /// The lattice's cost-to-go to the episode's goal.
    Lattice {
        /// The costs and their checkers (shared: they depend on the layout alone).
        field: Arc<LatticeField>,
        /// The last target, kept in case a state sees none (never on the expert's own path).
        last: Option<Vec<f64>>,
    },
}

/// A layout's cost-to-go ([`ArmPlannerExpert::lattice_field`]) with what its descent checks
/// motions with at every step: the arm inflated by `margin`, and by `preferred_margin` for the
/// room it charges `penalty` for.
#[derive(Debug, Clone)]
pub struct LatticeField {
    /// The costs.
    pub field: CostToGo,
    space: BoxSpace,
    checker: ArmBatchChecker,
    room: ArmBatchChecker,
}

impl PartialEq for LatticeField {
    fn eq(&self, other: &Self) -> bool {
        self.field == other.field // the checkers follow from the same settings and layout
    }
}

impl LatticeField {
    /// Where the descent heads from `q`, and the cost-to-go from `q` ([`CostToGo::target`]).
    pub fn target(&self, q: &[f64]) -> Option<(Vec<f64>, f64)> {
        self.field.target(&self.space, &self.checker, &self.room, q)
    }
}

impl ArmPlannerExpert {
    /// The expert with `planner`'s settings, counting a waypoint (and the goal) as reached when
    /// every joint is within `tolerance` radians of it.
    pub fn new(planner: ArmPlannerConfig, tolerance: f64) -> Self {
        Self { planner, tolerance, fields: FieldCache::default() }
    }

    /// Plans a path for `world`'s current episode (its start, goal and obstacles) with
    /// [`solve_best_of`]: `attempts` runs of RRT-Connect (plus shortcutting), the shortest kept;
    /// first among the obstacles inflated by `preferred_margin` (where set), then by `margin`.
    pub fn plan(&self, world: &ReacherWorld, seed: u64) -> Result<Vec<Vec<f64>>, String> {
        let preferred = self.planner.preferred_margin;
        if preferred > self.planner.margin
            && let Ok(path) = self.plan_with(world, seed, preferred)
        {
            return Ok(path);
        }
        self.plan_with(world, seed, self.planner.margin)
    }

    /// The cost-to-go to `world`'s goal among its obstacles, with its checkers (`kind =
    /// "lattice"`; [`Expert::begin`] takes it from the expert's cache).
    pub fn lattice_field(&self, world: &ReacherWorld) -> Result<LatticeField, String> {
        let cfg = world.config();
        let inflated = |m: f64| PlanarArm { link_radius: cfg.arm.link_radius + m, ..cfg.arm.clone() };
        let checker = ArmBatchChecker::new(&inflated(self.planner.margin), world.obstacles())
            .map_err(|e| e.to_string())?;
        let room = ArmBatchChecker::new(&inflated(self.room_margin()), world.obstacles())
            .map_err(|e| e.to_string())?;
        let space = BoxSpace::new(&cfg.arm.joint_limits);
        let lattice = CostToGoConfig {
            spacing: self.planner.spacing,
            resolution: self.planner.resolution,
            penalty: if self.room_margin() > self.planner.margin { self.planner.penalty } else { 0.0 },
        };
        let field =
            CostToGo::new(&space, &checker, &room, world.goal(), &lattice).map_err(|e| e.to_string())?;
        Ok(LatticeField { field, space, checker, room })
    }

    /// Everything [`Self::lattice_field`] depends on, as bits.
    fn field_key(&self, world: &ReacherWorld) -> Vec<u64> {
        let (p, arm) = (&self.planner, &world.config().arm);
        // The counts first, so that keys of different arms or layouts never run together.
        let counts = [arm.dof() as u64, world.obstacles().len() as u64];
        let values = [p.spacing, p.resolution, p.margin, p.preferred_margin, p.penalty, arm.link_radius]
            .into_iter()
            .chain(arm.base)
            .chain(arm.link_lengths.iter().copied())
            .chain(arm.joint_limits.iter().flatten().copied())
            .chain(world.goal().iter().copied())
            .chain(world.obstacles().iter().flat_map(|c| [c.center[0], c.center[1], c.radius]))
            .map(f64::to_bits);
        counts.into_iter().chain(values).collect()
    }

    /// The margin the lattice keeps room with.
    fn room_margin(&self) -> f64 {
        self.planner.preferred_margin.max(self.planner.margin)
    }

    /// [`Self::plan`] with the obstacles inflated by `margin`.
    fn plan_with(&self, world: &ReacherWorld, seed: u64, margin: f64) -> Result<Vec<Vec<f64>>, String> {
        let cfg = world.config();
        let arm = PlanarArm { link_radius: cfg.arm.link_radius + margin, ..cfg.arm.clone() };
        let problem = ArmProblem {
            id: 0,
            obstacles: world.obstacles().iter().map(|c| [c.center[0], c.center[1], c.radius]).collect(),
            start: world.q().to_vec(),
            goal: world.goal().to_vec(),
        };
        let rrt = RrtConnectConfig {
            resolution: self.planner.resolution,
            max_iterations: self.planner.max_iterations,
            // No clock: the iteration cap bounds each run, so the datasets never depend on timing.
            max_time: std::time::Duration::MAX,
            ..RrtConnectConfig::default()
        };
        let (shortcut, runs) = (self.planner.shortcut, self.planner.attempts);
        let o = solve_best_of(&arm, &problem, &rrt, shortcut, seed, CheckerKind::Certified, runs);
        match (o.solved, o.error) {
            (true, _) => Ok(o.path),
            (false, Some(e)) => Err(format!("the planner refused the episode: {e}")),
            (false, None) => Err(format!(
                "RRT-Connect found no path in {runs} attempts of {} samples",
                self.planner.max_iterations
            )),
        }
    }
}

impl Expert<ReacherWorld> for ArmPlannerExpert {
    type Episode = ArmPlan;

    fn name(&self) -> &'static str {
        match self.planner.kind {
            ArmPlannerKind::RrtConnect => "rrt-connect",
            ArmPlannerKind::Lattice => "lattice",
        }
    }

    fn begin(&self, world: &ReacherWorld, seed: u64) -> Result<ArmPlan, String> {
        match self.planner.kind {
            ArmPlannerKind::RrtConnect => Ok(ArmPlan::Path { path: self.plan(world, seed)?, next: 1 }),
            ArmPlannerKind::Lattice => {
                let field = self.fields.get_or(self.field_key(world), || self.lattice_field(world))?;
                if field.target(world.q()).is_none() {
                    return Err(format!(
                        "the lattice of spacing {} joins no path from the start to the goal",
                        self.planner.spacing
                    ));
                }
                Ok(ArmPlan::Lattice { field, last: None })
            }
        }
    }

    fn next(&self, plan: &mut ArmPlan, world: &ReacherWorld) -> Option<Vec<f32>> {
        let q = world.q();
        let near = |p: &[f64]| q.iter().zip(p).all(|(a, b)| (a - b).abs() <= self.tolerance);
        if near(world.goal()) {
            return None;
        }
        let target = match plan {
            ArmPlan::Path { path, next } => {
                while *next + 1 < path.len() && near(&path[*next]) {
                    *next += 1;
                }
                path.get(*next).map_or(world.goal(), Vec::as_slice).to_vec()
            }
            ArmPlan::Lattice { field, last } => {
                match field.target(q).map(|(t, _)| t).or_else(|| last.clone()) {
                    Some(t) => {
                        *last = Some(t.clone());
                        t
                    }
                    None => world.goal().to_vec(),
                }
            }
        };
        let p = StraightLinePlanner { max_step: world.config().max_step };
        Some(p.action(q, &target).into_iter().map(|v| v as f32).collect())
    }
}

#[cfg(test)]
mod tests {
    use pgvl_world::{ArmObstacleConfig, ReacherConfig};

    use super::*;

    /// Whether every waypoint of `path` keeps `margin` between the arm's links and the circles.
    fn keeps(world: &ReacherWorld, path: &[Vec<f64>], margin: f64) -> bool {
        let arm = &world.config().arm;
        let inflated = PlanarArm { link_radius: arm.link_radius + margin, ..arm.clone() };
        path.iter().all(|q| !inflated.collides(q, world.obstacles()))
    }

    #[test]
    fn the_preferred_margin_keeps_room_where_it_can_and_falls_back_where_it_cannot() {
        let obstacles = ArmObstacleConfig { count: [1, 2], detour: true, ..ArmObstacleConfig::default() };
        let mut world =
            ReacherWorld::kinematic(ReacherConfig { obstacles, ..ReacherConfig::default() }).unwrap();
        let planner =
            ArmPlannerConfig { preferred_margin: 0.2, max_iterations: 5_000, ..ArmPlannerConfig::default() };
        assert_eq!(planner.validate(), Ok(()));
        let wide = ArmPlannerExpert::new(planner, ArmPlannerExpert::default().tolerance);
        let narrow = ArmPlannerExpert::default();
        let (mut roomy, mut fell_back) = (0, 0);
        for seed in 0..40 {
            world.reset(seed).unwrap();
            let Ok(plain) = narrow.plan(&world, seed) else { continue };
            let path = wide.plan(&world, seed).expect("planned wherever the margin alone plans");
            assert!(keeps(&world, &path, narrow.planner.margin));
            match wide.plan_with(&world, seed, 0.2) {
                Ok(p) => {
                    assert_eq!(path, p, "the wider margin's path when it has one");
                    assert!(keeps(&world, &path, 0.2));
                    roomy += 1;
                }
                Err(_) => {
                    assert_eq!(path, plain, "the plain margin's path otherwise");
                    fell_back += 1;
                }
            }
        }
        assert!(roomy > 0 && fell_back > 0, "{roomy} with room, {fell_back} fell back");
        let bad = ArmPlannerConfig { preferred_margin: 0.01, ..ArmPlannerConfig::default() };
        assert!(bad.validate().unwrap_err().starts_with("planner.preferred_margin"));
    }

    #[test]
    fn the_lattice_expert_reaches_the_goal_clear_of_the_circles_and_answers_by_the_state() {
        let obstacles = ArmObstacleConfig { count: [1, 3], detour: true, ..ArmObstacleConfig::default() };
        let mut world =
            ReacherWorld::kinematic(ReacherConfig { obstacles, ..ReacherConfig::default() }).unwrap();
        let planner = ArmPlannerConfig {
            kind: ArmPlannerKind::Lattice,
            preferred_margin: 0.15,
            ..ArmPlannerConfig::default()
        };
        assert_eq!(planner.validate(), Ok(()));
        let expert = ArmPlannerExpert::new(planner, ArmPlannerExpert::default().tolerance);
        assert_eq!(Expert::<ReacherWorld>::name(&expert), "lattice");
        let (mut reached, mut refused, mut time) = (0, 0, std::time::Duration::ZERO);
        for seed in 0..20 {
            world.reset(seed).unwrap();
            let t = std::time::Instant::now();
            let begun = expert.begin(&world, seed);
            time += t.elapsed();
            let Ok(mut plan) = begun else {
                refused += 1;
                continue;
            };
            let mut steps = 0;
            while let Some(u) = expert.next(&mut plan, &world) {
                if steps % 4 == 0 {
                    // Planned afresh from here by an expert with an empty cache, with another
                    // seed: the same action.
                    let other = ArmPlannerExpert::new(expert.planner.clone(), expert.tolerance);
                    let mut fresh = other.begin(&world, seed + 1000).unwrap();
                    assert_eq!(other.next(&mut fresh, &world).as_ref(), Some(&u), "seed {seed} step {steps}");
                    // The expert's own cache hands back the field it built for this layout.
                    let (ArmPlan::Lattice { field: a, .. }, ArmPlan::Lattice { field: b, .. }) =
                        (&plan, expert.begin(&world, seed + 1000).unwrap())
                    else {
                        panic!("lattice plans")
                    };
                    assert!(Arc::ptr_eq(a, &b), "one field per layout");
                }
                let step = world.step(&u).unwrap();
                assert!(!step.collided, "seed {seed}: step {steps} touched a circle");
                steps += 1;
                assert!(steps < 400, "seed {seed}: the descent did not end");
            }
            assert!(world.at_goal(), "seed {seed}: stopped off the goal");
            reached += 1;
        }
        eprintln!("{reached} reached, {refused} refused, {:?} per cost-to-go", time / 20);
        assert!(reached >= 15, "{reached} of 20 episodes planned");
    }
}
