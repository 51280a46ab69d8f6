//! `pgvl eval`: rollouts of a trained policy, scored with the paper's metrics; and `pgvl bench
//! train`, which times the training of the networks those policies are made of.

mod common;

use common::{pgvl, stderr};

#[test]
fn eval_scores_a_trained_policy_on_both_rollout_lengths() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    common::generate_small(
        &data,
        &["--set", "splits.plan.episodes=2000", "--set", "splits.test.episodes=50"],
    );
    let (d, ckpt) = (data.to_str().unwrap(), tmp.path().join("policy"));
    let o = pgvl(&[
        "train",
        "policy",
        "--data",
        d,
        "--out",
        ckpt.to_str().unwrap(),
        "--set",
        "fit.epochs=15",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = tmp.path().join("results.json");
    let o =
        pgvl(&["eval", "--checkpoint", ckpt.to_str().unwrap(), "--data", d, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let methods = r["methods"].as_array().unwrap();
    assert_eq!(methods.len(), 2);
    assert_eq!((methods[0]["name"].as_str(), methods[0]["rollout"].as_str()), (Some("pi_mp"), Some("exact")));
    assert_eq!(methods[1]["rollout"], "horizon");
    let success = methods[0]["success_rate"].as_f64().unwrap();
    assert!(success >= 0.9, "π_mp on ground-truth y should reach the goal: success {success}");
    assert_eq!(r["per_trajectory"].as_array().unwrap().len(), 50);
    assert!(r["horizon"].as_u64().unwrap() > methods.len() as u64);

    // Bad input: an autoencoder is not a policy; an existing results file is kept without --force.
    let before = std::fs::read(&out).unwrap();
    let o =
        pgvl(&["eval", "--checkpoint", ckpt.to_str().unwrap(), "--data", d, "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), before);
    let o =
        pgvl(&["eval", "--checkpoint", d, "--data", d, "--out", tmp.path().join("x.json").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--checkpoint"), "{}", stderr(&o));
}

#[test]
fn bench_train_times_the_networks_asked_for() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    common::generate_small(&data, &["--set", "splits.auto.images=300"]);
    let d = data.to_str().unwrap();
    let lines = |extra: &[&str]| -> Vec<serde_json::Value> {
        let mut args = vec!["--threads", "1", "bench", "train", "--data", d, "--warmup", "1", "--steps", "2"];
        args.extend_from_slice(extra);
        let o = pgvl(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8(o.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
    };
    let one = lines(&["--model", "visuomotor"]);
    assert_eq!(one.len(), 1);
    assert_eq!((one[0]["model"].as_str(), one[0]["threads"].as_u64()), (Some("visuomotor"), Some(1)));
    for key in ["samples_per_s", "samples_per_s_median", "gflops"] {
        assert!(one[0][key].as_f64().unwrap() > 0.0, "{key}: {}", one[0]);
    }
    let two: Vec<_> = lines(&["--model", "autoencoder", "--model", "policy"]);
    let names: Vec<_> = two.iter().map(|l| l["model"].as_str().unwrap()).collect();
    assert_eq!(names, ["policy", "autoencoder"], "in the benchmark's order");
    assert_eq!(lines(&[]).len(), 3, "all three by default");
    // One and two threads taking turns within one run: a line for each.
    let o = pgvl(&[
        "bench",
        "train",
        "--data",
        d,
        "--warmup",
        "1",
        "--steps",
        "3",
        "--alternate",
        "2",
        "--model",
        "policy",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let turns: Vec<serde_json::Value> =
        String::from_utf8(o.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let threads: Vec<_> = turns.iter().map(|l| l["threads"].as_u64()).collect();
    assert_eq!(threads, [Some(1), Some(2)], "{turns:?}");
    assert!(turns.iter().all(|l| l["samples_per_s"].as_f64().unwrap() > 0.0), "{turns:?}");
    common::assert_bad(&["bench", "train", "--data", d, "--alternate", "0"], &["--alternate", "0"]);
    common::assert_bad(&["bench", "train", "--data", d, "--model", "decoder"], &["--model", "decoder"]);
    // A split smaller than one batch: a clear error, not a panic.
    let small = tmp.path().join("small");
    common::generate_small(&small, &[]);
    common::assert_bad(
        &["bench", "train", "--data", small.to_str().unwrap(), "--model", "autoencoder"],
        &["--data", "30 training rows", "autoencoder", "128"],
    );
}
