//! The problem-file format of `pgvl plan --problems` and the outcome lines it writes.

use super::*;

pub(super) fn default_resolution() -> f64 {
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
