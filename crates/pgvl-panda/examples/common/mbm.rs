//! MotionBenchMaker's problems as `scripts/mbm_to_json.py` writes them, for the examples.

use std::collections::BTreeMap;

use pgvl_panda::Obstacle;
use pgvl_panda::kinematics::DOF;
use serde::Deserialize;

/// One problem: its number in its set, start, goal and obstacles.
#[derive(Deserialize)]
pub(crate) struct Problem {
    #[allow(dead_code)]
    pub(crate) id: usize,
    pub(crate) start: [f64; DOF],
    pub(crate) goal: [f64; DOF],
    pub(crate) obstacles: Vec<Obstacle>,
}

/// The file: the problems of each set.
#[derive(Deserialize)]
pub(crate) struct File {
    pub(crate) sets: BTreeMap<String, Vec<Problem>>,
}

/// The file at `path`.
pub(crate) fn read(path: &str) -> Result<File, Box<dyn std::error::Error>> {
    Ok(serde_json::from_str(&std::fs::read_to_string(path)?)?)
}
