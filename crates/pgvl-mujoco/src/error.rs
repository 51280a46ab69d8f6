//! Why a MuJoCo arm could not be built.

use std::io;
use std::path::PathBuf;

/// A failure to build a MuJoCo arm (`MujocoArm`, with the `mujoco` feature) from an MJCF file or string. `origin` names where the
/// model came from: the file's path, or `<MJCF string>`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MujocoError {
    /// The crate was built without its `mujoco` feature.
    #[error(
        "MuJoCo support is not compiled in: build pgvl-mujoco with `--features mujoco` \
         (after `cargo setup-mujoco`)"
    )]
    Disabled,
    /// The MJCF file cannot be read.
    #[error("cannot read the MJCF file {}: {source}", path.display())]
    ReadFile {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },
    /// MuJoCo rejected the model.
    #[error("MuJoCo could not load the MJCF in {origin}: {message}")]
    Load {
        /// The file's path, or `<MJCF string>`.
        origin: String,
        /// MuJoCo's own message.
        message: String,
    },
    /// The model does not have the expected number of joints.
    #[error("the MJCF in {origin} has {found} joints: expected {expected} hinge joints")]
    JointCount {
        /// The file's path, or `<MJCF string>`.
        origin: String,
        /// The joints needed.
        expected: usize,
        /// The joints found.
        found: usize,
    },
    /// A joint is not a hinge (one angle per joint is what the world commands).
    #[error("joint {joint} of the MJCF in {origin} is a {found} joint: expected a hinge")]
    JointType {
        /// The file's path, or `<MJCF string>`.
        origin: String,
        /// The joint's index.
        joint: usize,
        /// Its type, as MuJoCo names it (e.g. `mjJNT_SLIDE`).
        found: String,
    },
    /// The model does not have one actuator per joint.
    #[error("the MJCF in {origin} has {found} actuators: expected {expected}, one per joint")]
    ActuatorCount {
        /// The file's path, or `<MJCF string>`.
        origin: String,
        /// The actuators needed.
        expected: usize,
        /// The actuators found.
        found: usize,
    },
    /// An actuator does not drive the joint of the same index.
    #[error("actuator {actuator} of the MJCF in {origin} does not drive joint {actuator} directly")]
    ActuatorTransmission {
        /// The file's path, or `<MJCF string>`.
        origin: String,
        /// The actuator's index.
        actuator: usize,
    },
    /// Zero physics steps per control step.
    #[error("substeps = {got}: expected at least 1 physics step per control step")]
    Substeps {
        /// The value received.
        got: usize,
    },
}
