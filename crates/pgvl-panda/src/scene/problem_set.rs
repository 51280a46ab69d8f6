//! Files of Panda planning problems, what `pgvl plan` solves and `pgvl problems --robot panda`
//! writes, every key required but `motion_resolution`, `joint_limits` and `family`:
//!
//! ```json
//! {"robot": "panda", "motion_resolution": 0.03125,
//!  "joint_limits": [[-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.0698],
//!                   [-2.8973, 2.8973], [-0.0175, 3.7525], [-2.8973, 2.8973]],
//!  "problems": [{"id": 0, "family": "table",
//!                "obstacles": [{"type": "sphere", "centre": [0.5, 0.0, 0.6], "radius": 0.1}],
//!                "start": [0, -0.785, 0, -2.356, 0, 1.571, 0.785],
//!                "goal": [0.5, 0.3, 0, -1.8, 0, 2.0, 0.785]}]}
//! ```
//!
//! Obstacles are written as in a scene file ([`crate::scene`]); the joint limits default to
//! Franka's ([`JOINT_LIMITS`]); `finger_opening` (each finger's distance from the middle) to 0,
//! the hand closed.

use std::time::{Duration, Instant};

use pgvl_plan::arm::Outcome;
use pgvl_plan::{BoxSpace, RrtConnectConfig, path_length, reduce_vertices, rrt_connect, shortcut};
use pgvl_world::{SplitMix64, derive_seed};
use serde::{Deserialize, Serialize};

use super::{DrawConfig, Family, ProblemError, draw_in_families};
use crate::checker::{Motions, PandaChecker};
use crate::kinematics::{DOF, JOINT_LIMITS};
use crate::obstacle::Obstacle;

/// The `robot` key of a Panda problem file.
pub const ROBOT: &str = "panda";

/// A file of Panda problems.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PandaProblemSet {
    /// Always [`ROBOT`].
    pub robot: String,
    /// Motions are checked at states this far apart (radians, the largest joint change).
    #[serde(default = "default_resolution")]
    pub motion_resolution: f64,
    /// Each joint's `[min, max]` (radians); joints 6 and 7 within
    /// [`VAMP_LIMITS`](crate::kinematics::VAMP_LIMITS).
    #[serde(default = "franka_limits")]
    pub joint_limits: [[f64; 2]; DOF],
    /// Each finger's distance from the middle (metres, 0 to
    /// [`MAX_OPENING`](crate::MAX_OPENING); MotionBenchMaker's problems hold 0.065).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub finger_opening: f64,
    /// The problems.
    pub problems: Vec<PandaProblem>,
}

fn default_resolution() -> f64 {
    1.0 / 32.0
}

fn franka_limits() -> [[f64; 2]; DOF] {
    JOINT_LIMITS
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// One problem: obstacles, a start and a goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PandaProblem {
    /// The problem's id, which seeds its planner.
    pub id: u64,
    /// The scene family it was drawn from, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The start configuration.
    pub start: [f64; DOF],
    /// The goal configuration.
    pub goal: [f64; DOF],
}

/// A problem file that cannot be used: the origin, the field and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}: `{field}`: {message}")]
pub struct ProblemSetError {
    /// The file, or what the text came from.
    pub origin: String,
    /// The path to the key (`problems[3].obstacles[1].radius`, `.` for the whole).
    pub field: String,
    /// What is wrong and what was expected.
    pub message: String,
}

impl PandaProblemSet {
    /// The problem set in `text`, checked: the robot, the resolution, the limits, every
    /// obstacle, and every start and goal finite and within the limits. `origin` names the text
    /// in errors (a file's path).
    pub fn from_json(text: &str, origin: &str) -> Result<Self, ProblemSetError> {
        let set: Self = super::parse_json(text).map_err(|(field, message)| ProblemSetError {
            origin: origin.to_string(),
            field,
            message,
        })?;
        set.validate(origin)?;
        Ok(set)
    }

    /// See [`PandaProblemSet::from_json`].
    pub fn validate(&self, origin: &str) -> Result<(), ProblemSetError> {
        let bad =
            |field: String, message: String| ProblemSetError { origin: origin.to_string(), field, message };
        if self.robot != ROBOT {
            return Err(bad("robot".into(), format!("\"{}\": expected \"{ROBOT}\"", self.robot)));
        }
        let r = self.motion_resolution;
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            return Err(bad(
                "motion_resolution".into(),
                format!("{r}: expected a spacing in (0, 1] (radians)"),
            ));
        }
        PandaChecker::new(&[])
            .and_then(|c| c.with_limits(self.joint_limits))
            .map_err(|e| bad("joint_limits".into(), e.to_string()))?;
        PandaChecker::with_hand(&[], 0.0, self.finger_opening)
            .map_err(|e| bad("finger_opening".into(), e.to_string()))?;
        for (i, p) in self.problems.iter().enumerate() {
            for (k, o) in p.obstacles.iter().enumerate() {
                o.validate(k).map_err(|e| {
                    bad(
                        format!("problems[{i}].obstacles[{k}].{}", e.field),
                        format!("{}: expected {}", e.value, e.expected),
                    )
                })?;
            }
            for (what, q) in [("start", &p.start), ("goal", &p.goal)] {
                if !crate::kinematics::within(q, &self.joint_limits) {
                    return Err(bad(
                        format!("problems[{i}].{what}"),
                        format!("{q:?}: expected joint angles within joint_limits"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// How [`solve`] plans.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveConfig {
    /// The longest step a tree grows by (`None`: OMPL's default, 0.2 × the joint box's diagonal).
    pub range: Option<f64>,
    /// Give up after this much wall time (planning and shortcutting together).
    pub max_time: Duration,
    /// Shorten the path: its vertices reduced, then random shortcuts until `patience` in a row
    /// gain nothing.
    pub shortcut: bool,
    /// See `shortcut`.
    pub patience: usize,
    /// The seed; each problem plans from `derive_seed(seed, id)`.
    pub seed: u64,
}

impl Default for SolveConfig {
    fn default() -> Self {
        Self { range: Some(1.0), max_time: Duration::from_secs(5), shortcut: false, patience: 20, seed: 0 }
    }
}

/// Problem `p` of `set` solved with RRT-Connect on the sphere model ([`Motions`]), on this
/// thread: the path, its length and the wall time; unsolved (with `error` saying why) when the
/// start or the goal is invalid, unsolved without an error when the planner ran out of time.
pub fn solve(set: &PandaProblemSet, p: &PandaProblem, cfg: &SolveConfig) -> Outcome {
    let started = Instant::now();
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    let checker = match PandaChecker::with_hand(&p.obstacles, 0.0, set.finger_opening)
        .and_then(|c| c.with_limits(set.joint_limits))
    {
        Ok(c) => c,
        Err(e) => return Outcome::unsolved(p.id, 0.0, Some(e.to_string())),
    };
    let space = BoxSpace::new(checker.limits());
    let rrt = RrtConnectConfig {
        range: cfg.range,
        resolution: set.motion_resolution,
        max_time: cfg.max_time,
        ..RrtConnectConfig::default()
    };
    let mut rng = SplitMix64::new(derive_seed(cfg.seed, p.id));
    let motions = Motions(&checker);
    match rrt_connect(&space, &motions, &p.start, &p.goal, &rrt, &mut rng) {
        Err(e) => Outcome::unsolved(p.id, ms(started), Some(e.to_string())),
        Ok(None) => Outcome::unsolved(p.id, ms(started), None),
        Ok(Some(solution)) => {
            let mut path = solution.path;
            if cfg.shortcut {
                reduce_vertices(&space, &motions, &mut path, set.motion_resolution);
                shortcut(&space, &motions, &mut path, set.motion_resolution, cfg.patience, &mut rng);
            }
            let length = path_length(&space, &path);
            Outcome {
                id: p.id,
                solved: true,
                time_ms: ms(started),
                path,
                path_length: Some(length),
                error: None,
            }
        }
    }
}

/// What `pgvl problems --robot panda` draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PandaProblemsConfig {
    /// Problems in the set.
    pub count: usize,
    /// The seed: problem `i` comes from `derive_seed(seed, i)`.
    pub seed: u64,
    /// The scene families, each equally likely (names as [`Family::name`]).
    pub families: Vec<String>,
}

impl Default for PandaProblemsConfig {
    fn default() -> Self {
        Self { count: 100, seed: 0, families: Family::ALL.iter().map(|f| f.name().to_string()).collect() }
    }
}

/// Scenes drawn for one problem before its families count as unreachable.
const SCENE_TRIES: usize = 16;

impl PandaProblemsConfig {
    /// The families, or the key and what was expected.
    pub fn families(&self) -> Result<Vec<Family>, String> {
        Family::parse_list(&self.families)
            .map_err(|(value, expected)| format!("config key `families` = {value}: expected {expected}"))
    }

    /// Problem `i` of the set: a scene of one of the families and a problem in it that
    /// RRT-Connect connects ([`draw_problem`](super::draw_problem)), the scene redrawn when its target is
    /// unreachable ([`draw_in_families`]). The same config and `i`, the same problem.
    pub fn problem(&self, i: usize) -> Result<PandaProblem, ProblemError> {
        let families = self.families().unwrap_or_else(|_| Family::ALL.to_vec());
        let seed = derive_seed(self.seed, i as u64);
        let drawn = draw_in_families(&families, seed, SCENE_TRIES, 0.0, &DrawConfig::default(), |_, _| {
            Ok::<(), std::convert::Infallible>(())
        });
        let Ok(drawn) = drawn;
        let (family, scene, p) = drawn?;
        Ok(PandaProblem {
            id: i as u64,
            family: Some(family.name().to_string()),
            obstacles: scene.obstacles,
            start: p.start,
            goal: p.goal,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drawn_set_reads_back_and_its_problems_are_solved() {
        let cfg = PandaProblemsConfig { count: 6, seed: 4, ..PandaProblemsConfig::default() };
        let problems: Vec<PandaProblem> = (0..cfg.count).map(|i| cfg.problem(i).unwrap()).collect();
        assert_eq!(cfg.problem(3).unwrap(), problems[3]);
        let set = PandaProblemSet {
            robot: ROBOT.into(),
            motion_resolution: default_resolution(),
            joint_limits: JOINT_LIMITS,
            finger_opening: 0.0,
            problems,
        };
        let text = serde_json::to_string(&set).unwrap();
        let back = PandaProblemSet::from_json(&text, "test").unwrap();
        assert_eq!(back, set);
        let solve_cfg = SolveConfig { shortcut: true, ..SolveConfig::default() };
        for p in &set.problems {
            let o = solve(&set, p, &solve_cfg);
            assert!(o.solved && o.error.is_none(), "{o:?}");
            assert_eq!(o.path.first().unwrap().as_slice(), p.start.as_slice());
            assert_eq!(o.path.last().unwrap().as_slice(), p.goal.as_slice());
            // Every motion of the path is valid.
            let checker = PandaChecker::new(&p.obstacles).unwrap();
            let space = BoxSpace::new(&JOINT_LIMITS);
            for w in o.path.windows(2) {
                assert!(pgvl_plan::MotionCheck::motion(
                    &Motions(&checker),
                    &space,
                    &w[0],
                    &w[1],
                    set.motion_resolution
                ));
            }
            // The same seed, the same path.
            assert_eq!(solve(&set, p, &solve_cfg).path, o.path);
        }
    }

    #[test]
    fn bad_files_name_the_field() {
        let set = |problems: &str| format!(r#"{{"robot": "panda", "problems": [{problems}]}}"#);
        let ok = r#"{"id": 0, "obstacles": [], "start": [0, -0.785, 0, -2.356, 0, 1.571, 0.785], "goal": [0.5, 0.3, 0, -1.8, 0, 2.0, 0.785]}"#;
        PandaProblemSet::from_json(&set(ok), "f.json").unwrap();
        let cases = [
            (r#"{"robot": "ur5", "problems": []}"#.to_string(), "robot"),
            (
                r#"{"robot": "panda", "motion_resolution": 0, "problems": []}"#.to_string(),
                "motion_resolution",
            ),
            (set(&ok.replace("\"id\": 0", "\"id\": -1")), "problems[0].id"),
            (set(&ok.replace("[0.5, 0.3,", "[9.5, 0.3,")), "problems[0].goal"),
            (set(&ok.replace("\"start\": [0,", "\"start\": [")), "problems[0].start"),
            (
                set(&ok.replace("[]", r#"[{"type": "sphere", "centre": [0, 0, 1], "radius": -1}]"#)),
                "problems[0].obstacles[0].radius",
            ),
            (set(&ok.replace("\"id\": 0", "\"id\": 0, \"colour\": 1")), "problems[0]"),
        ];
        for (text, field) in cases {
            let e = PandaProblemSet::from_json(&text, "f.json").unwrap_err();
            assert!(e.field.starts_with(field) && e.to_string().starts_with("f.json: "), "{field}: {e}");
        }
    }

    #[test]
    fn an_invalid_start_is_an_error_line_not_a_failure() {
        let mut p = PandaProblemsConfig::default().problem(0).unwrap();
        p.obstacles.push(Obstacle::Sphere { centre: crate::tcp(&p.start).pos, radius: 0.1 });
        let set = PandaProblemSet {
            robot: ROBOT.into(),
            motion_resolution: default_resolution(),
            joint_limits: JOINT_LIMITS,
            finger_opening: 0.0,
            problems: vec![p.clone()],
        };
        let o = solve(&set, &p, &SolveConfig::default());
        assert!(!o.solved && o.error.is_some(), "{o:?}");
    }
}
