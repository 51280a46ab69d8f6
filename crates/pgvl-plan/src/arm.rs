//! Planning for a planar arm among circles: the problem-file format of `pgvl plan`, random
//! problem sets whose straight-line motion collides, and solving one problem with RRT-Connect
//! and shortcutting.

use std::time::{Duration, Instant};

use pgvl_world::{Circle, PlanarArm, SplitMix64, derive_seed};
use serde::{Deserialize, Serialize};

pub use crate::arm_batch::{ArmBatchChecker, LANES, SPAN_MARGIN, sin_cos_lanes};
pub use crate::lattice::{MAX_LATTICE_DOF, MAX_LATTICE_POINTS};
use crate::rrt_connect::{Batched, Certified, shortcut_until};
use crate::space::{BoxSpace, StateSpace, ValidityChecker, check_resolution, motion_valid};
use crate::{PlanError, Result, RrtConnectConfig, rrt_connect};

/// The validity of an arm configuration: within the joint limits and touching no circle.
#[derive(Debug, Clone, Copy)]
pub struct ArmChecker<'a> {
    /// The arm.
    pub arm: &'a PlanarArm,
    /// The obstacles.
    pub circles: &'a [Circle],
}

impl ValidityChecker for ArmChecker<'_> {
    fn is_valid(&self, q: &[f64]) -> bool {
        self.arm.is_valid(q, self.circles)
    }
}

fn default_resolution() -> f64 {
    0.02
}

/// A file of arm problems, as `pgvl plan --problems` reads it (extra keys are ignored). `P` is
/// [`ArmProblem`]; a reader that wants to report a malformed problem on its own, without failing
/// the file, reads `ProblemSet<serde_json::Value>` and parses each entry itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProblemSet<P = ArmProblem> {
    /// The arm every problem uses.
    pub robot: PlanarArm,
    /// Motions are checked at joint-space states this far apart (radians).
    #[serde(default = "default_resolution")]
    pub motion_resolution: f64,
    /// The problems.
    pub problems: Vec<P>,
}

impl<P> ProblemSet<P> {
    /// Checks the arm and the motion resolution (the problems are checked as each is solved):
    /// the message names the field (`robot.link_lengths`, `motion_resolution`).
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.robot.validate().map_err(|e| format!("robot.{e}"))?;
        let space = BoxSpace::new(&self.robot.joint_limits);
        if !space.max_extent().is_finite() {
            return Err(format!(
                "robot.joint_limits = {:?}: expected limits whose joint box has a finite diagonal",
                self.robot.joint_limits
            ));
        }
        // Motions are checked at ceil(length / motion_resolution) states: a bound keeps each finite.
        check_resolution(&space, "motion_resolution", self.motion_resolution).map_err(|e| e.to_string())
    }
}

/// One planning query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmProblem {
    /// The problem's id, echoed in its result.
    pub id: u64,
    /// Circles as `[cx, cy, r]`.
    pub obstacles: Vec<[f64; 3]>,
    /// The start configuration.
    pub start: Vec<f64>,
    /// The goal configuration.
    pub goal: Vec<f64>,
}

impl ArmProblem {
    /// The obstacles as circles, each checked (finite, radius ≥ 0).
    pub fn circles(&self) -> Result<Vec<Circle>> {
        self.obstacles
            .iter()
            .map(|&[cx, cy, r]| {
                let c = Circle { center: [cx, cy], radius: r };
                c.validate("obstacles")?;
                Ok(c)
            })
            .collect()
    }
}

/// The result of one problem, one line of `pgvl plan`'s output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The problem's id.
    pub id: u64,
    /// Whether a path was found.
    pub solved: bool,
    /// Wall time of planning plus shortcutting, on one thread, in milliseconds.
    pub time_ms: f64,
    /// The path from start to goal (empty when unsolved).
    pub path: Vec<Vec<f64>>,
    /// Its joint-space length (`null` when unsolved).
    pub path_length: Option<f64>,
    /// Why the problem could not be attempted, if it could not.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub error: Option<String>,
}

impl Outcome {
    /// An unsolved problem: out of budget (`error: None`) or not attempted (`error` says why).
    pub fn unsolved(id: u64, time_ms: f64, error: Option<String>) -> Self {
        Self { id, solved: false, time_ms, path: vec![], path_length: None, error }
    }
}

/// How `solve` shortens a found path: attempts in a row without gain before it stops.
pub const SHORTCUT_PATIENCE: usize = 100;

/// How [`solve_with`] checks motions. Both use [`ArmBatchChecker`] and check the same states
/// with bit-identical answers, so they find the same paths; only the time differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CheckerKind {
    /// One state at a time ([`rrt_connect`], [`shortcut`](crate::shortcut), [`motion_valid`]).
    Scalar,
    /// [`LANES`] states at a time ([`Batched`](crate::Batched),
    /// [`motion_valid_batched`](crate::motion_valid_batched)).
    Batched,
    /// Each tested state also certifies its neighbours along the motion, by its clearance
    /// ([`Certified`](crate::Certified), [`motion_valid_certified`](crate::motion_valid_certified)):
    /// the same states get the same
    /// answers, most of them without being tested. The fastest, so the default.
    #[default]
    Certified,
}

/// Solves `problem` for `arm` with motions checked at `cfg.resolution`: RRT-Connect, then (with
/// `simplify`) [`shortcut`](crate::shortcut); [`solve_with`] the default [`CheckerKind`].
/// Problems that cannot be attempted (a malformed arm or obstacle, a start or goal outside the
/// limits or in collision) come back unsolved with `error` set; they never panic.
pub fn solve(
    arm: &PlanarArm,
    problem: &ArmProblem,
    cfg: &RrtConnectConfig,
    simplify: bool,
    seed: u64,
) -> Outcome {
    solve_with(arm, problem, cfg, simplify, seed, CheckerKind::default())
}

/// [`solve`] with the given way of checking motions. The time reported covers planning and
/// shortcutting, wall clock: not reading the problem's obstacles into the checker, as OMPL's
/// timer in `bench/ompl` covers `solve()` and not the setup before it. `cfg.max_time` bounds
/// planning and shortcutting together: shortcutting stops when it is spent, keeping the
/// (valid) path shortened so far.
pub fn solve_with(
    arm: &PlanarArm,
    problem: &ArmProblem,
    cfg: &RrtConnectConfig,
    simplify: bool,
    seed: u64,
    kind: CheckerKind,
) -> Outcome {
    attempt(arm, problem, cfg, simplify, seed, kind, None)
}

/// The time left until `deadline`, zero once it has passed.
fn left(deadline: Instant) -> Duration {
    deadline.saturating_duration_since(Instant::now())
}

/// Whether `deadline` has passed.
fn passed(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// [`solve_with`] within `deadline` (when given; else `cfg.max_time` from the start of
/// planning).
fn attempt(
    arm: &PlanarArm,
    problem: &ArmProblem,
    cfg: &RrtConnectConfig,
    simplify: bool,
    seed: u64,
    kind: CheckerKind,
    deadline: Option<Instant>,
) -> Outcome {
    let mut t0 = Instant::now();
    let space = BoxSpace::new(&arm.joint_limits);
    let result = (|| -> Result<Option<(Vec<Vec<f64>>, f64)>> {
        let circles = problem.circles()?;
        let checker = ArmBatchChecker::new(arm, &circles)?;
        t0 = Instant::now();
        let deadline = deadline.or_else(|| t0.checked_add(cfg.max_time));
        let timed;
        let cfg = match deadline {
            Some(d) => {
                timed = RrtConnectConfig { max_time: left(d).min(cfg.max_time), ..cfg.clone() };
                &timed
            }
            None => cfg,
        };
        let mut rng = SplitMix64::new(seed);
        let (start, goal) = (&problem.start, &problem.goal);
        let found = match kind {
            CheckerKind::Scalar => rrt_connect(&space, &checker, start, goal, cfg, &mut rng)?,
            CheckerKind::Batched => rrt_connect(&space, &Batched(&checker), start, goal, cfg, &mut rng)?,
            CheckerKind::Certified => {
                rrt_connect(&space, &Certified::new(&checker), start, goal, cfg, &mut rng)?
            }
        };
        let Some(solution) = found else {
            return Ok(None);
        };
        let mut path = solution.path;
        let length = if simplify {
            let shortener =
                Shortener { kind, space: &space, checker: &checker, resolution: cfg.resolution, deadline };
            shortener.run(&mut path, SHORTCUT_PATIENCE, &mut rng)
        } else {
            crate::path_length(&space, &path)
        };
        Ok(Some((path, length)))
    })();
    let time_ms = t0.elapsed().as_secs_f64() * 1e3;
    match result {
        Ok(Some((path, length))) => {
            Outcome { id: problem.id, solved: true, time_ms, path, path_length: Some(length), error: None }
        }
        Ok(None) => Outcome::unsolved(problem.id, time_ms, None),
        Err(e) => Outcome::unsolved(problem.id, time_ms, Some(e.to_string())),
    }
}

/// [`solve_with`] `runs` times (the first run with `seed` itself, run `k` with
/// `derive_seed(seed, k)`), each with shortcutting when `simplify`, keeping the shortest path;
/// `time_ms` is the time of all runs together. Independent runs find paths around different sides
/// of the obstacles, which shortcutting cannot change: on the 200 generated problems best of 4
/// averages 1.06 × a reference optimum (median 1.01), one run 1.22 × (median 1.06; see
/// `bench/ompl/README.md`). `time_ms` is the sum of the runs' times. `runs = 1` is
/// [`solve_with`]. `cfg.max_time` bounds all runs together, from the call: no run starts once
/// it is spent, and the one under way stops, keeping the shortest path found.
pub fn solve_best_of(
    arm: &PlanarArm,
    problem: &ArmProblem,
    cfg: &RrtConnectConfig,
    simplify: bool,
    seed: u64,
    kind: CheckerKind,
    runs: usize,
) -> Outcome {
    best_of_until(arm, problem, cfg, simplify, seed, kind, runs, Instant::now().checked_add(cfg.max_time))
}

/// [`solve_best_of`] within `deadline`.
#[allow(clippy::too_many_arguments)]
fn best_of_until(
    arm: &PlanarArm,
    problem: &ArmProblem,
    cfg: &RrtConnectConfig,
    simplify: bool,
    seed: u64,
    kind: CheckerKind,
    runs: usize,
    deadline: Option<Instant>,
) -> Outcome {
    let mut best = attempt(arm, problem, cfg, simplify, seed, kind, deadline);
    let mut time_ms = best.time_ms;
    for k in 1..runs as u64 {
        if best.error.is_some() || passed(deadline) {
            break;
        }
        let o = attempt(arm, problem, cfg, simplify, derive_seed(seed, k), kind, deadline);
        time_ms += o.time_ms;
        if o.solved && (!best.solved || o.path_length < best.path_length) {
            best = o;
        }
    }
    best.time_ms = time_ms;
    best
}

/// [`shortcut`](crate::shortcut) with a way of checking motions (the same result whichever),
/// stopping at a deadline.
struct Shortener<'a> {
    kind: CheckerKind,
    space: &'a BoxSpace,
    checker: &'a ArmBatchChecker,
    resolution: f64,
    deadline: Option<Instant>,
}

impl Shortener<'_> {
    /// Shortcuts `path` until `patience` attempts in a row gain nothing or the deadline passes;
    /// its new length.
    fn run(&self, path: &mut Vec<Vec<f64>>, patience: usize, rng: &mut SplitMix64) -> f64 {
        let Self { kind, space, checker, resolution: res, deadline } = *self;
        match kind {
            CheckerKind::Scalar => shortcut_until(space, checker, path, res, patience, rng, deadline),
            CheckerKind::Batched => {
                shortcut_until(space, &Batched(checker), path, res, patience, rng, deadline)
            }
            CheckerKind::Certified => {
                shortcut_until(space, &Certified::new(checker), path, res, patience, rng, deadline)
            }
        }
    }
}

/// Settings of [`solve_shortest`]; the default is what `pgvl plan --shortest` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ShortestConfig {
    /// Independent RRT-Connect runs, each shortcut ([`solve_best_of`]).
    pub runs: usize,
    /// Also search the joint-space lattice of about each of these spacings in radians
    /// ([`lattice_path`](crate::reference::lattice_path)) and shortcut its path: it finds the
    /// way around the obstacles that random runs miss. Lattices of different spacings can prefer
    /// different ways around: on the 200 generated problems 0.2 rad alone leaves two above
    /// 1.10 × the reference and 0.3 rad alone comes within 1.096 ×, the two together within
    /// 1.047 × (`bench/ompl/README.md`), so the default has both. Empty: none.
    pub lattice: Vec<f64>,
    /// Each lattice path is shortcut this many times from independent seeds, each a candidate.
    pub lattice_shortcuts: usize,
    /// The shortest candidate is shortcut once more, until this many attempts in a row gain
    /// nothing (0: not at all).
    pub polish: usize,
}

impl Default for ShortestConfig {
    fn default() -> Self {
        Self { runs: 8, lattice: vec![0.3, 0.2], lattice_shortcuts: 4, polish: 500 }
    }
}

impl ShortestConfig {
    /// Checks the settings against `arm`: at least one run; each lattice spacing finite, > 0 and
    /// giving at most [`MAX_LATTICE_POINTS`] points in the joint box; 1-64 shortcuts of each
    /// lattice path and an arm of at most [`MAX_LATTICE_DOF`] joints when there is a lattice.
    pub fn validate(&self, arm: &PlanarArm) -> Result<()> {
        if self.runs == 0 {
            return Err(PlanError::InvalidConfig {
                field: "runs",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        if !self.lattice.is_empty() && !(1..=64).contains(&self.lattice_shortcuts) {
            return Err(PlanError::InvalidConfig {
                field: "lattice_shortcuts",
                value: self.lattice_shortcuts.to_string(),
                expected: "1 to 64",
            });
        }
        const { assert!(MAX_LATTICE_DOF == 6) };
        if !self.lattice.is_empty() && arm.dof() > MAX_LATTICE_DOF {
            return Err(PlanError::InvalidConfig {
                field: "lattice",
                value: format!("{:?} for an arm of {} joints", self.lattice, arm.dof()),
                expected: "an arm of at most 6 joints (each lattice point has 3^joints - 1 neighbours)",
            });
        }
        self.lattice.iter().try_for_each(|&spacing| Self::validate_spacing(arm, spacing))
    }

    fn validate_spacing(arm: &PlanarArm, spacing: f64) -> Result<()> {
        let points =
            crate::lattice::lattice_points(arm.joint_limits.iter().map(|&[lo, hi]| (lo, hi)), spacing);
        if !(spacing.is_finite() && spacing > 0.0 && points <= MAX_LATTICE_POINTS as f64) {
            return Err(PlanError::InvalidConfig {
                field: "lattice",
                value: spacing.to_string(),
                expected: "a spacing in radians > 0 that gives at most 4,000,000 lattice points",
            });
        }
        Ok(())
    }
}

/// Seed streams of [`solve_shortest`]'s own shortcuts, apart from the runs' streams.
const LATTICE_STREAM: u64 = 1 << 40;
const POLISH_STREAM: u64 = 1 << 41;

/// The shortest path among `cfg.runs` RRT-Connect runs ([`solve_best_of`], each shortcut) and,
/// for each spacing of `cfg.lattice`, the path of a lattice search shortcut from
/// `cfg.lattice_shortcuts` seeds; the shortest candidate is then polished (`cfg.polish`).
/// Settings that fail [`ShortestConfig::validate`] come back as an unsolved outcome with the
/// error, before any planning. On the 200 generated problems the default settings come within 1.10 × a
/// reference optimum on every problem (worst 1.04-1.06 over seeds and references;
/// `bench/ompl/README.md`), at a median of ~60 ms each; [`solve_best_of`] with its 8 runs alone
/// stays above 1.10 × on a tenth of them, having gone around the wrong side of an obstacle in
/// every run. `time_ms` covers everything; the problem counts as
/// solved when any candidate is found. `cfg.max_time` bounds everything together, from the
/// call: the runs, the lattice searches and the shortcuts stop when it is spent, and the
/// shortest candidate found by then is kept.
pub fn solve_shortest(
    arm: &PlanarArm,
    problem: &ArmProblem,
    cfg: &RrtConnectConfig,
    seed: u64,
    kind: CheckerKind,
    shortest: &ShortestConfig,
) -> Outcome {
    let t0 = Instant::now();
    if let Err(e) = shortest.validate(arm) {
        return Outcome::unsolved(problem.id, 0.0, Some(e.to_string()));
    }
    let deadline = t0.checked_add(cfg.max_time);
    let mut best = best_of_until(arm, problem, cfg, true, seed, kind, shortest.runs, deadline);
    if best.error.is_none() {
        let extra = (|| -> Result<Option<(Vec<Vec<f64>>, f64)>> {
            let space = BoxSpace::new(&arm.joint_limits);
            let circles = problem.circles()?;
            let checker = ArmBatchChecker::new(arm, &circles)?;
            let res = cfg.resolution;
            let shortener = Shortener { kind, space: &space, checker: &checker, resolution: res, deadline };
            let mut found = best
                .solved
                .then(|| (std::mem::take(&mut best.path), best.path_length.unwrap_or(f64::INFINITY)));
            for (l, &spacing) in shortest.lattice.iter().enumerate() {
                if passed(deadline) {
                    break;
                }
                let (start, goal) = (&problem.start, &problem.goal);
                let lattice = crate::reference::lattice_path_until(
                    &space, &checker, start, goal, spacing, res, deadline,
                );
                // Shortcut from several seeds: each run settles in its own local optimum.
                for k in 0..shortest.lattice_shortcuts as u64 {
                    let Some(mut path) = lattice.clone() else { break };
                    let mut rng = SplitMix64::new(derive_seed(seed, LATTICE_STREAM + 64 * l as u64 + k));
                    let len = shortener.run(&mut path, SHORTCUT_PATIENCE, &mut rng);
                    if found.as_ref().is_none_or(|f| len < f.1) {
                        found = Some((path, len));
                    }
                }
            }
            if let Some((path, len)) = &mut found
                && shortest.polish > 0
            {
                let mut rng = SplitMix64::new(derive_seed(seed, POLISH_STREAM));
                *len = shortener.run(path, shortest.polish, &mut rng);
            }
            Ok(found)
        })();
        match extra {
            Ok(Some((path, len))) => {
                best = Outcome {
                    id: problem.id,
                    solved: true,
                    time_ms: 0.0,
                    path,
                    path_length: Some(len),
                    error: None,
                };
            }
            Ok(None) => {}
            Err(e) => best = Outcome::unsolved(problem.id, 0.0, Some(e.to_string())),
        }
    }
    best.time_ms = t0.elapsed().as_secs_f64() * 1e3;
    best
}

/// Settings of [`random_problems`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProblemSetConfig {
    /// Number of problems.
    pub count: usize,
    /// Circles per problem, `[min, max]`.
    pub obstacles: [usize; 2],
    /// Circle radii, `[min, max]`.
    pub radius: [f64; 2],
    /// Distance of a circle's centre from the base, as fractions of the arm's reach `[min, max]`.
    pub distance: [f64; 2],
    /// Motion-check resolution written into the set.
    pub motion_resolution: f64,
    /// The seed; problem `i` comes from its own stream, so sets of different sizes share a prefix.
    pub seed: u64,
}

impl Default for ProblemSetConfig {
    fn default() -> Self {
        Self {
            count: 200,
            obstacles: [2, 5],
            radius: [0.1, 0.3],
            distance: [0.3, 0.95],
            motion_resolution: 0.02,
            seed: 0,
        }
    }
}

/// At most this many problems in a set of [`random_problems`] (a million problems take about
/// half a gigabyte as JSON).
pub const MAX_PROBLEMS: usize = 1_000_000;

/// At most this many circles per problem of [`random_problems`].
pub const MAX_OBSTACLES: usize = 1000;

/// [`random_problems`] draws a problem (circles, start, goal) at most this many times before it
/// gives up on the settings; the default settings keep one in a few draws.
pub const MAX_DRAWS: usize = 1000;

impl ProblemSetConfig {
    /// Checks the ranges: at most [`MAX_PROBLEMS`] problems of at most [`MAX_OBSTACLES`] circles.
    pub fn validate(&self) -> Result<()> {
        let bad = |field, value: String, expected| Err(PlanError::InvalidConfig { field, value, expected });
        if self.count > MAX_PROBLEMS {
            return bad("count", self.count.to_string(), "at most 1,000,000 problems");
        }
        const { assert!(MAX_PROBLEMS == 1_000_000 && MAX_OBSTACLES == 1000) };
        if self.obstacles[0] > self.obstacles[1]
            || self.obstacles[1] == 0
            || self.obstacles[1] > MAX_OBSTACLES
        {
            return bad(
                "obstacles",
                format!("{:?}", self.obstacles),
                "[min, max] with 0 <= min <= max, 1 <= max <= 1000",
            );
        }
        if !(self.radius[0] > 0.0 && self.radius[0] <= self.radius[1] && self.radius[1].is_finite()) {
            return bad("radius", format!("{:?}", self.radius), "[min, max] with 0 < min <= max");
        }
        if !(self.distance[0] >= 0.0 && self.distance[0] <= self.distance[1] && self.distance[1] <= 2.0) {
            return bad("distance", format!("{:?}", self.distance), "[min, max] with 0 <= min <= max <= 2");
        }
        if !(self.motion_resolution.is_finite() && self.motion_resolution > 0.0) {
            return bad("motion_resolution", self.motion_resolution.to_string(), "a number > 0");
        }
        Ok(())
    }
}

/// A set of `cfg.count` problems for `arm` whose straight-line motion from start to goal
/// collides, each solvable: kept only when RRT-Connect, given up to 20,000 samples on a
/// separate seed stream, finds a path (so a planner that fails on the set fails on a problem
/// known to have a solution). Fails on settings that fail [`ProblemSetConfig::validate`], a
/// motion resolution that fails [`check_resolution`] for the arm's joint box, and settings
/// whose circles leave so little room that [`MAX_DRAWS`] draws of a problem keep none
/// ([`PlanError::NoProblem`]).
pub fn random_problems(arm: &PlanarArm, cfg: &ProblemSetConfig) -> Result<ProblemSet> {
    arm.validate()?;
    cfg.validate()?;
    let reach: f64 = arm.link_lengths.iter().sum();
    let space = BoxSpace::new(&arm.joint_limits);
    check_resolution(&space, "motion_resolution", cfg.motion_resolution)?;
    let mut problems = Vec::with_capacity(cfg.count);
    let check = RrtConnectConfig {
        resolution: cfg.motion_resolution,
        max_iterations: 20_000,
        max_time: std::time::Duration::from_secs(60),
        ..RrtConnectConfig::default()
    };
    for i in 0..cfg.count {
        let mut rng = SplitMix64::new(derive_seed(cfg.seed, i as u64));
        let mut draws = 0;
        let problem = loop {
            if draws == MAX_DRAWS {
                return Err(PlanError::NoProblem {
                    index: i,
                    draws,
                    obstacles: cfg.obstacles,
                    radius: cfg.radius,
                    distance: cfg.distance,
                });
            }
            draws += 1;
            let n = cfg.obstacles[0] + rng.below((cfg.obstacles[1] - cfg.obstacles[0] + 1) as u64) as usize;
            let obstacles: Vec<[f64; 3]> = (0..n)
                .map(|_| {
                    let d = reach * (cfg.distance[0] + (cfg.distance[1] - cfg.distance[0]) * rng.uniform());
                    let a = std::f64::consts::TAU * rng.uniform();
                    let r = cfg.radius[0] + (cfg.radius[1] - cfg.radius[0]) * rng.uniform();
                    [arm.base[0] + d * a.cos(), arm.base[1] + d * a.sin(), r]
                })
                .collect();
            let circles: Vec<Circle> =
                obstacles.iter().map(|&[x, y, r]| Circle { center: [x, y], radius: r }).collect();
            let checker = ArmChecker { arm, circles: &circles };
            let mut draw = || {
                let mut q = vec![0.0; arm.dof()];
                for _ in 0..1000 {
                    space.sample(&mut rng, &mut q);
                    if checker.is_valid(&q) {
                        return Some(q);
                    }
                }
                None
            };
            let (Some(start), Some(goal)) = (draw(), draw()) else { continue };
            if motion_valid(&space, &checker, &start, &goal, cfg.motion_resolution) {
                continue;
            }
            let mut solver_rng = SplitMix64::new(derive_seed(derive_seed(cfg.seed, i as u64), 1));
            if rrt_connect(&space, &checker, &start, &goal, &check, &mut solver_rng)?.is_none() {
                continue;
            }
            break ArmProblem { id: i as u64, obstacles, start, goal };
        };
        problems.push(problem);
    }
    Ok(ProblemSet { robot: arm.clone(), motion_resolution: cfg.motion_resolution, problems })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(count: usize) -> ProblemSet {
        random_problems(&PlanarArm::three_link(), &ProblemSetConfig { count, seed: 1, ..Default::default() })
            .unwrap()
    }

    #[test]
    fn resolutions_too_fine_for_the_joint_box_are_refused() {
        let arm = PlanarArm::three_link();
        let space = BoxSpace::new(&arm.joint_limits);
        let min = space.max_extent() / crate::MAX_MOTION_STATES as f64;
        assert!(check_resolution(&space, "r", min).is_ok());
        assert!(check_resolution(&space, "r", 0.02).is_ok());
        for bad in [min / 2.0, 1e-300, 0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = check_resolution(&space, "r", bad).unwrap_err();
            assert!(matches!(e, PlanError::Resolution { field: "r", .. }), "{bad}: {e}");
        }
        let wide = BoxSpace::new(&[[-1e300, 1e300]; 3]);
        assert!(matches!(check_resolution(&wide, "r", 0.02), Err(PlanError::InvalidConfig { .. })));
        let p = &set(1).problems[0];
        let cfg = RrtConnectConfig { resolution: 1e-300, ..RrtConnectConfig::default() };
        let o = solve(&arm, p, &cfg, true, 0);
        assert!(!o.solved && o.error.as_deref().unwrap().contains("resolution = 1e-300"), "{o:?}");
        let cfg = ProblemSetConfig { count: 1, motion_resolution: 1e-300, ..Default::default() };
        assert!(matches!(random_problems(&arm, &cfg), Err(PlanError::Resolution { .. })));
    }

    #[test]
    fn many_runs_and_long_polish_stop_at_the_time_limit() {
        let arm = PlanarArm::three_link();
        let p = &set(1).problems[0];
        let cfg = RrtConnectConfig { max_time: Duration::from_millis(200), ..RrtConnectConfig::default() };
        let t0 = Instant::now();
        let o = solve_best_of(&arm, p, &cfg, true, 3, CheckerKind::Certified, usize::MAX);
        assert!(o.solved && t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
        let shortest =
            ShortestConfig { runs: 1, lattice: vec![0.3], polish: usize::MAX, ..Default::default() };
        let t0 = Instant::now();
        let o = solve_shortest(&arm, p, &cfg, 3, CheckerKind::Certified, &shortest);
        assert!(o.solved && t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
        let space = BoxSpace::new(&arm.joint_limits);
        let checker = ArmBatchChecker::new(&arm, &p.circles().unwrap()).unwrap();
        assert!(crate::path_valid(&space, &checker, &o.path, cfg.resolution));
        // Without the limit in reach, the same paths as before: many runs still give the best.
        let roomy = RrtConnectConfig::default();
        let a = solve_best_of(&arm, p, &roomy, true, 3, CheckerKind::Certified, 4);
        let b = solve_best_of(&arm, p, &roomy, true, 3, CheckerKind::Certified, 4);
        assert_eq!(a.path, b.path);
    }

    #[test]
    fn settings_that_leave_no_problem_fail_after_a_bounded_number_of_draws() {
        let arm = PlanarArm::three_link();
        let cfg = ProblemSetConfig { count: 2, obstacles: [5, 5], radius: [3.0, 3.0], ..Default::default() };
        match random_problems(&arm, &cfg) {
            Err(PlanError::NoProblem { index: 0, draws: MAX_DRAWS, obstacles: [5, 5], .. }) => {}
            other => panic!("{other:?}"),
        }
        let beyond = ProblemSetConfig { count: 1, distance: [1.5, 2.0], ..Default::default() };
        assert!(matches!(random_problems(&arm, &beyond), Err(PlanError::NoProblem { .. })));
        for bad in [
            ProblemSetConfig { count: MAX_PROBLEMS + 1, ..Default::default() },
            ProblemSetConfig { obstacles: [1, MAX_OBSTACLES + 1], ..Default::default() },
        ] {
            assert!(matches!(bad.validate(), Err(PlanError::InvalidConfig { .. })), "{bad:?}");
        }
    }

    #[test]
    fn lattices_over_many_joints_are_refused() {
        let arm = PlanarArm {
            link_lengths: vec![0.1; MAX_LATTICE_DOF + 1],
            joint_limits: vec![[-3.0, 3.0]; MAX_LATTICE_DOF + 1],
            ..PlanarArm::three_link()
        };
        let sh = ShortestConfig { lattice: vec![100.0], ..Default::default() };
        assert!(matches!(sh.validate(&arm), Err(PlanError::InvalidConfig { field: "lattice", .. })));
        let space = BoxSpace::new(&arm.joint_limits);
        let checker = ArmBatchChecker::new(&arm, &[]).unwrap();
        let (a, b) = (vec![0.0; arm.dof()], vec![0.5; arm.dof()]);
        assert_eq!(crate::reference::lattice_path(&space, &checker, &a, &b, 100.0, 0.02), None);
    }
}
