//! Random sets of arm problems whose straight-line motion collides, each known to be solvable.

use super::*;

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
