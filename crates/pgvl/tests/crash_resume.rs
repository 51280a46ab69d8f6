//! Crash consistency of training: a run killed with SIGKILL at any moment and continued with
//! `--resume` ends with the same checkpoint, byte for byte, as a run never interrupted, and no
//! scratch file of the killed run reaches it.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{files, generate_small, stderr};

const KILLS: usize = 50;

fn train(data: &Path, out: &Path, resume: bool) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pgvl"));
    c.args(["-q", "--threads", "1", "train", "policy", "--data"]).arg(data).arg("--out").arg(out).args([
        "--set",
        "fit.epochs=40",
        "--set",
        "fit.batch_size=64",
    ]);
    finish(c, resume)
}

/// `train visuomotor --variant finetune/y`: two stages (latent, then end to end) in one folder.
fn finetune(data: &Path, init: [&Path; 2], out: &Path, resume: bool) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pgvl"));
    c.args(["-q", "--threads", "1", "train", "visuomotor", "--variant", "finetune/y", "--data"])
        .arg(data)
        .arg("--init")
        .arg(init[0])
        .arg("--init")
        .arg(init[1])
        .arg("--out")
        .arg(out)
        .args(["--set", "latent.epochs=6", "--set", "e2e.epochs=6", "--set", "latent.batch_size=32"])
        .args(["--set", "e2e.batch_size=32"]);
    finish(c, resume)
}

fn finish(mut c: Command, resume: bool) -> Command {
    if resume {
        c.arg("--resume");
    }
    c.stdout(Stdio::null());
    c
}

/// The checkpoint's files that must not depend on interruptions (the timings in
/// `metrics.jsonl` and `state-*.json` do).
fn stable(dir: &Path) -> Vec<(String, Vec<u8>)> {
    files(dir).into_iter().filter(|(n, _)| !n.starts_with("state-") && n != "metrics.jsonl").collect()
}

/// Runs `make(out, resume)` uninterrupted, then `kills` times killed at a random moment of its
/// span and resumed, asserting each final checkpoint equals the uninterrupted one. The span is
/// the shorter of two uninterrupted runs, so that a moment of load on the machine while one of
/// them runs does not put the kills past the end of the others.
fn kill_and_resume(tmp: &Path, kills: usize, make: &dyn Fn(&Path, bool) -> Command) {
    let reference = tmp.join("reference");
    let mut span = f64::INFINITY;
    for _ in 0..2 {
        let _ = std::fs::remove_dir_all(&reference);
        let t0 = Instant::now();
        let o = make(&reference, false).stderr(Stdio::piped()).output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        span = span.min(t0.elapsed().as_secs_f64());
    }
    let want = stable(&reference);
    let names: Vec<String> = files(&reference).into_iter().map(|(n, _)| n).collect();

    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut interrupted = 0;
    for trial in 0..kills {
        let out = tmp.join(format!("run{trial}"));
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let at = Duration::from_secs_f64(span * 1.1 * (seed >> 11) as f64 / (1u64 << 53) as f64);
        let mut child = make(&out, false).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(at);
        let finished = child.try_wait().unwrap().is_some();
        child.kill().ok();
        child.wait().unwrap();
        if !finished {
            interrupted += 1;
        }
        if !out.exists() {
            let o = make(&out, true).stderr(Stdio::piped()).output().unwrap();
            assert!(o.status.success(), "trial {trial} (killed after {at:?}): resume failed: {}", stderr(&o));
        }
        let got: Vec<String> = files(&out).into_iter().map(|(n, _)| n).collect();
        assert_eq!(got, names, "trial {trial} (killed after {at:?}): the checkpoint's files");
        assert!(
            stable(&out) == want,
            "trial {trial} (killed after {at:?}): bytes differ from the uninterrupted run"
        );
        let leftovers: Vec<_> = std::fs::read_dir(tmp)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&format!(".run{trial}.")))
            .collect();
        assert!(leftovers.is_empty(), "trial {trial}: left behind {leftovers:?}");
        std::fs::remove_dir_all(&out).unwrap();
    }
    assert!(interrupted >= kills / 2, "only {interrupted} of {kills} kills landed before the run ended");
}

#[test]
fn kill_at_random_moments_then_resume_gives_the_uninterrupted_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    kill_and_resume(tmp.path(), KILLS, &|out, resume| train(&data, out, resume));
}

/// The same for a folder of two stages, where resuming the first must not lose the second's
/// committed epoch.
#[test]
fn kills_in_a_two_stage_finetune_resume_to_the_same_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let (policy, ae) = (tmp.path().join("policy"), tmp.path().join("ae"));
    let bin = env!("CARGO_BIN_EXE_pgvl");
    for (stage, out, set) in [("policy", &policy, "fit.epochs=3"), ("autoencoder", &ae, "fit.epochs=1")] {
        let o = Command::new(bin)
            .args(["-q", "train", stage, "--data"])
            .arg(&data)
            .arg("--out")
            .arg(out)
            .args(["--set", set])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let runs = tmp.path().join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    kill_and_resume(&runs, 15, &|out, resume| finetune(&data, [&policy, &ae], out, resume));
}
