//! `pgvl dagger`: rounds of rollouts relabelled by the planner, each round's π_mp trained on
//! more rows and scored; its config and report saved; bad settings are clear errors.

mod common;

use std::path::Path;

fn small_obstacle_grid(dir: &Path) {
    let o = common::pgvl(&[
        "generate",
        "grid-obstacles",
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "splits.plan.episodes=150",
        "--set",
        "splits.demo.episodes=5",
        "--set",
        "splits.auto.images=10",
        "--set",
        "splits.test.episodes=20",
        "-q",
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
}

const TINY: [&str; 8] = [
    "--set",
    "policy.fit.epochs=3",
    "--set",
    "policy.policy.hidden=[32]",
    "--set",
    "dagger.rounds=2",
    "--set",
    "dagger.episodes=40",
];

/// `pgvl dagger` with the tiny settings from `data` into `out`.
fn tiny_dagger(data: &Path, out: &Path) -> std::process::Output {
    let mut args = vec!["dagger", "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"];
    args.extend(TINY);
    common::pgvl(&args)
}

#[test]
fn rounds_add_relabelled_rows_and_are_each_scored() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    small_obstacle_grid(&data);
    let out = tmp.path().join("dagger");
    let o = tiny_dagger(&data, &out);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("round 2:"), "{stdout}");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dagger.json")).unwrap()).unwrap();
    let rounds = report["rounds"].as_array().unwrap();
    assert_eq!(rounds.len(), 3, "round 0 and two DAgger rounds");
    let rows = |r: usize| rounds[r]["rows"].as_u64().unwrap();
    let added = |r: usize| rounds[r]["added"].as_u64().unwrap();
    assert_eq!(added(0), 0);
    for (r, round) in rounds.iter().enumerate().skip(1) {
        // 40 rollouts of at least one step each, every visited state but the last relabelled.
        assert!(added(r) >= 40, "round {r} added {}", added(r));
        assert_eq!(rows(r), rows(r - 1) + added(r), "round {r} trains on everything so far");
        assert_eq!(round["methods"].as_array().unwrap().len(), 2, "exact and horizon rollouts");
        assert!(out.join(format!("round-{r}/weights.safetensors")).exists());
    }
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["dagger"]["episodes"], 40, "the full config is saved");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert_eq!(md.lines().filter(|l| l.starts_with("| 2 |")).count(), 2, "{md}");

    // The same config and seed give the same bytes.
    let again = tmp.path().join("again");
    assert!(tiny_dagger(&data, &again).status.success());
    let bytes = |d: &Path| std::fs::read(d.join("round-2/weights.safetensors")).unwrap();
    assert_eq!(bytes(&out), bytes(&again));
}

#[test]
fn the_defaults_are_reproduce_s_pi_mp_for_the_folder_s_world() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    small_obstacle_grid(&data);
    let (d, o) = (data.to_str().unwrap(), tmp.path().join("x"));
    let out = common::pgvl(&["dagger", "--data", d, "--out", o.to_str().unwrap(), "--print-config"]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let printed: toml::Value = toml::from_str(&String::from_utf8(out.stdout).unwrap()).unwrap();
    let policy = &printed["policy"];
    assert_eq!(policy["policy"]["hidden"].as_array().unwrap().len(), 3, "{policy}");
    assert_eq!(policy["fit"]["epochs"].as_integer(), Some(15), "{policy}");
    assert_eq!(policy["policy"]["head"].as_str(), Some("classification"));
    assert!(!o.exists(), "--print-config writes nothing");
}

#[test]
fn bad_settings_are_refused_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    small_obstacle_grid(&data);
    let out = tmp.path().join("out");
    let (d, o) = (data.to_str().unwrap(), out.to_str().unwrap());
    common::assert_bad(&["dagger", "--data", d, "--out", o, "--set", "dagger.beta=2"], &["dagger.beta = 2"]);
    common::assert_bad(
        &["dagger", "--data", d, "--out", o, "--set", "dagger.episodes=0"],
        &["dagger.episodes"],
    );
    common::assert_bad(&["dagger", "--data", d, "--out", o, "--set", "dagger.x=1"], &["dagger.x"]);
    let missing = tmp.path().join("nothing");
    common::assert_bad(&["dagger", "--data", missing.to_str().unwrap(), "--out", o], &["--data"]);
    assert!(!out.exists(), "nothing was written");
}
