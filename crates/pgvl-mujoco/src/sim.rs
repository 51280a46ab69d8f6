//! The MuJoCo arm: a compiled model shared read-only through an [`Arc`], and one state per arm.

use std::ffi::{CStr, CString, c_char, c_int};
use std::fmt;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use mujoco_rs::mujoco_c::{mj_deleteModel, mj_loadXML, mjVFS};
use mujoco_rs::prelude::{MjData, MjModel, MjModelError, MjtJoint, MjtObjBase, MjtTrn};
use mujoco_rs::wrappers::MjVfs;
use pgvl_world::{ArmDynamics, WorldError};

use crate::{MujocoError, REACHER_JOINTS};

const STRING_ORIGIN: &str = "<MJCF string>";
/// The file name mujoco-rs gives an MJCF string in its virtual file system.
const VFS_NAME: &str = "model.xml";

/// The reacher simulated by MuJoCo: each control step sets the position actuators' controls to the
/// commanded joint angles and advances `substeps` physics steps. Velocities carry over from step
/// to step and are zeroed by [`ArmDynamics::reset`].
///
/// The compiled model is shared by every clone (MuJoCo's `mjModel` is read-only while stepping);
/// each clone owns its state (`mjData`), so clones step independently on other threads.
#[derive(Clone)]
pub struct MujocoArm {
    data: MjData<Arc<MjModel>>,
    substeps: usize,
}

impl fmt::Debug for MujocoArm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("MujocoArm")
            .field("joints", &REACHER_JOINTS)
            .field("substeps", &self.substeps)
            .field("timestep", &self.timestep())
            .field("time", &self.data.time())
            .field("qpos", &self.data.qpos())
            .finish()
    }
}

/// MuJoCo's message for a failed load, on one line. mujoco-rs keeps only the first 100 bytes of
/// it, so the load is repeated through the C API with room for the whole message.
fn load_message(e: MjModelError, file: &Path, xml: Option<&str>) -> String {
    let short = match e {
        MjModelError::LoadFailed(message) => message,
        other => return other.to_string(),
    };
    let message = full_load_message(file, xml).unwrap_or(short);
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn full_load_message(file: &Path, xml: Option<&str>) -> Option<String> {
    let name = CString::new(file.to_str()?).ok()?;
    let mut vfs = MjVfs::new();
    if let Some(xml) = xml {
        vfs.add_from_buffer(file, xml.as_bytes()).ok()?;
    }
    let vfs_ptr: *const mjVFS = if xml.is_some() { vfs.ffi() } else { std::ptr::null() };
    let mut buffer = vec![0 as c_char; 4096];
    // SAFETY: `name` is NUL-terminated, `vfs_ptr` is null or a live VFS, and MuJoCo writes at most
    // `buffer.len()` bytes, NUL-terminated, into the zeroed buffer.
    let model = unsafe { mj_loadXML(name.as_ptr(), vfs_ptr, buffer.as_mut_ptr(), buffer.len() as c_int) };
    if !model.is_null() {
        // SAFETY: a model MuJoCo just allocated and nothing else refers to.
        unsafe { mj_deleteModel(model) };
        return None;
    }
    // SAFETY: the buffer is NUL-terminated (zeroed, and MuJoCo truncates within it).
    let message = unsafe { CStr::from_ptr(buffer.as_ptr()) }.to_string_lossy().into_owned();
    (!message.trim().is_empty()).then_some(message)
}

impl MujocoArm {
    /// Compiles the MJCF text `xml` (e.g. [`REACHER_MJCF`](crate::REACHER_MJCF)) into an arm that
    /// advances `substeps` physics steps per control step, at rest in the model's reference pose.
    ///
    /// The model must have exactly three hinge joints and one actuator per joint, actuator `i`
    /// driving joint `i`.
    pub fn from_xml(xml: &str, substeps: usize) -> Result<Self, MujocoError> {
        check_substeps(substeps)?;
        let model = MjModel::from_xml_string(xml).map_err(|e| MujocoError::Load {
            origin: STRING_ORIGIN.into(),
            message: load_message(e, Path::new(VFS_NAME), Some(xml)),
        })?;
        Self::from_model(model, STRING_ORIGIN, substeps)
    }

    /// Like [`from_xml`](Self::from_xml), from an MJCF file (files it includes are found relative
    /// to it).
    pub fn from_file(path: &Path, substeps: usize) -> Result<Self, MujocoError> {
        check_substeps(substeps)?;
        File::open(path).map_err(|source| MujocoError::ReadFile { path: path.to_owned(), source })?;
        let origin = path.display().to_string();
        let model = MjModel::from_xml(path).map_err(|e| MujocoError::Load {
            origin: origin.clone(),
            message: load_message(e, path, None),
        })?;
        Self::from_model(model, &origin, substeps)
    }

    fn from_model(model: MjModel, origin: &str, substeps: usize) -> Result<Self, MujocoError> {
        let joints = model.njnt() as usize;
        if joints != REACHER_JOINTS {
            return Err(MujocoError::JointCount {
                origin: origin.into(),
                expected: REACHER_JOINTS,
                found: joints,
            });
        }
        if let Some((joint, kind)) =
            model.jnt_type().iter().enumerate().find(|(_, t)| **t != MjtJoint::mjJNT_HINGE)
        {
            return Err(MujocoError::JointType { origin: origin.into(), joint, found: format!("{kind:?}") });
        }
        let actuators = model.nu() as usize;
        if actuators != REACHER_JOINTS {
            return Err(MujocoError::ActuatorCount {
                origin: origin.into(),
                expected: REACHER_JOINTS,
                found: actuators,
            });
        }
        let direct = |(i, (trn, id)): (usize, (&MjtTrn, &[i32; 2]))| {
            *trn == MjtTrn::mjTRN_JOINT && usize::try_from(id[0]).is_ok_and(|j| j == i)
        };
        if let Some(actuator) = model
            .actuator_trntype()
            .iter()
            .zip(model.actuator_trnid())
            .enumerate()
            .position(|pair| !direct(pair))
        {
            return Err(MujocoError::ActuatorTransmission { origin: origin.into(), actuator });
        }
        let mut data = MjData::new(Arc::new(model));
        data.forward();
        Ok(Self { data, substeps })
    }

    /// Physics steps per control step.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// The physics timestep, seconds (0.01 in the reacher's MJCF).
    pub fn timestep(&self) -> f64 {
        self.data.model().opt().timestep
    }

    /// Simulated seconds since the last reset.
    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// The joint velocities, rad/s.
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// `[lo, hi]` of each joint, radians, as the model declares them.
    pub fn joint_limits(&self) -> Vec<[f64; 2]> {
        self.data.model().jnt_range().to_vec()
    }

    /// The world position of the site named `name` (e.g. the reacher's `fingertip`) in the
    /// current state; `None` without such a site.
    pub fn site_position(&self, name: &str) -> Option<[f64; 3]> {
        let id = self.data.model().name_to_id(MjtObjBase::mjOBJ_SITE, name)?;
        self.data.site_xpos().get(id).copied()
    }

    /// The world position of the frame of the body named `name` (`link0`, `link1`, `link2`: the
    /// joints) in the current state; `None` without such a body.
    pub fn body_position(&self, name: &str) -> Option<[f64; 3]> {
        let id = self.data.model().name_to_id(MjtObjBase::mjOBJ_BODY, name)?;
        self.data.xpos().get(id).copied()
    }

    /// The underlying MuJoCo state, for what this wrapper does not expose.
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }
}

fn check_substeps(substeps: usize) -> Result<(), MujocoError> {
    if substeps == 0 { Err(MujocoError::Substeps { got: substeps }) } else { Ok(()) }
}

fn check_len(what: &'static str, got: usize) -> Result<(), WorldError> {
    if got == REACHER_JOINTS {
        Ok(())
    } else {
        Err(WorldError::Shape { what, expected: REACHER_JOINTS, got })
    }
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<(), WorldError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(WorldError::OutOfRange {
            what,
            index,
            value: values[index] as f32,
            expected: "a finite angle (radians)".into(),
        }),
    }
}

impl ArmDynamics for MujocoArm {
    fn name(&self) -> &'static str {
        "mujoco"
    }

    fn joints(&self) -> usize {
        REACHER_JOINTS
    }

    fn reset(&mut self, q: &[f64]) -> pgvl_world::Result<()> {
        check_len("q", q.len())?;
        check_finite("q", q)?;
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(q);
        self.data.ctrl_mut().copy_from_slice(q);
        // Positions of bodies and sites for the new configuration.
        self.data.forward();
        Ok(())
    }

    fn step(&mut self, target: &[f64], q: &mut [f64]) -> pgvl_world::Result<()> {
        check_len("target", target.len())?;
        check_len("q", q.len())?;
        check_finite("target", target)?;
        self.data.ctrl_mut().copy_from_slice(target);
        for _ in 0..self.substeps {
            self.data.step();
        }
        q.copy_from_slice(self.data.qpos());
        Ok(())
    }

    fn clone_box(&self) -> Box<dyn ArmDynamics> {
        Box::new(self.clone())
    }
}
