//! A world defined outside pgvl's crates (`line.rs`, registered with one line) goes through
//! `generate`, `train`, `eval` and `reproduce`: through the public API, and through the command
//! line of the example's own binary, `pgvl-line`, whose world list names it.

use std::path::{Path, PathBuf};
use std::process::Command;

use pgvl_eval::{RolloutConfig, RolloutKind};
use pgvl_examples::line::{LineData, register};
use pgvl_experiment::reproduce::{ReproduceConfig, Scale};
use pgvl_experiment::{Envelope, WorldEntry};
use pgvl_learn::{Checkpoint, EpisodeSet, PolicyTrainConfig, StageDir, train_policy};

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pgvl-line-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn success(methods: &[pgvl_eval::MethodSummary], name: &str) -> f64 {
    methods
        .iter()
        .find(|m| m.name == name && m.rollout == RolloutKind::Exact)
        .unwrap_or_else(|| panic!("no {name} row"))
        .success_rate
}

#[test]
fn a_registered_world_goes_through_the_public_api() {
    register().unwrap();
    let info = pgvl_experiment::plugin("line").unwrap().info();
    assert_eq!((info.env_id.as_str(), info.episode_steps), ("pgvl/Line-v0", 64));

    // generate, train, eval: the calls the command line makes.
    let dir = temp("api");
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = LineData::default();
    cfg.splits_mut().plan.episodes = 600;
    cfg.splits_mut().test.episodes = 100;
    cfg.validate().unwrap();
    cfg.generate(&dir, &()).unwrap();
    let plan = EpisodeSet::load(&dir.join("plan.safetensors"), false).unwrap();
    assert!(plan.discrete_actions, "the registered world's spec reached the reader");
    let trained =
        train_policy(&plan, &PolicyTrainConfig::default(), StageDir::new(&dir.join("policy"))).unwrap();
    let test = EpisodeSet::load(&dir.join("test.safetensors"), true).unwrap();
    let report =
        pgvl_experiment::evaluate(&Checkpoint::open(&trained.dir).unwrap(), &test, &RolloutConfig::default())
            .unwrap();
    assert_eq!(report.world, "line");
    assert!(success(&report.methods, "pi_mp") >= 0.99, "{:?}", report.methods);

    // reproduce: every method of the paper on the line, and its report.
    let out = temp("reproduce");
    let cfg = ReproduceConfig::<LineData>::resolve(Scale::Quick, None, &[]).unwrap();
    let results = pgvl_experiment::reproduce::run(&cfg, Scale::Quick, &out, Some(1), &()).unwrap();
    assert_eq!(results.world, "line");
    for name in ["pi_mp", "env_decoder", "latent_y", "e2e_y", "finetune_xy", "image_bc"] {
        success(&results.methods, name);
    }
    assert!(success(&results.methods, "pi_mp") >= 0.95, "{:?}", results.methods);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.starts_with("# pgvl reproduce line") && md.contains("Beyond the paper: the `line` world"),
        "{md}"
    );
    // No paper table is held against a world the paper does not have.
    assert!(!md.contains("vs paper"), "{md}");
    for d in [dir, out] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// Runs `pgvl-line ARGS`, asserting it succeeds; returns its stdout.
fn pgvl_line(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_pgvl-line")).arg("-q").args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "pgvl-line {args:?}: {stderr}");
    String::from_utf8(out.stdout).unwrap()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn the_example_binary_lists_and_runs_its_world() {
    let worlds = pgvl_line(&["worlds"]);
    let names: Vec<&str> = worlds.lines().filter_map(|l| l.split_whitespace().next()).collect();
    assert_eq!(names, ["grid", "reacher", "grid-obstacles", "arm-obstacles", "panda", "line"], "{worlds}");
    let help = Command::new(env!("CARGO_BIN_EXE_pgvl-line")).args(["generate", "--help"]).output().unwrap();
    assert!(String::from_utf8_lossy(&help.stdout).contains("line"));

    let root = temp("cli");
    let (data, policy, results, run) =
        (root.join("data"), root.join("policy"), root.join("eval.json"), root.join("run"));
    pgvl_line(&["generate", "line", "--out", path(&data), "--set", "splits.plan.episodes=600"]);
    pgvl_line(&["train", "policy", "--data", path(&data), "--out", path(&policy)]);
    pgvl_line(&["eval", "--checkpoint", path(&policy), "--data", path(&data), "--out", path(&results)]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&results).unwrap()).unwrap();
    let methods: Vec<pgvl_eval::MethodSummary> = serde_json::from_value(report["methods"].clone()).unwrap();
    assert!(success(&methods, "pi_mp") >= 0.99, "{report}");
    let summary = pgvl_line(&["reproduce", "line", "--scale", "quick", "--out", path(&run)]);
    assert!(summary.contains("reproduce line (Quick)"), "{summary}");
    assert!(run.join("report.md").is_file() && run.join("results.csv").is_file());
    std::fs::remove_dir_all(&root).unwrap();
}
