//! `pgvl reproduce --demos`: the demonstration-count study, with π_mp and the autoencoder trained
//! once per seed and every method's curve over the counts.

mod common;

use std::path::Path;

use common::{TINY, assert_bad_at, pgvl, reproduce_tiny as reproduce, stderr};

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_study_trains_every_method_at_every_count_and_plots_each_curve() {
    let tmp = tempfile::tempdir().unwrap();
    let (study, single) = (tmp.path().join("study"), tmp.path().join("single"));
    reproduce(&study, &["--demos", "40,10,20", "--seeds", "2"]);
    reproduce(&single, &[]);

    let r = json(&study.join("results.json"));
    assert_eq!(r["counts"], serde_json::json!([10, 20, 40]), "sorted");
    assert_eq!(r["seeds"], 2);
    let points = r["points"].as_array().unwrap();
    let methods = ["finetune_y", "e2e_y", "latent_y", "env_decoder", "image_bc"];
    for metric in ["success_pct", "goal_deviation_avg", "collision_pct", "accuracy_pct"] {
        for rollout in ["exact", "horizon"] {
            for m in methods {
                for n in [10, 20, 40] {
                    let p = points
                        .iter()
                        .find(|p| {
                            p["name"] == m
                                && p["demos"] == n
                                && p["metric"] == metric
                                && p["rollout"] == rollout
                        })
                        .unwrap_or_else(|| panic!("no {m} at {n} for {metric} {rollout}"));
                    let v: Vec<f64> =
                        p["values"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
                    assert_eq!(v.len(), 2);
                    assert!((p["mean"].as_f64().unwrap() - (v[0] + v[1]) / 2.0).abs() < 1e-9, "{p}");
                    assert!(p["low"].as_f64().unwrap() <= p["high"].as_f64().unwrap(), "{p}");
                }
            }
            assert!(
                points.iter().any(|p| p["name"] == "pi_mp" && p["demos"].is_null() && p["metric"] == metric),
                "π_mp is the reference"
            );
        }
    }
    assert_eq!(points.len(), (5 * 3 + 1) * 2 * 5, "methods × counts + π_mp, two rollouts, five metrics");
    assert_eq!(std::fs::read_to_string(study.join("results.csv")).unwrap().lines().count(), points.len() + 1);

    // Both figures, a band and a mean line per method, π_mp dashed.
    for stem in ["demos_success", "demos_goal_deviation"] {
        let svg = std::fs::read_to_string(study.join(format!("{stem}.svg"))).unwrap();
        assert_eq!(svg.matches("<polygon").count(), 5, "{stem}: a band per method");
        assert_eq!(svg.matches("<polyline").count(), 5, "{stem}: a line per method");
        assert!(svg.contains("pi_mp (true y)") && svg.contains("stroke-dasharray"), "{stem}");
        assert!(std::fs::read(study.join(format!("{stem}.png"))).unwrap().starts_with(b"\x89PNG"));
    }
    let report = std::fs::read_to_string(study.join("report.md")).unwrap();
    assert!(report.contains("| finetune_y |") && report.contains("PGVL against BC"), "{report}");

    for k in 0..2 {
        let seed = study.join(format!("seed-{k}"));
        let run = &r["runs"][k];
        let trained = |name: &str| {
            run["stages"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|s| s["name"].as_str().unwrap().starts_with(name))
                .count()
        };
        assert_eq!((trained("train pi_mp"), trained("train autoencoder")), (1, 1), "once per seed");
        assert_eq!(trained("train finetune_y on"), 3, "once per count");
        // The count's demonstrations and its scaled epochs are in the checkpoint's config.
        let cfg = json(&seed.join("demos-10/checkpoints/e2e_y/config.json"));
        let train = &cfg["train"];
        assert_eq!(train["demo_episodes"], 10, "{cfg}");
        assert_eq!(train["e2e"]["epochs"], 4, "1 epoch on 40 trajectories = 4 on 10: {cfg}");
        let bc = json(&seed.join("demos-20/checkpoints/image_bc/config.json"));
        assert_eq!(bc["train"]["fit"]["epochs"], 2, "{bc}");
    }
    // The whole split with the configured epochs is the plain experiment's stage.
    let weights = |p: &Path| std::fs::read(p.join("weights.safetensors")).unwrap();
    for m in methods {
        assert_eq!(
            weights(&study.join("seed-0/demos-40/checkpoints").join(m)),
            weights(&single.join("checkpoints").join(m)),
            "{m} on the whole split"
        );
    }
    assert_ne!(
        weights(&study.join("seed-0/demos-10/checkpoints/e2e_y")),
        weights(&study.join("seed-0/demos-40/checkpoints/e2e_y"))
    );

    // Another kind of run into either folder is refused before anything is touched.
    let before = std::fs::read(study.join("results.json")).unwrap();
    for (dir, extra, holds) in [
        (&study, vec!["--seeds", "2"], "a --demos study"),
        (&study, vec![], "a --demos study"),
        (&single, vec!["--demos", "10,20"], "a single-seed run"),
    ] {
        let mut args = vec!["reproduce", "grid", "--scale", "quick", "--out", dir.to_str().unwrap()];
        args.extend_from_slice(&TINY);
        args.extend_from_slice(&extra);
        common::assert_bad(&args, &["--out", holds, "a folder of its own"]);
    }
    assert_eq!(std::fs::read(study.join("results.json")).unwrap(), before);

    // A rerun reuses every stage.
    reproduce(&study, &["--demos", "10,20,40", "--seeds", "2"]);
    let r2 = json(&study.join("results.json"));
    assert!(r2["runs"][1]["stages"].as_array().unwrap().iter().all(|s| s["reused"] == true));
    assert_eq!(r2["points"], r["points"]);
}

#[test]
fn bad_counts_exit_2_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    for n in ["1", "x", "10,,20"] {
        let r = pgvl(&["reproduce", "grid", "--out", o, "--demos", n]);
        assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
        assert!(stderr(&r).contains("--demos"), "{}", stderr(&r));
        assert!(!out.exists());
    }
    assert_bad_at(
        &["reproduce", "grid", "--scale", "quick", "--out", o, "--demos", "30,5000"],
        &["--demos", "5000", "data.splits.demo.episodes", "1000"],
        Some(&out),
    );
    assert_bad_at(
        &[
            "reproduce",
            "grid",
            "--scale",
            "quick",
            "--out",
            o,
            "--demos",
            "30",
            "--set",
            "baseline.demo_episodes=5",
        ],
        &["baseline.demo_episodes", "--demos"],
        Some(&out),
    );
}
