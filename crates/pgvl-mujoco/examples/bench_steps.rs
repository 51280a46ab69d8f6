//! Steps the reacher's MJCF through `MujocoArm` on one thread and prints physics and control steps
//! per second, for comparison with `bench/mujoco_python.py` (same commands, same checksum).
//!
//! ```text
//! cargo run --release -p pgvl-mujoco --features mujoco --example bench_steps -- [EPISODES [STEPS [SUBSTEPS]]]
//! ```
//!
//! Episode `e` starts at rest at `q0[j] = 0.5 sin(0.7 e + j)` and commands
//! `target[j] = clip(q0[j] + 0.9 sin(0.05 (k + 1)(j + 1) + 0.1 e))` at control step `k` (steps of at
//! most 0.135 rad), clipped to the joint limits. The checksum sums every episode's final angles.

use std::time::Instant;

use pgvl_mujoco::{DEFAULT_SUBSTEPS, MujocoArm, REACHER_MJCF};
use pgvl_world::ArmDynamics;

/// The joint limits as the MJCF writes them (and the Python peer clips to).
#[expect(clippy::approx_constant, reason = "the MJCF's own rounding of pi, shared with the Python peer")]
const LIMITS: [f64; 3] = [3.14159265, 2.5, 2.5];

#[repr(C)]
struct Timespec {
    sec: i64,
    nsec: i64,
}

unsafe extern "C" {
    fn clock_gettime(clock: i32, out: *mut Timespec) -> i32;
}

/// CPU seconds used by this process (Linux `CLOCK_PROCESS_CPUTIME_ID`).
fn cpu_seconds() -> f64 {
    let mut t = Timespec { sec: 0, nsec: 0 };
    // SAFETY: `t` is a valid `struct timespec` on x86-64 Linux; clock 2 is the process CPU clock.
    let rc = unsafe { clock_gettime(2, &mut t) };
    if rc == 0 { t.sec as f64 + t.nsec as f64 * 1e-9 } else { f64::NAN }
}

fn arg(args: &[String], i: usize, default: usize) -> usize {
    args.get(i)
        .map(|a| a.parse().unwrap_or_else(|_| panic!("argument {i}: not a count: {a}")))
        .unwrap_or(default)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (episodes, steps, substeps) =
        (arg(&args, 0, 1000), arg(&args, 1, 50), arg(&args, 2, DEFAULT_SUBSTEPS));
    let mut arm = MujocoArm::from_xml(REACHER_MJCF, substeps).expect("the reacher's MJCF loads");

    let (wall, cpu) = (Instant::now(), cpu_seconds());
    let mut checksum = 0.0;
    let (mut q0, mut target, mut q) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    for e in 0..episodes {
        let e = e as f64;
        for (j, v) in q0.iter_mut().enumerate() {
            *v = 0.5 * (0.7 * e + j as f64).sin();
        }
        arm.reset(&q0).expect("three angles");
        for k in 0..steps {
            for (j, t) in target.iter_mut().enumerate() {
                let jf = j as f64;
                let v = q0[j] + 0.9 * (0.05 * (k as f64 + 1.0) * (jf + 1.0) + 0.1 * e).sin();
                *t = v.clamp(-LIMITS[j], LIMITS[j]);
            }
            arm.step(&target, &mut q).expect("three angles");
        }
        checksum += q.iter().sum::<f64>();
    }
    let (wall, cpu) = (wall.elapsed().as_secs_f64(), cpu_seconds() - cpu);
    let control = (episodes * steps) as f64;
    let physics = control * substeps as f64;
    println!(
        "rust episodes={episodes} control_steps={control} physics_steps={physics} wall_s={wall:.3} \
         cpu_s={cpu:.3} physics_steps_per_s={:.0} control_steps_per_s={:.0} checksum={checksum}",
        physics / cpu,
        control / cpu
    );
}
