//! The reacher on real MuJoCo (`--features mujoco`, after `cargo setup-mujoco`): the expert
//! steers the position-controlled arm to the goal, the images are the kinematic renderer's
//! pictures of the states MuJoCo reached, and the quick reproduce completes.
#![cfg(feature = "mujoco")]

mod common;

use common::{pgvl, stderr};
use pgvl_learn::EpisodeSet;
use pgvl_world::{AnyWorld, World};

#[test]
fn mujoco_datasets_track_the_planner_and_render_like_the_kinematic_arm() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    let o = pgvl(&[
        "generate",
        "reacher",
        "--sim",
        "mujoco",
        "--out",
        dir.to_str().unwrap(),
        "-q",
        "--set",
        "splits.plan.episodes=30",
        "--set",
        "splits.demo.episodes=10",
        "--set",
        "splits.auto.images=20",
        "--set",
        "splits.test.episodes=5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let demo = EpisodeSet::load(&dir.join("demo.safetensors"), true).unwrap();
    assert!(demo.world_config.contains("\"mujoco\""), "{}", demo.world_config);
    let (mut realised, mut commanded) = (0.0f64, 0.0f64);
    for w in demo.offsets.windows(2) {
        let (s, e) = (w[0], w[1]);
        for t in s..e - 1 {
            for d in 0..3 {
                let u = f64::from(demo.u[t * 3 + d]);
                assert!(u.abs() <= 0.15 + 1e-6);
                if u.abs() > 0.05 {
                    realised += f64::from(demo.x[(t + 1) * 3 + d] - demo.x[t * 3 + d]) / u;
                    commanded += 1.0;
                }
            }
        }
        // The expert's last action brings every joint within its tolerance (1e-3 rad).
        for d in 0..3 {
            let last = demo.x[(e - 1) * 3 + d] + demo.u[(e - 1) * 3 + d];
            assert!((last - demo.y[s * 3 + d]).abs() < 0.05, "episode ends near the goal");
        }
    }
    let fraction = realised / commanded;
    assert!((0.7..1.0).contains(&fraction), "MuJoCo realises most, not all, of a step: {fraction}");
    // The stored images are the analytic renderer's pictures of the states MuJoCo reached.
    let kinematic = AnyWorld::from_meta("reacher", &demo.world_config).unwrap();
    let image = demo.image.as_ref().unwrap();
    let mut w = kinematic.clone();
    let mut again = vec![0u8; 64 * 64];
    for t in (0..demo.steps()).step_by(7) {
        w.set_state(&demo.x[t * 3..t * 3 + 3], &demo.y[t * 3..t * 3 + 3]).unwrap();
        w.render(&mut again).unwrap();
        assert_eq!(&image[t * 4096..(t + 1) * 4096], &again[..], "step {t}");
    }
}

#[test]
fn quick_reproduce_on_mujoco_completes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    let o = pgvl(&[
        "reproduce",
        "reacher",
        "--sim",
        "mujoco",
        "--out",
        dir.to_str().unwrap(),
        "--scale",
        "quick",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
    let pi = r["methods"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "pi_mp" && m["rollout"] == "horizon")
        .unwrap();
    assert!(pi["success_rate"].as_f64().unwrap() >= 0.9, "π_mp steers MuJoCo's arm to the goal: {pi}");
    assert!(std::fs::read_to_string(dir.join("report.md")).unwrap().contains("\"mujoco\""));
}

#[test]
fn a_missing_or_malformed_mjcf_is_one_clear_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("d");
    let bad = tmp.path().join("bad.xml");
    std::fs::write(&bad, "<mujoco><worldbody><body></worldbody></mujoco>").unwrap();
    let missing = tmp.path().join("missing.xml");
    for (file, needle) in [(&missing, "missing.xml"), (&bad, "bad.xml")] {
        let set = format!("reacher.sim.mjcf=\"{}\"", file.display());
        let o =
            pgvl(&["generate", "reacher", "--sim", "mujoco", "--out", out.to_str().unwrap(), "--set", &set]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains("reacher.sim.mjcf") && err.contains(needle), "{err}");
        assert!(!out.exists());
    }
}
