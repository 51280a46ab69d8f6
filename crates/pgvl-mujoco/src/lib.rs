//! An optional MuJoCo simulator of pgvl's reacher (a planar arm of three hinge joints driven by
//! position actuators), behind [`pgvl_world::ArmDynamics`].
//!
//! The simulator needs MuJoCo 3.17.0 and is compiled only with the `mujoco` feature:
//!
//! ```text
//! cargo setup-mujoco                                  # once: puts libmujoco.so into .mujoco/
//! cargo test -p pgvl-mujoco --features mujoco
//! ```
//!
//! Without the feature the crate holds only [`AVAILABLE`] (false), the model text
//! [`REACHER_MJCF`], the error type and [`reacher`], which then reports
//! [`MujocoError::Disabled`]: code can name the simulator without `cfg` attributes of its own.

mod error;
#[cfg(feature = "mujoco")]
mod sim;

pub use error::MujocoError;
#[cfg(feature = "mujoco")]
pub use sim::MujocoArm;

/// Whether this build links MuJoCo (the `mujoco` feature is on).
pub const AVAILABLE: bool = cfg!(feature = "mujoco");

/// The MJCF of the reacher: links of 1.0, 0.8 and 0.6 in the x-y plane from the origin, hinges
/// about z within ±2.5 rad, position actuators (kp 40), no gravity and no contacts. Its geometry
/// matches `pgvl_world::ReacherConfig::default().arm`, which the renderer draws.
pub const REACHER_MJCF: &str = include_str!("../../../assets/reacher3.xml");

/// The number of joints (and actuators) a model must have: the reacher's three.
pub const REACHER_JOINTS: usize = 3;

/// Physics steps of 0.01 s per control step in the reacher experiments.
pub const DEFAULT_SUBSTEPS: usize = 5;

/// The reacher of [`REACHER_MJCF`] with `substeps` physics steps per control step, boxed as the
/// world's simulator; [`MujocoError::Disabled`] when the crate was built without `mujoco`.
pub fn reacher(substeps: usize) -> Result<Box<dyn pgvl_world::ArmDynamics>, MujocoError> {
    #[cfg(feature = "mujoco")]
    {
        Ok(Box::new(MujocoArm::from_xml(REACHER_MJCF, substeps)?))
    }
    #[cfg(not(feature = "mujoco"))]
    {
        let _ = substeps;
        Err(MujocoError::Disabled)
    }
}
