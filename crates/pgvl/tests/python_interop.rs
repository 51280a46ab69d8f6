//! Python as a real client: numpy and safetensors alone read our dataset files, and an
//! independent numpy re-derivation of the images and the greedy planner's actions agrees.
//! Needs `python3` with `numpy` and `safetensors` (README, "Set-up"); `PGVL_PYTHON` picks
//! another interpreter.

mod common;

use std::path::Path;
use std::process::Command;

#[test]
fn python_reads_the_grid_datasets_and_rederives_them() {
    check_with(&["--set", "splits.plan.episodes=2000", "--seed", "11"]);
}

#[test]
fn python_checks_trajectories_with_stay_steps() {
    check_with(&["--set", "stay_steps=2", "--seed", "12"]);
}

fn check_with(args: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    common::generate_small(&out, args);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/check_grid_dataset.py");
    let python = std::env::var("PGVL_PYTHON").unwrap_or_else(|_| "python3".into());
    let o = Command::new(&python).arg(&script).arg(&out).output().unwrap_or_else(|e| {
        panic!("cannot run `{python}` ({e}): install Python 3 with `pip install numpy safetensors`")
    });
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(
        !stderr.contains("ModuleNotFoundError"),
        "the interop test needs numpy and safetensors: `pip install -r tests/python/requirements.txt`\n{stderr}"
    );
    assert!(o.status.success(), "python checks failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains(" passed, 0 failed"), "{stdout}");
}
