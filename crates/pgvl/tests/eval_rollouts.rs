//! `pgvl eval`: rollouts of a trained policy, scored with the paper's metrics.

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
