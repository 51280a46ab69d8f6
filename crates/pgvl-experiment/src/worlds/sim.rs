//! Building worlds from configs and dataset metadata, with the simulator the config asks for
//! (MuJoCo only in builds with the `mujoco` feature).

use pgvl_learn::EpisodeSet;
use pgvl_world::{AnyWorld, ReacherConfig, ReacherWorld, SimKind};

use crate::{ExperimentError, Result};

/// The reacher world of `cfg`, stepped by the simulator `cfg.sim` names.
pub fn reacher(cfg: &ReacherConfig) -> Result<ReacherWorld> {
    match cfg.sim.kind {
        SimKind::Kinematic => Ok(ReacherWorld::kinematic(cfg.clone())?),
        SimKind::Mujoco => mujoco(cfg),
    }
}

#[cfg(feature = "mujoco")]
fn mujoco(cfg: &ReacherConfig) -> Result<ReacherWorld> {
    let arm = if cfg.sim.mjcf.is_empty() {
        pgvl_mujoco::MujocoArm::from_xml(pgvl_mujoco::REACHER_MJCF, cfg.sim.substeps)
    } else {
        pgvl_mujoco::MujocoArm::from_file(std::path::Path::new(&cfg.sim.mjcf), cfg.sim.substeps)
    }
    .map_err(|e| ExperimentError::input(format!("reacher.sim.mjcf: {e}")))?;
    Ok(ReacherWorld::with_dynamics(cfg.clone(), Box::new(arm))?)
}

#[cfg(not(feature = "mujoco"))]
fn mujoco(_: &ReacherConfig) -> Result<ReacherWorld> {
    Err(ExperimentError::input(
        "reacher.sim.kind = \"mujoco\" (--sim mujoco): this pgvl was built without MuJoCo; \
         run `cargo setup-mujoco`, then build with `--features mujoco`",
    ))
}

/// The world a dataset was generated in, from its metadata, with the same simulator.
pub fn of_dataset(set: &EpisodeSet) -> Result<AnyWorld> {
    let (name, json) = (set.world.as_str(), set.world_config.as_str());
    let bad = |e: &dyn std::fmt::Display| {
        ExperimentError::input(format!("{}: metadata `world_config`: {e}", set.path.display()))
    };
    // The reacher is the one world with a choice of simulator, which `AnyWorld::from_meta`
    // (kinematic only) cannot build.
    if name == pgvl_world::ReacherWorld::NAME {
        let cfg: ReacherConfig = serde_json::from_str(json).map_err(|e| bad(&e))?;
        return Ok(AnyWorld::Reacher(reacher(&cfg)?));
    }
    AnyWorld::from_meta(name, json).map_err(|e| bad(&e))
}
