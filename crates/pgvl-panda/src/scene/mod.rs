//! Scenes for the Panda: obstacles and a target region for the hand, as a JSON file a user can
//! write by hand ([`Scene::from_json`], [`read_scene`]), or drawn from a procedural family like
//! MotionBenchMaker's ([`Family`], [`Family::generate`]), seeded and reproducible; and problems
//! in a scene, a valid start and a valid goal whose hand lies in the target region
//! ([`draw_problem`]).
//!
//! The file, every key required but `family` and `orientation`:
//!
//! ```json
//! {"family": "table",
//!  "obstacles": [{"type": "cuboid", "centre": [0.6, 0, 0.2], "half_extents": [0.3, 0.4, 0.02],
//!                 "orientation": [0, 0, 0, 1]},
//!                {"type": "cylinder", "centre": [0.5, 0.1, 0.27], "radius": 0.03, "half_length": 0.05},
//!                {"type": "sphere", "centre": [0.7, -0.2, 0.26], "radius": 0.04}],
//!  "target": {"centre": [0.55, 0, 0.4], "half_extents": [0.1, 0.2, 0.05]}}
//! ```
//!
//! Lengths are metres in the base frame (`z` up, the arm's base at the origin).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::math::Vec3;
use crate::obstacle::{Obstacle, ObstacleError};

mod families;
mod problem_set;
mod problems;

pub use families::Family;
pub use problem_set::{
    PandaProblem, PandaProblemSet, PandaProblemsConfig, ProblemSetError, ROBOT, SolveConfig, solve,
};
pub use problems::{DrawConfig, Problem, ProblemError, READY, draw_in_families, draw_problem};

/// An axis-aligned box in the base frame: where a problem's goal puts the tool centre point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// The centre.
    pub centre: Vec3,
    /// Half of each side.
    pub half_extents: Vec3,
}

impl Region {
    /// Whether `p` lies inside (boundary included).
    pub fn contains(&self, p: Vec3) -> bool {
        (0..3).all(|i| (p[i] - self.centre[i]).abs() <= self.half_extents[i])
    }
}

/// A scene: obstacles, and the region a problem's goal puts the hand in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The family it was drawn from ([`Family::name`]), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Where goals put the tool centre point.
    pub target: Region,
}

/// A scene that cannot be read: the file, the field and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not the JSON of a scene: the path to the offending key and serde's message.
    #[error("{origin}: `{field}`: {message}")]
    Format {
        /// The file, or `scene` for a string.
        origin: String,
        /// The path to the key (`obstacles[2].radius`, or `.` for the whole).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A malformed obstacle.
    #[error("{origin}: {source}")]
    Obstacle {
        /// The file, or `scene` for a string.
        origin: String,
        /// The obstacle's error.
        source: ObstacleError,
    },
    /// A malformed target region.
    #[error("{origin}: `target.{field}` = {value}: expected {expected}")]
    Target {
        /// The file, or `scene` for a string.
        origin: String,
        /// The field of the region.
        field: &'static str,
        /// Its value as written.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
}

impl SceneError {
    /// The path to the offending field (`obstacles[2].radius`, `target.half_extents`), for
    /// callers that name it.
    pub fn field(&self) -> String {
        match self {
            SceneError::Io { .. } => String::new(),
            SceneError::Format { field, .. } => field.clone(),
            SceneError::Obstacle { source, .. } => format!("obstacles[{}].{}", source.index, source.field),
            SceneError::Target { field, .. } => format!("target.{field}"),
        }
    }
}

impl Scene {
    /// The scene in `text`, validated: every obstacle ([`Obstacle::validate`]) and the target
    /// (finite, half sides > 0). `origin` names the text in errors (a file's path).
    pub fn from_json(text: &str, origin: &str) -> Result<Self, SceneError> {
        let scene: Scene = parse_json(text).map_err(|(field, message)| SceneError::Format {
            origin: origin.to_string(),
            field,
            message,
        })?;
        scene.validate(origin)?;
        Ok(scene)
    }

    /// Checks every obstacle and the target region.
    pub fn validate(&self, origin: &str) -> Result<(), SceneError> {
        for (i, o) in self.obstacles.iter().enumerate() {
            o.validate(i).map_err(|source| SceneError::Obstacle { origin: origin.to_string(), source })?;
        }
        let t = &self.target;
        let bad = |field, value: &dyn std::fmt::Debug, expected| SceneError::Target {
            origin: origin.to_string(),
            field,
            value: format!("{value:?}"),
            expected,
        };
        if !t.centre.iter().all(|v| v.is_finite()) {
            return Err(bad("centre", &t.centre, "three finite coordinates (metres)"));
        }
        if !t.half_extents.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(bad("half_extents", &t.half_extents, "three finite half sides > 0 (metres)"));
        }
        Ok(())
    }

    /// The scene as pretty JSON, the format [`Scene::from_json`] reads.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

/// `T` from JSON `text`, or the path to the offending key (`obstacles[2].radius`, `.` for the
/// whole) and serde's message.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, (String, String)> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| (e.path().to_string(), e.inner().to_string()))
}

/// The scene in the JSON file `path` ([`Scene::from_json`]).
pub fn read_scene(path: &Path) -> Result<Scene, SceneError> {
    let origin = path.display().to_string();
    let text =
        std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: origin.clone(), source })?;
    Scene::from_json(&text, &origin)
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"{"family": "table",
        "obstacles": [{"type": "cuboid", "centre": [0.6, 0, 0.2], "half_extents": [0.3, 0.4, 0.02],
                       "orientation": [0, 0, 0, 1]},
                      {"type": "cylinder", "centre": [0.5, 0.1, 0.27], "radius": 0.03, "half_length": 0.05},
                      {"type": "sphere", "centre": [0.7, -0.2, 0.26], "radius": 0.04}],
        "target": {"centre": [0.55, 0, 0.4], "half_extents": [0.1, 0.2, 0.05]}}"#;

    #[test]
    fn the_documented_file_reads_and_round_trips() {
        let s = Scene::from_json(EXAMPLE, "example.json").unwrap();
        assert_eq!(s.obstacles.len(), 3);
        assert!(s.target.contains([0.6, 0.1, 0.42]) && !s.target.contains([0.6, 0.1, 0.5]));
        assert_eq!(Scene::from_json(&s.to_json(), "again").unwrap(), s);
        // The module's documentation shows the same file.
        let doc = include_str!("mod.rs");
        assert!(doc.contains(r#"//! {"family": "table","#));
    }

    fn without_target() -> String {
        let mut v: serde_json::Value = serde_json::from_str(EXAMPLE).unwrap();
        v.as_object_mut().unwrap().remove("target");
        v.to_string()
    }

    #[test]
    fn bad_files_name_the_field() {
        let cases = [
            (EXAMPLE.replace("\"radius\": 0.03", "\"radius\": -0.03"), "obstacles[1].radius"),
            // Inside an obstacle serde names the obstacle (its `type` tag buffers the rest).
            (EXAMPLE.replace("\"radius\": 0.04", "\"radius\": \"big\""), "obstacles[2]"),
            (
                EXAMPLE.replace("\"half_extents\": [0.1, 0.2, 0.05]", "\"half_extents\": [0.1, 0, 0.05]"),
                "target.half_extents",
            ),
            (EXAMPLE.replace("\"target\"", "\"goal\""), "goal"),
            (EXAMPLE.replace("\"type\": \"sphere\"", "\"type\": \"torus\""), "obstacles[2]"),
            (EXAMPLE.replace("\"family\": \"table\",", "\"family\": \"table\", \"colour\": 1,"), "colour"),
            (without_target(), "."),
        ];
        for (text, field) in cases {
            let e = Scene::from_json(&text, "s.json").unwrap_err();
            assert!(e.field().starts_with(field), "{field}: {e} ({})", e.field());
            assert!(e.to_string().starts_with("s.json: "), "{e}");
        }
        let e = read_scene(Path::new("/nonexistent/scene.json")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/scene.json"), "{e}");
    }
}
