//! How the reacher's joints respond to a commanded target over one control step: the seam
//! between the world and its simulator (the analytic [`KinematicArm`] here, MuJoCo in the
//! `pgvl-mujoco` crate).

use std::fmt;

use crate::{Result, WorldError};

/// A simulator of the reacher's joints. The world commands a target configuration `q + u`
/// (already clipped to the step limit and the joint limits) once per control step; the
/// simulator advances and reports the configuration it reached. Velocities, where the simulator
/// has them, carry over from step to step within an episode and are zeroed by [`reset`].
///
/// [`reset`]: ArmDynamics::reset
pub trait ArmDynamics: Send + Sync + fmt::Debug {
    /// The simulator's name as written in configs (`kinematic`, `mujoco`).
    fn name(&self) -> &'static str;

    /// Number of joints simulated.
    fn joints(&self) -> usize;

    /// Puts the arm at rest (zero velocity) in configuration `q` (`joints()` values, radians).
    fn reset(&mut self, q: &[f64]) -> Result<()>;

    /// Commands joint targets `target` for one control step, advances, and writes the
    /// configuration reached into `q`. Both slices hold `joints()` values.
    fn step(&mut self, target: &[f64], q: &mut [f64]) -> Result<()>;

    /// A copy with the same model and state, for another thread.
    fn clone_box(&self) -> Box<dyn ArmDynamics>;
}

impl Clone for Box<dyn ArmDynamics> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// The zero-install simulator: an ideal position-controlled arm that reaches each commanded
/// target exactly within one control step (100 % of the commanded change is realised).
#[derive(Debug, Clone)]
pub struct KinematicArm {
    q: Vec<f64>,
}

impl KinematicArm {
    /// An arm of `joints` joints, at rest at zero.
    pub fn new(joints: usize) -> Self {
        Self { q: vec![0.0; joints] }
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got { Ok(()) } else { Err(WorldError::Shape { what, expected, got }) }
}

impl ArmDynamics for KinematicArm {
    fn name(&self) -> &'static str {
        "kinematic"
    }

    fn joints(&self) -> usize {
        self.q.len()
    }

    fn reset(&mut self, q: &[f64]) -> Result<()> {
        check_len("q", self.q.len(), q.len())?;
        self.q.copy_from_slice(q);
        Ok(())
    }

    fn step(&mut self, target: &[f64], q: &mut [f64]) -> Result<()> {
        check_len("target", self.q.len(), target.len())?;
        check_len("q", self.q.len(), q.len())?;
        self.q.copy_from_slice(target);
        q.copy_from_slice(target);
        Ok(())
    }

    fn clone_box(&self) -> Box<dyn ArmDynamics> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kinematic_arm_reaches_its_target_and_checks_shapes() {
        let mut arm: Box<dyn ArmDynamics> = Box::new(KinematicArm::new(3));
        arm.reset(&[0.1, 0.2, 0.3]).unwrap();
        let mut q = [0.0; 3];
        arm.step(&[0.2, 0.1, 0.0], &mut q).unwrap();
        assert_eq!(q, [0.2, 0.1, 0.0]);
        let copy = arm.clone();
        assert_eq!(copy.name(), "kinematic");
        assert!(arm.step(&[0.0; 2], &mut q).is_err());
        assert!(arm.reset(&[0.0; 4]).is_err());
    }
}
