//! `pgvl reproduce --seeds N`: N independent runs, run 0 the single-seed experiment, and a summary
//! with each metric's mean and 95 % t-interval over the runs.

mod common;

use std::path::Path;

use common::{pgvl, reproduce_tiny as reproduce, stderr};

#[test]
fn seeds_run_independently_and_are_summarised_with_intervals() {
    let tmp = tempfile::tempdir().unwrap();
    let (multi, single) = (tmp.path().join("multi"), tmp.path().join("single"));
    reproduce(&multi, &["--seeds", "2"]);
    reproduce(&single, &[]);
    let weights = |dir: &Path| std::fs::read(dir.join("checkpoints/finetune_y/weights.safetensors")).unwrap();
    assert_eq!(weights(&multi.join("seed-0")), weights(&single), "seed 0 is the single-seed run");
    assert_ne!(weights(&multi.join("seed-1")), weights(&single), "seed 1 is another run");
    let data = |dir: &Path| std::fs::read(dir.join("data/plan.safetensors")).unwrap();
    assert_ne!(data(&multi.join("seed-0")), data(&multi.join("seed-1")), "each seed draws its own data");

    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(multi.join("results.json")).unwrap()).unwrap();
    assert_eq!(r["seeds"], 2);
    let rows = r["rows"].as_array().unwrap();
    // Nine methods, two rollout kinds, seven metrics of the free grid (success, accuracy avg and
    // worst, goal deviation avg and worst, trajectory and policy error).
    assert_eq!(rows.len(), 9 * 2 * 7, "{}", rows.len());
    for row in rows {
        let v: Vec<f64> = row["values"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let (mean, lo, hi) =
            (row["mean"].as_f64().unwrap(), row["low"].as_f64().unwrap(), row["high"].as_f64().unwrap());
        assert_eq!(v.len(), 2);
        assert!((mean - (v[0] + v[1]) / 2.0).abs() < 1e-9, "{row}");
        // Two values: the half-width is t(0.975, 1) · |a - b| / 2.
        assert!((hi - mean - 12.706 * (v[0] - v[1]).abs() / 2.0).abs() < 1e-6 && lo <= mean, "{row}");
        let expected = match row["paper"].as_f64() {
            None => "-",
            Some(p) if p < lo => "below",
            Some(p) if p > hi => "above",
            Some(_) => "inside",
        };
        assert_eq!(row["paper_vs_interval"], expected, "{row}");
    }
    assert!(rows.iter().any(|x| x["name"] == "finetune_xy" && x["paper"].as_f64() == Some(98.6)));
    assert!(
        rows.iter()
            .any(|x| x["name"] == "env_decoder" && x["metric"] == "accuracy_worst_pct" && x["paper"] == 60.0)
    );
    // Table II's five rows, both rollout kinds, each met only with nothing short.
    let verdicts = r["paper"].as_array().unwrap();
    assert_eq!(verdicts.len(), 5 * 2, "{verdicts:?}");
    for v in verdicts {
        let short = v["short"].as_array().unwrap();
        assert_eq!(v["meets"].as_bool().unwrap(), short.is_empty(), "{v}");
        for s in short {
            assert!(s.as_str().unwrap().contains("the interval ["), "{v}");
        }
    }
    let csv = std::fs::read_to_string(multi.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), rows.len() + 1);
    let report = std::fs::read_to_string(multi.join("report.md")).unwrap();
    assert!(report.contains("2 seeds") && report.contains("95 % Student-t interval"), "{report}");
    assert!(
        report.contains("Against the paper's Table II") && report.contains("| accuracy_worst_pct |"),
        "{report}"
    );
}

#[test]
fn bad_seed_counts_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    for n in ["0", "101", "x"] {
        let o = pgvl(&["reproduce", "grid", "--out", out.to_str().unwrap(), "--seeds", n]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("--seeds"), "{}", stderr(&o));
        assert!(!out.exists());
    }
}
