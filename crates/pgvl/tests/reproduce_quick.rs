//! `pgvl reproduce grid --scale quick`: the whole pipeline, small, end to end; rerunning reuses
//! finished stages and a changed config redoes exactly what depends on it.

mod common;

use common::{pgvl, stderr};

fn results(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap()
}

#[test]
fn quick_reproduce_runs_every_method_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    let d = dir.to_str().unwrap();
    let o = pgvl(&["reproduce", "grid", "--out", d, "--scale", "quick", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "results.json",
        "results.csv",
        "report.md",
        "config.json",
        "goal_deviation.svg",
        "loss_curves.svg",
        "rollout_best.gif",
        "rollout_worst.gif",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let r = results(&dir);
    let names: Vec<&str> = r["methods"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["rollout"] == "exact")
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "pi_mp",
            "env_decoder",
            "latent_y",
            "e2e_y",
            "finetune_y",
            "latent_xy",
            "e2e_xy",
            "finetune_xy",
            "image_bc"
        ]
    );
    let pi = r["methods"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "pi_mp" && m["rollout"] == "exact")
        .unwrap();
    let success = pi["success_rate"].as_f64().unwrap();
    assert!(success >= 0.95, "π_mp on ground-truth y must reach the goal at quick scale: {success}");
    if cfg!(target_os = "linux") {
        // The process's high-water mark: at least the datasets it held, and said in the report.
        let peak = r["peak_memory_bytes"].as_u64().unwrap();
        assert!(peak > 1_000_000, "peak memory {peak} bytes");
        let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(report.contains(" MB of memory"), "{report}");
    }
    for name in names {
        assert!(dir.join("checkpoints").join(name).join("weights.safetensors").exists(), "{name}");
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        report.contains("| finetune_y |") && report.contains("99.18"),
        "the report puts the paper's figures beside ours"
    );

    // A rerun reuses everything.
    let o = pgvl(&["reproduce", "grid", "--out", d, "--scale", "quick", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stages = results(&dir)["stages"].as_array().unwrap().clone();
    assert!(stages.iter().all(|s| s["reused"] == true), "{stages:?}");

    // A changed E2E setting redoes the variants and their evaluations, nothing else.
    let o = pgvl(&[
        "reproduce",
        "grid",
        "--out",
        d,
        "--scale",
        "quick",
        "-q",
        "--set",
        "visuomotor.e2e.lr=0.0005",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let redone: Vec<String> = results(&dir)["stages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["reused"] == false)
        .map(|s| s["name"].as_str().unwrap().to_string())
        .collect();
    let mut expected: Vec<String> = Vec::new();
    for v in ["latent_y", "e2e_y", "finetune_y", "latent_xy", "e2e_xy", "finetune_xy"] {
        expected.push(format!("train {v}"));
    }
    for v in ["latent_y", "e2e_y", "finetune_y", "latent_xy", "e2e_xy", "finetune_xy"] {
        expected.push(format!("eval {v}"));
    }
    assert_eq!(redone, expected);
}

/// Stages run side by side (`--jobs 2`) compute the same weights and results as one at a time,
/// and one thread the same as two.
#[test]
fn parallel_stages_give_the_bytes_of_serial_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let tiny = [
        "--set",
        "data.splits.plan.episodes=200",
        "--set",
        "data.splits.demo.episodes=30",
        "--set",
        "data.splits.auto.images=200",
        "--set",
        "data.splits.test.episodes=10",
        "--set",
        "policy.fit.epochs=2",
        "--set",
        "autoencoder.fit.epochs=1",
        "--set",
        "visuomotor.latent.epochs=1",
        "--set",
        "baseline.fit.epochs=1",
    ];
    let mut weights = Vec::new();
    for (threads, jobs) in [("2", "1"), ("2", "2"), ("1", "1")] {
        let dir = tmp.path().join(format!("t{threads}-jobs{jobs}"));
        let mut args = vec!["--threads", threads, "reproduce", "grid", "--out", dir.to_str().unwrap()];
        args.extend(["--scale", "quick", "-q", "--jobs", jobs]);
        args.extend(tiny);
        let o = pgvl(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let mut w = Vec::new();
        for name in ["pi_mp", "autoencoder", "env_decoder", "finetune_y", "e2e_xy", "image_bc"] {
            w.push(std::fs::read(dir.join("checkpoints").join(name).join("weights.safetensors")).unwrap());
        }
        w.push(std::fs::read(dir.join("results.csv")).unwrap());
        weights.push(w);
    }
    assert!(weights[0] == weights[1], "--jobs 1 and --jobs 2 differ");
    assert!(weights[0] == weights[2], "--threads 1 and --threads 2 differ");
}

/// `--print-config` shows the resolved config of the chosen scale, overrides applied, and runs nothing.
#[test]
fn print_config_shows_the_scale_and_runs_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    let d = dir.to_str().unwrap();
    let o = pgvl(&[
        "reproduce",
        "grid",
        "--out",
        d,
        "--scale",
        "quick",
        "--print-config",
        "--set",
        "eval.batch=7",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let cfg: toml::Value = toml::from_str(&text).unwrap();
    assert_eq!(cfg["data"]["splits"]["demo"]["episodes"].as_integer(), Some(1000), "{text}");
    assert_eq!(cfg["data"]["stay_steps"].as_integer(), Some(1), "{text}");
    assert_eq!(cfg["eval"]["batch"].as_integer(), Some(7), "{text}");
    assert!(!dir.exists(), "nothing is written");
}
