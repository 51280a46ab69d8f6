use pgvl_plan::arm::{ArmProblem, CheckerKind, solve_best_of};
use pgvl_plan::{GreedyGridPlanner, GridAStar, RrtConnectConfig, StraightLinePlanner};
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

/// Settings of [`ArmPlannerExpert`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArmPlannerConfig {
    /// Motions are checked at joint states this far apart (radians, OMPL's default resolution).
    pub resolution: f64,
    /// The obstacles are inflated by this much while planning (length units), so that the
    /// executed steps, checked at other states than the planner's, keep clear of contact.
    pub margin: f64,
    /// A wider inflation tried first (length units; 0 for none): where the start and goal keep
    /// this clear of every obstacle and a path is found with it, the path keeps that much room
    /// for a policy's errors; otherwise the episode is planned with `margin`, so no episode is
    /// lost to it.
    pub preferred_margin: f64,
    /// Whether each found path is shortened ([`pgvl_plan::shortcut`], until
    /// [`pgvl_plan::arm::SHORTCUT_PATIENCE`] attempts in a row gain nothing).
    pub shortcut: bool,
    /// Independent RRT-Connect + shortcut runs per episode; the shortest path is kept. One run
    /// picks a side of an obstacle at random; the shortest of several is closer to a function of
    /// the state, which behavioural cloning needs (README, "Learning among obstacles": 4 against 1
    /// halved π_mp's trajectory error on a fixed layout).
    pub attempts: usize,
    /// RRT-Connect gives up after this many samples; the episode is then redrawn (its start
    /// may be cut off from the goal: joint 0 cannot pass an obstacle that its link sweeps).
    pub max_iterations: usize,
}

impl Default for ArmPlannerConfig {
    fn default() -> Self {
        Self {
            resolution: 0.02,
            margin: 0.05,
            preferred_margin: 0.0,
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
#[derive(Debug, Clone, PartialEq)]
pub struct ArmPlannerExpert {
    /// The planner's settings.
    pub planner: ArmPlannerConfig,
    /// When the expert counts a waypoint (and the goal) as reached, per joint (radians).
    pub tolerance: f64,
}

impl Default for ArmPlannerExpert {
    fn default() -> Self {
        Self { planner: ArmPlannerConfig::default(), tolerance: StraightLineExpert::default().tolerance }
    }
}

/// An [`ArmPlannerExpert`]'s plan: the path and the waypoint it is heading for.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmPlan {
    /// The shortened path, start first, goal last.
    pub path: Vec<Vec<f64>>,
    /// Index into `path` of the waypoint being approached.
    pub next: usize,
}

impl ArmPlannerExpert {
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
        "rrt-connect"
    }

    fn begin(&self, world: &ReacherWorld, seed: u64) -> Result<ArmPlan, String> {
        Ok(ArmPlan { path: self.plan(world, seed)?, next: 1 })
    }

    fn next(&self, plan: &mut ArmPlan, world: &ReacherWorld) -> Option<Vec<f32>> {
        let q = world.q();
        let near = |p: &[f64]| q.iter().zip(p).all(|(a, b)| (a - b).abs() <= self.tolerance);
        if near(world.goal()) {
            return None;
        }
        while plan.next + 1 < plan.path.len() && near(&plan.path[plan.next]) {
            plan.next += 1;
        }
        let target = plan.path.get(plan.next).map_or(world.goal(), Vec::as_slice);
        let p = StraightLinePlanner { max_step: world.config().max_step };
        Some(p.action(q, target).into_iter().map(|v| v as f32).collect())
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
        let wide = ArmPlannerExpert { planner, ..ArmPlannerExpert::default() };
        let narrow = ArmPlannerExpert::default();
        let (mut roomy, mut fell_back) = (0, 0);
        for seed in 0..40 {
            world.reset(seed);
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
}
