//! `PandaChecker` behind a C ABI, so that OMPL's planners (C++) plan with pgvl's collision
//! model: `bench/ompl-panda/rrt_connect_panda.cpp` calls it.
//!
//! ```c
//! void *pgvl_panda_checker(const char *obstacles_json, double opening, int vamp_limits);
//! int pgvl_panda_is_valid(const void *checker, const double *q);          /* 7 joints */
//! int pgvl_panda_motion_valid(const void *checker, const double *a, const double *b, double resolution);
//! void pgvl_panda_free(void *checker);
//! ```
//!
//! `pgvl_panda_checker` returns null on a malformed obstacle list (JSON of `pgvl_panda::Obstacle`s)
//! and prints why on stderr. `pgvl_panda_motion_valid` is [`pgvl_panda::Motions`]' check (the
//! states of `pgvl_plan::motion_valid`, eight at a time).

use std::ffi::{CStr, c_char, c_void};

use pgvl_panda::kinematics::{DOF, VAMP_LIMITS};
use pgvl_panda::{Motions, Obstacle, PandaChecker};
use pgvl_plan::{BoxSpace, MotionCheck, ValidityChecker};

struct Checker {
    checker: PandaChecker,
    space: BoxSpace,
}

/// A checker of the obstacles in `obstacles_json`, the fingers `opening` apart, in VAMP's joint
/// limits when `vamp_limits` is not 0 (else Franka's); null on bad input.
///
/// # Safety
/// `obstacles_json` is a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgvl_panda_checker(
    obstacles_json: *const c_char,
    opening: f64,
    vamp_limits: i32,
) -> *mut c_void {
    // SAFETY: the caller passes a NUL-terminated string.
    let text = unsafe { CStr::from_ptr(obstacles_json) }.to_string_lossy();
    let built = serde_json::from_str::<Vec<Obstacle>>(&text).map_err(|e| e.to_string()).and_then(|obs| {
        let c = PandaChecker::with_hand(&obs, 0.0, opening).map_err(|e| e.to_string())?;
        let c = if vamp_limits != 0 { c.with_limits(VAMP_LIMITS).map_err(|e| e.to_string())? } else { c };
        Ok(c)
    });
    match built {
        Ok(checker) => {
            let space = BoxSpace::new(checker.limits());
            Box::into_raw(Box::new(Checker { checker, space })).cast()
        }
        Err(e) => {
            eprintln!("pgvl_panda_checker: {e}");
            std::ptr::null_mut()
        }
    }
}

/// 1 when the 7 joint angles at `q` are valid, else 0.
///
/// # Safety
/// `checker` comes from `pgvl_panda_checker`; `q` points to 7 doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgvl_panda_is_valid(checker: *const c_void, q: *const f64) -> i32 {
    // SAFETY: as the caller promises.
    let (c, q) = unsafe { (&*checker.cast::<Checker>(), std::slice::from_raw_parts(q, DOF)) };
    i32::from(c.checker.is_valid(q))
}

/// 1 when the straight motion from `a` to `b`, checked at states `resolution` apart, is valid.
///
/// # Safety
/// `checker` comes from `pgvl_panda_checker`; `a` and `b` point to 7 doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgvl_panda_motion_valid(
    checker: *const c_void,
    a: *const f64,
    b: *const f64,
    resolution: f64,
) -> i32 {
    // SAFETY: as the caller promises.
    let (c, a, b) = unsafe {
        (&*checker.cast::<Checker>(), std::slice::from_raw_parts(a, DOF), std::slice::from_raw_parts(b, DOF))
    };
    i32::from(Motions(&c.checker).motion(&c.space, a, b, resolution))
}

/// Frees a checker.
///
/// # Safety
/// `checker` comes from `pgvl_panda_checker` and is not used again.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pgvl_panda_free(checker: *mut c_void) {
    if !checker.is_null() {
        // SAFETY: made by `Box::into_raw` in `pgvl_panda_checker`.
        drop(unsafe { Box::from_raw(checker.cast::<Checker>()) });
    }
}
