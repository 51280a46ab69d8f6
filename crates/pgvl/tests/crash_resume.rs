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

#[test]
fn kill_at_random_moments_then_resume_gives_the_uninterrupted_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let reference = tmp.path().join("reference");
    let t0 = Instant::now();
    let o = train(&data, &reference, false).stderr(Stdio::piped()).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let span = t0.elapsed().as_secs_f64();
    let want = stable(&reference);
    let names: Vec<String> = files(&reference).into_iter().map(|(n, _)| n).collect();

    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut interrupted = 0;
    for trial in 0..KILLS {
        let out = tmp.path().join(format!("run{trial}"));
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let at = Duration::from_secs_f64(span * 1.1 * (seed >> 11) as f64 / (1u64 << 53) as f64);
        let mut child = train(&data, &out, false).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(at);
        let finished = child.try_wait().unwrap().is_some();
        child.kill().ok();
        child.wait().unwrap();
        if !finished {
            interrupted += 1;
        }
        if !out.exists() {
            let o = train(&data, &out, true).stderr(Stdio::piped()).output().unwrap();
            assert!(o.status.success(), "trial {trial} (killed after {at:?}): resume failed: {}", stderr(&o));
        }
        let got: Vec<String> = files(&out).into_iter().map(|(n, _)| n).collect();
        assert_eq!(got, names, "trial {trial} (killed after {at:?}): the checkpoint's files");
        assert!(
            stable(&out) == want,
            "trial {trial} (killed after {at:?}): bytes differ from the uninterrupted run"
        );
        let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&format!(".run{trial}.")))
            .collect();
        assert!(leftovers.is_empty(), "trial {trial}: left behind {leftovers:?}");
        std::fs::remove_dir_all(&out).unwrap();
    }
    assert!(interrupted >= KILLS / 2, "only {interrupted} of {KILLS} kills landed before the run ended");
}
