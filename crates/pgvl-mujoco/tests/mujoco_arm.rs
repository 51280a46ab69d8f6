//! The MuJoCo reacher against its contract: it tracks commanded targets, is deterministic (also
//! across clones and threads), agrees with the renderer's analytic geometry, respects the joint
//! limits, and reports bad models clearly.
#![cfg(feature = "mujoco")]

use std::f64::consts::FRAC_PI_2;
use std::path::Path;

use pgvl_mujoco::{DEFAULT_SUBSTEPS, MujocoArm, MujocoError, REACHER_JOINTS, REACHER_MJCF};
use pgvl_world::{ArmDynamics, ReacherConfig, WorldError};

fn reacher() -> MujocoArm {
    MujocoArm::from_xml(REACHER_MJCF, DEFAULT_SUBSTEPS).expect("the reacher's MJCF loads")
}

/// Steps towards `goal` along a straight line in steps of at most `max_step` rad per joint, then
/// holds `goal` for `hold` more control steps; returns every configuration reached.
fn straight_line(
    arm: &mut dyn ArmDynamics,
    from: [f64; 3],
    goal: [f64; 3],
    max_step: f64,
    hold: usize,
) -> Vec<[f64; 3]> {
    let span = from.iter().zip(&goal).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
    let n = (span / max_step).ceil().max(1.0) as usize;
    arm.reset(&from).unwrap();
    let mut reached = Vec::new();
    let mut q = [0.0; 3];
    for k in 1..=n + hold {
        let s = k.min(n) as f64 / n as f64;
        let target: [f64; 3] = std::array::from_fn(|j| from[j] + (goal[j] - from[j]) * s);
        arm.step(&target, &mut q).unwrap();
        reached.push(q);
    }
    reached
}

#[test]
fn the_reacher_loads_with_the_worlds_joints_and_limits() {
    let arm = reacher();
    assert_eq!(arm.name(), "mujoco");
    assert_eq!(arm.joints(), REACHER_JOINTS);
    assert_eq!(arm.substeps(), DEFAULT_SUBSTEPS);
    assert_eq!(arm.timestep(), 0.01);
    let planar = ReacherConfig::default().arm;
    for (mj, [lo, hi]) in arm.joint_limits().iter().zip(&planar.joint_limits) {
        assert!((mj[0] - lo).abs() < 1e-6 && (mj[1] - hi).abs() < 1e-6, "{mj:?} vs [{lo}, {hi}]");
    }
}

#[test]
fn a_straight_line_of_targets_is_tracked_to_the_goal() {
    let mut arm = reacher();
    let cases = [
        ([0.0, 0.0, 0.0], [1.2, -0.8, 0.5]),
        ([-2.5, 1.5, -2.0], [2.4, -1.9, 2.2]),
        ([0.3, 2.2, -2.2], [-0.3, -2.2, 2.2]),
    ];
    for (from, goal) in cases {
        let reached = straight_line(&mut arm, from, goal, 0.15, 3);
        let end = reached.last().unwrap();
        let err = end.iter().zip(&goal).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        println!("{from:?} -> {goal:?}: {} control steps, final error {err:.2e} rad", reached.len());
        assert!(err < 0.02, "ended at {end:?}, goal {goal:?}");
    }
}

#[test]
fn one_control_step_realises_most_of_a_015_rad_step() {
    let mut arm = reacher();
    let mut q = [0.0; 3];
    let mut fractions = Vec::new();
    for start in [[0.0, 0.0, 0.0], [0.5, 1.0, -1.2], [-2.0, -1.5, 0.7]] {
        for j in 0..3 {
            for sign in [1.0, -1.0] {
                arm.reset(&start).unwrap();
                let mut target = start;
                target[j] += sign * 0.15;
                arm.step(&target, &mut q).unwrap();
                let first = (q[j] - start[j]) / (sign * 0.15);
                let mut peak = first;
                for _ in 0..5 {
                    arm.step(&target, &mut q).unwrap();
                    peak = peak.max((q[j] - start[j]) / (sign * 0.15));
                }
                let others = (0..3).filter(|&i| i != j).map(|i| (q[i] - start[i]).abs()).fold(0.0, f64::max);
                println!(
                    "start {start:?} joint {j} {sign:+}: realised {first:.3} after one step, peak {peak:.3}, \
                     others moved {others:.1e}"
                );
                assert!((0.5..1.05).contains(&first), "realised fraction {first}");
                assert!(peak < 1.05, "overshoot: peak fraction {peak}");
                fractions.push(first);
            }
        }
    }
    let (lo, hi) = fractions.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &f| (lo.min(f), hi.max(f)));
    let mean = fractions.iter().sum::<f64>() / fractions.len() as f64;
    println!("realised fraction of a 0.15 rad step after one control step: {lo:.3}..{hi:.3}, mean {mean:.3}");
}

#[test]
fn identical_commands_give_bit_identical_trajectories_and_clones_continue_identically() {
    let (mut a, mut b) = (reacher(), reacher());
    let from = [0.2, -0.4, 1.0];
    let goal = [-1.5, 1.9, -0.6];
    let ta = straight_line(&mut a, from, goal, 0.12, 2);
    let tb = straight_line(&mut b, from, goal, 0.12, 2);
    let bits = |t: &[[f64; 3]]| t.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&ta), bits(&tb));

    // Mid-motion (non-zero velocities), a clone and its original continue identically, also on
    // another thread.
    let mut q = [0.0; 3];
    a.reset(&from).unwrap();
    for k in 0..4 {
        a.step(&[from[0] + 0.1 * k as f64, from[1], from[2] - 0.1 * k as f64], &mut q).unwrap();
    }
    assert!(a.qvel().iter().any(|v| v.abs() > 1e-3), "moving: {:?}", a.qvel());
    let clone = a.clone_box();
    let run = |mut arm: Box<dyn ArmDynamics>| {
        let mut q = [0.0; 3];
        (0..10)
            .map(|k| {
                arm.step(&[0.5 - 0.05 * k as f64, 0.1, 0.3], &mut q).unwrap();
                q.map(f64::to_bits)
            })
            .collect::<Vec<_>>()
    };
    let on_thread = std::thread::spawn(move || run(clone)).join().unwrap();
    assert_eq!(on_thread, run(Box::new(a)));
}

#[test]
fn body_and_fingertip_positions_match_the_renderers_forward_kinematics() {
    let mut arm = reacher();
    let planar = ReacherConfig::default().arm;
    let mut joints = Vec::new();
    for q in [[0.0, 0.0, 0.0], [0.7, -1.1, 2.0], [-2.4, 2.4, -2.4], [FRAC_PI_2, 0.3, -0.9]] {
        arm.reset(&q).unwrap();
        planar.joints_into(&q, &mut joints);
        let mujoco = [
            arm.body_position("link0").unwrap(),
            arm.body_position("link1").unwrap(),
            arm.body_position("link2").unwrap(),
            arm.site_position("fingertip").unwrap(),
        ];
        for (mj, analytic) in mujoco.iter().zip(&joints) {
            let err = (mj[0] - analytic[0]).abs().max((mj[1] - analytic[1]).abs()).max(mj[2].abs());
            assert!(err < 1e-6, "q {q:?}: MuJoCo {mj:?} vs analytic {analytic:?}");
        }
    }
    assert_eq!(arm.site_position("no such site"), None);
}

#[test]
fn the_joint_limits_hold_against_targets_beyond_them() {
    let mut arm = reacher();
    let mut q = [0.0; 3];
    arm.reset(&[2.3, 2.3, -2.3]).unwrap();
    for _ in 0..20 {
        arm.step(&[4.0, 3.5, -3.5], &mut q).unwrap();
    }
    println!("pushed beyond the limits: {q:?}");
    assert!((q[0] - 2.5).abs() < 0.01 && q[0] <= 2.51, "{q:?}");
    assert!((q[1] - 2.5).abs() < 0.01 && q[1] <= 2.51, "{q:?}");
    assert!((q[2] + 2.5).abs() < 0.01 && q[2] >= -2.51, "{q:?}");
}

#[test]
fn wrong_lengths_and_non_finite_angles_are_world_errors() {
    let mut arm = reacher();
    let mut q = [0.0; 3];
    assert!(matches!(arm.reset(&[0.0; 2]), Err(WorldError::Shape { what: "q", expected: 3, got: 2 })));
    assert!(matches!(arm.step(&[0.0; 4], &mut q), Err(WorldError::Shape { what: "target", .. })));
    assert!(matches!(arm.step(&[0.0; 3], &mut [0.0; 1]), Err(WorldError::Shape { what: "q", .. })));
    assert!(matches!(arm.step(&[0.0, f64::NAN, 0.0], &mut q), Err(WorldError::OutOfRange { index: 1, .. })));
}

#[test]
fn bad_models_are_reported_with_their_cause() {
    let malformed = MujocoArm::from_xml("<mujoco><worldbody><body></worldbody></mujoco>", 5).unwrap_err();
    let message = malformed.to_string();
    println!("malformed: {message}");
    assert!(matches!(malformed, MujocoError::Load { .. }), "{malformed:?}");
    assert!(message.contains("<MJCF string>") && message.to_lowercase().contains("xml"), "{message}");

    // A compile error (past parsing): MuJoCo's whole message, with the element's line.
    let unknown = REACHER_MJCF.replace(r#"joint="joint2" ctrlrange"#, r#"joint="elbow9" ctrlrange"#);
    let compile = MujocoArm::from_xml(&unknown, 5).unwrap_err().to_string();
    println!("unknown joint: {compile}");
    assert!(compile.contains("elbow9") && compile.contains("line"), "{compile}");

    let path = Path::new("/nonexistent/pgvl/reacher.xml");
    let missing = MujocoArm::from_file(path, 5).unwrap_err();
    println!("missing: {missing}");
    assert!(matches!(missing, MujocoError::ReadFile { .. }), "{missing:?}");
    assert!(missing.to_string().contains("/nonexistent/pgvl/reacher.xml"));

    // The reacher without its last link: two joints.
    let start = REACHER_MJCF.find(r#"<body name="link2""#).unwrap();
    let end = REACHER_MJCF[start..].find("</body>").unwrap() + start + "</body>".len();
    let actuator = REACHER_MJCF.find(r#"<position name="joint2""#).unwrap();
    let actuator_end = REACHER_MJCF[actuator..].find("/>").unwrap() + actuator + 2;
    let two = format!(
        "{}{}{}",
        &REACHER_MJCF[..start],
        &REACHER_MJCF[end..actuator],
        &REACHER_MJCF[actuator_end..]
    );
    let two_joints = MujocoArm::from_xml(&two, 5).unwrap_err();
    println!("two joints: {two_joints}");
    assert!(matches!(two_joints, MujocoError::JointCount { expected: 3, found: 2, .. }), "{two_joints:?}");

    // Three joints, one actuator short.
    let no_actuator = format!("{}{}", &REACHER_MJCF[..actuator], &REACHER_MJCF[actuator_end..]);
    let short = MujocoArm::from_xml(&no_actuator, 5).unwrap_err();
    assert!(matches!(short, MujocoError::ActuatorCount { expected: 3, found: 2, .. }), "{short:?}");

    let zero = MujocoArm::from_xml(REACHER_MJCF, 0).unwrap_err();
    assert!(matches!(zero, MujocoError::Substeps { got: 0 }), "{zero:?}");
}

#[test]
fn the_shipped_file_loads_from_disk_like_the_string() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/reacher3.xml");
    let mut from_file = MujocoArm::from_file(&path, 5).unwrap();
    let mut from_str = reacher();
    let (mut qa, mut qb) = ([0.0; 3], [0.0; 3]);
    from_file.step(&[0.1, 0.1, 0.1], &mut qa).unwrap();
    from_str.step(&[0.1, 0.1, 0.1], &mut qb).unwrap();
    assert_eq!(qa, qb);
    let boxed = pgvl_mujoco::reacher(5).unwrap();
    assert_eq!(boxed.name(), "mujoco");
}
