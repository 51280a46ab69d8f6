//! `pgvl export lerobot`, read back by pyarrow: every column, dtype, shape, episode boundary and
//! statistic against the safetensors split, and `meta/info.json` against LeRobot v3.0's schema
//! (`tests/python/check_lerobot_export.py`). Needs `python3` with `numpy`, `safetensors` and
//! `pyarrow` (`pip install -r tests/python/requirements.txt`); `PGVL_PYTHON` picks another.

mod common;

use std::path::Path;
use std::process::Command;

use common::{pgvl, stderr};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn export_and_check(world: &str, split: &str, extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let mut args = vec!["generate", world, "--out", s(&data)];
    args.extend_from_slice(&common::SMALL);
    args.extend_from_slice(extra);
    let o = pgvl(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = tmp.path().join("lerobot");
    let o =
        pgvl(&["export", "lerobot", "--data", s(&data), "--split", split, "--out", s(&out), "--fps", "20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/check_lerobot_export.py");
    let python = std::env::var("PGVL_PYTHON").unwrap_or_else(|_| "python3".into());
    let source = data.join(format!("{split}.safetensors"));
    let o = Command::new(&python).arg(&script).arg(&out).arg(&source).output().unwrap_or_else(|e| {
        panic!("cannot run `{python}` ({e}): install Python 3 with `pip install -r tests/python/requirements.txt`")
    });
    let (stdout, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(!err.contains("ModuleNotFoundError"), "needs numpy, safetensors and pyarrow: {err}");
    assert!(o.status.success() && stdout.contains(" passed, 0 failed"), "{world} {split}:\n{stdout}\n{err}");
}

#[test]
fn the_grid_demo_split_with_images_reads_back_in_pyarrow() {
    export_and_check("grid", "demo", &["--set", "stay_steps=1"]);
}

#[test]
fn the_arm_among_obstacles_plan_split_reads_back_in_pyarrow() {
    export_and_check("arm-obstacles", "plan", &[]);
}

#[test]
fn bad_export_inputs_exit_2_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let none = tmp.path().join("none");
    let data = tmp.path().join("data");
    common::generate_small(&data, &[]);
    let shard = tmp.path().join("shard");
    common::generate_small(&shard, &["--shard", "0/2"]);
    let cases: [(&[&str], &str); 5] = [
        (&["export", "robomimic", "--data", s(&data), "--out", s(&out)], "robomimic"),
        (&["export", "lerobot", "--data", s(&data), "--split", "auto", "--out", s(&out)], "--split"),
        (&["export", "lerobot", "--data", s(&data), "--fps", "0", "--out", s(&out)], "--fps"),
        (&["export", "lerobot", "--data", s(&none), "--out", s(&out)], "--data"),
        (&["export", "lerobot", "--data", s(&shard), "--out", s(&out)], "pgvl merge"),
    ];
    for (args, needle) in cases {
        let o = pgvl(args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?} should mention {needle}: {err}");
        assert!(!out.exists());
    }
    let o = pgvl(&["export", "lerobot", "--data", s(&data), "--out", s(&data)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}
