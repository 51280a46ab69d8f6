//! Solving one arm problem: RRT-Connect and shortcutting (`solve`, `solve_with`), the best of
//! several runs (`solve_best_of`), and the shortest of runs and lattice searches
//! (`solve_shortest`), each within a time limit.

use super::*;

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
pub(super) fn left(deadline: Instant) -> Duration {
    deadline.saturating_duration_since(Instant::now())
}

/// Whether `deadline` has passed.
pub(super) fn passed(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// [`solve_with`] within `deadline` (when given; else `cfg.max_time` from the start of
/// planning).
pub(super) fn attempt(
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
/// of the obstacles, which shortcutting cannot change, so the shortest of several is closer to
/// the optimum than one (`bench/ompl/README.md` measures how much). `runs = 1` is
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
pub(super) fn best_of_until(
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
pub(super) struct Shortener<'a> {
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
pub(super) const LATTICE_STREAM: u64 = 1 << 40;
pub(super) const POLISH_STREAM: u64 = 1 << 41;

/// The shortest path among `cfg.runs` RRT-Connect runs ([`solve_best_of`], each shortcut) and,
/// for each spacing of `cfg.lattice`, the path of a lattice search shortcut from
/// `cfg.lattice_shortcuts` seeds; the shortest candidate is then polished (`cfg.polish`).
/// Settings that fail [`ShortestConfig::validate`] come back as an unsolved outcome with the
/// error, before any planning. The lattice searches find the side of each obstacle that
/// independent runs can all miss (`bench/ompl/README.md` has the path lengths against a
/// reference optimum and the times). `time_ms` covers everything; the problem counts as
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
