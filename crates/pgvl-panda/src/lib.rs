//! A 7-DoF Franka Emika Panda: its forward kinematics from Franka's modified Denavit-Hartenberg
//! parameters and joint limits ([`kinematics`]), a collision model of a tree of spheres on its links with
//! the link pairs that can touch ([`spheres`]), obstacles as oriented boxes, cylinders and
//! spheres ([`obstacle`]), a validity checker for the planners of `pgvl-plan` ([`checker`]), and
//! scenes with their problems ([`scene`]), a depth camera ([`camera`]), and the Panda as a pgvl
//! world ([`world`]).
//!
//! The kinematic figures are Franka's, the spheres are fitted to the Panda URDF's collision
//! meshes; `docs/panda.md` cites the sources. The hand is fixed and
//! closed. Lengths are in metres, angles in radians, frames right-handed with `z` up at the base.

pub mod camera;
pub mod checker;
pub mod kinematics;
pub mod math;
pub mod obstacle;
pub mod scene;
pub mod spheres;
pub mod world;

pub use camera::{Camera, CameraError, DepthImage, Label};
pub use checker::{CheckerError, Motions, PandaChecker};
pub use kinematics::{DOF, Frames, JOINT_LIMITS, Link, MAX_OPENING, forward, forward_open, tcp};
pub use math::{Iso, Vec3};
pub use obstacle::{Obstacle, ObstacleError};
pub use scene::{Family, Problem, Region, Scene, SceneError, draw_problem, read_scene};
pub use spheres::{COARSE, FINE, LINK_NODES, Node, SELF_PAIRS, Sphere, WRIST_PAIRS};
pub use world::{PandaConfig, PandaPlannerConfig, PandaWorld, SLOT_WIDTH};
