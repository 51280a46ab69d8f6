//! Problems in a scene: a valid start near the Panda's ready pose and a valid goal whose tool
//! centre point lies in the scene's target region, kept only when RRT-Connect connects them.

use pgvl_plan::{BoxSpace, RrtConnectConfig, rrt_connect};
use pgvl_world::SplitMix64;
use serde::{Deserialize, Serialize};

use super::{Family, Scene};
use crate::checker::{Motions, PandaChecker};
use crate::kinematics::DOF;
use crate::math::{Vec3, norm, sub};
use pgvl_plan::ValidityChecker;

/// The configuration Franka's documentation shows as the arm's ready pose.
pub const READY: [f64; DOF] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// A planning problem in a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    /// The start configuration: valid.
    pub start: [f64; DOF],
    /// The goal configuration: valid, its tool centre point in the scene's target region.
    pub goal: [f64; DOF],
}

/// No problem could be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProblemError {
    /// No valid goal puts the hand in the target, or none is connected to a start.
    #[error(
        "`target`: no valid goal with the hand in the target region {centre:?} ± {half_extents:?} that RRT-Connect \
         reaches from a valid start, in {attempts} attempts (expected a region the arm can reach, clear of the obstacles)"
    )]
    Unreachable {
        /// The region's centre.
        centre: Vec3,
        /// Its half sides.
        half_extents: Vec3,
        /// Goals tried.
        attempts: usize,
    },
}

/// How hard [`draw_problem`] tries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawConfig {
    /// Goals tried before the target counts as unreachable.
    pub attempts: usize,
    /// Steps of the position-only inverse kinematics per goal tried.
    pub ik_steps: usize,
    /// The planner's sample budget for the connection test.
    pub planner_iterations: usize,
    /// Whether a goal is kept only when RRT-Connect connects it to the start (otherwise every
    /// valid goal in the target is kept, and the caller's own planner decides).
    pub connect: bool,
}

impl Default for DrawConfig {
    fn default() -> Self {
        Self { attempts: 400, ik_steps: 60, planner_iterations: 20_000, connect: true }
    }
}

/// The tool centre point at `q`.
fn tcp(q: &[f64; DOF]) -> Vec3 {
    crate::tcp(q).pos
}

/// The tool centre point at `q` and the position Jacobian's columns, one per joint: joint `j`
/// turns frame `j + 1` about its `z`, so its column is that axis crossed with the lever from the
/// frame's origin to the tool centre point.
fn jacobian(q: &[f64; DOF]) -> (Vec3, [Vec3; DOF]) {
    let frames = crate::forward(q);
    let p = frames[crate::Link::Tcp as usize].pos;
    let columns = std::array::from_fn(|j| {
        let f = &frames[j + 1];
        let axis = [f.rot[0][2], f.rot[1][2], f.rot[2][2]];
        let r = sub(p, f.pos);
        [axis[1] * r[2] - axis[2] * r[1], axis[2] * r[0] - axis[0] * r[2], axis[0] * r[1] - axis[1] * r[0]]
    });
    (p, columns)
}

/// Moves `q` so that its tool centre point approaches `target`: damped least squares on the
/// position Jacobian ([`jacobian`]), joints clamped to the checker's limits.
fn reach(q: &mut [f64; DOF], target: Vec3, steps: usize, limits: &[[f64; 2]; DOF]) {
    for _ in 0..steps {
        let (p, jac) = jacobian(q);
        let e = sub(target, p);
        if norm(e) < 1e-4 {
            return;
        }
        // dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e.
        let lambda = 0.05;
        let mut a = [[0.0; 3]; 3];
        for (r, row) in a.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = (0..DOF).map(|j| jac[j][r] * jac[j][c]).sum::<f64>()
                    + if r == c { lambda * lambda } else { 0.0 };
            }
        }
        let Some(w) = solve3(a, e) else { return };
        for j in 0..DOF {
            let step = jac[j][0] * w[0] + jac[j][1] * w[1] + jac[j][2] * w[2];
            q[j] = (q[j] + step.clamp(-0.3, 0.3)).clamp(limits[j][0], limits[j][1]);
        }
    }
}

/// `a⁻¹ b` for a 3×3 `a` by Cramer's rule; `None` when `a` is singular.
fn solve3(a: [[f64; 3]; 3], b: Vec3) -> Option<Vec3> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d.abs() < 1e-15 {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][k] = b[r];
        }
        *o = det(m) / d;
    }
    Some(out)
}

/// A problem in `scene` for `checker` (built for the scene's obstacles), drawn from `seed`: the
/// same seed, the same problem. The start is the ready pose moved by up to ±0.3 rad per joint,
/// redrawn until valid; each goal tried starts from a uniform configuration, is moved by inverse
/// kinematics towards a uniform point of the target region, and is kept when valid, its tool
/// centre point inside the region, and (with [`DrawConfig::connect`]) RRT-Connect connects it to
/// the start within the budget.
pub fn draw_problem(
    scene: &Scene,
    checker: &PandaChecker,
    seed: u64,
    cfg: &DrawConfig,
) -> Result<Problem, ProblemError> {
    let mut rng = SplitMix64::new(seed);
    let limits = *checker.limits();
    let space = BoxSpace::new(&limits);
    let planner = RrtConnectConfig {
        range: Some(1.0),
        resolution: 1.0 / 32.0,
        max_iterations: cfg.planner_iterations,
        ..RrtConnectConfig::default()
    };
    let t = scene.target;
    let unreachable = || ProblemError::Unreachable {
        centre: t.centre,
        half_extents: t.half_extents,
        attempts: cfg.attempts,
    };
    let mut start = None;
    for _ in 0..1000 {
        let q: [f64; DOF] = std::array::from_fn(|j| {
            (READY[j] + 0.6 * (rng.uniform() - 0.5)).clamp(limits[j][0], limits[j][1])
        });
        if checker.is_valid(&q) {
            start = Some(q);
            break;
        }
    }
    let start = start.ok_or_else(unreachable)?;
    for _ in 0..cfg.attempts {
        let mut q: [f64; DOF] =
            std::array::from_fn(|j| limits[j][0] + rng.uniform() * (limits[j][1] - limits[j][0]));
        let aim: Vec3 =
            std::array::from_fn(|k| t.centre[k] + (2.0 * rng.uniform() - 1.0) * t.half_extents[k]);
        reach(&mut q, aim, cfg.ik_steps, &limits);
        if !t.contains(tcp(&q)) || !checker.is_valid(&q) {
            continue;
        }
        let mut plan_rng = SplitMix64::new(rng.next_u64());
        if !cfg.connect {
            return Ok(Problem { start, goal: q });
        }
        if let Ok(Some(_)) = rrt_connect(&space, &Motions(checker), &start, &q, &planner, &mut plan_rng) {
            return Ok(Problem { start, goal: q });
        }
    }
    Err(unreachable())
}

/// A scene of one of `families` and a problem in it, drawn from `seed` (the same seed, the same
/// scene and problem): up to `tries` scenes, each of a uniform family, given a problem by
/// [`draw_problem`] with a checker keeping `margin` (metres) from its obstacles. `check` may
/// refuse a scene with an error before its problem is drawn. `Ok(Err(e))` when no scene gave a
/// problem, `e` the last one's reason.
pub fn draw_in_families<E>(
    families: &[Family],
    seed: u64,
    tries: usize,
    margin: f64,
    cfg: &DrawConfig,
    check: impl Fn(Family, &Scene) -> Result<(), E>,
) -> Result<Result<(Family, Scene, Problem), ProblemError>, E> {
    let mut rng = SplitMix64::new(seed);
    let mut last = ProblemError::Unreachable { centre: [0.0; 3], half_extents: [0.0; 3], attempts: 0 };
    for _ in 0..tries {
        let family = families[rng.below(families.len() as u64) as usize];
        let scene = family.generate(rng.next_u64());
        let problem_seed = rng.next_u64();
        check(family, &scene)?;
        // A generated scene's obstacles are valid.
        let Ok(checker) = PandaChecker::with_margin(&scene.obstacles, margin) else { continue };
        match draw_problem(&scene, &checker, problem_seed, cfg) {
            Ok(p) => return Ok(Ok((family, scene, p))),
            Err(e) => last = e,
        }
    }
    Ok(Err(last))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Family, Region};

    #[test]
    fn every_family_gets_problems_with_the_hand_in_its_target_and_the_same_for_a_seed() {
        for f in Family::ALL {
            let scene = f.generate(3);
            let checker = PandaChecker::with_hand(&scene.obstacles, 0.0, 0.04).unwrap();
            let cfg = DrawConfig::default();
            let p = draw_problem(&scene, &checker, 11, &cfg).unwrap_or_else(|e| panic!("{f:?}: {e}"));
            assert!(checker.is_valid(&p.start) && checker.is_valid(&p.goal), "{f:?}");
            assert!(scene.target.contains(tcp(&p.goal)), "{f:?}");
            assert_eq!(draw_problem(&scene, &checker, 11, &cfg).unwrap(), p, "{f:?}");
        }
    }

    #[test]
    fn the_jacobian_matches_finite_differences() {
        for q in [READY, [0.3, 0.2, -0.5, -1.5, 0.7, 2.0, -0.4]] {
            let (p, columns) = jacobian(&q);
            for (j, col) in columns.iter().enumerate() {
                let h = 1e-6;
                let mut dq = q;
                dq[j] += h;
                let fd = sub(tcp(&dq), p).map(|v| v / h);
                assert!(norm(sub(*col, fd)) < 1e-5, "joint {j}: {col:?} vs {fd:?}");
            }
        }
    }

    #[test]
    fn a_target_out_of_reach_is_refused_naming_the_target() {
        let mut scene = Family::Table.generate(1);
        scene.target = Region { centre: [3.0, 0.0, 0.5], half_extents: [0.05; 3] };
        let checker = PandaChecker::new(&scene.obstacles).unwrap();
        let cfg = DrawConfig { attempts: 20, ..DrawConfig::default() };
        let e = draw_problem(&scene, &checker, 0, &cfg).unwrap_err();
        assert!(e.to_string().starts_with("`target`"), "{e}");
    }
}
