//! `pgvl problems` and `pgvl plan`: a generated set solved end to end (the planar arm's and the
//! Panda's), the output format, and bad input (a malformed file, bad problems among good ones,
//! an existing output).

mod common;

use common::{assert_bad_at, pgvl, stderr};
use serde_json::{Value, json};

fn lines(path: &std::path::Path) -> Vec<Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn plans_a_generated_set_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let problems = tmp.path().join("problems.json");
    let p = problems.to_str().unwrap();
    let o = pgvl(&["problems", "--out", p, "--count", "12", "--seed", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let set: Value = serde_json::from_slice(&std::fs::read(&problems).unwrap()).unwrap();
    assert_eq!(set["problems"].as_array().unwrap().len(), 12);
    assert_eq!(set["motion_resolution"], 0.02);

    let mut runs = Vec::new();
    for name in ["a.jsonl", "b.jsonl"] {
        let out = tmp.path().join(name);
        let o = pgvl(&["plan", "--problems", p, "--out", out.to_str().unwrap(), "--shortcut", "--seed", "3"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let l = lines(&out);
        assert_eq!(l.len(), 12);
        for (i, r) in l.iter().enumerate() {
            assert_eq!(r["id"], i as u64);
            assert_eq!(r["solved"], true, "{r}");
            assert!(r["time_ms"].as_f64().unwrap() >= 0.0);
            assert!(r["path_length"].as_f64().unwrap() > 0.0);
            assert_eq!(r["path"][0], set["problems"][i]["start"]);
            assert_eq!(r["path"].as_array().unwrap().last().unwrap(), &set["problems"][i]["goal"]);
            assert!(r.get("error").is_none());
        }
        runs.push(l.iter().map(|r| r["path"].clone()).collect::<Vec<_>>());
    }
    assert_eq!(runs[0], runs[1], "same seed, same paths");

    // One state at a time, the same states get the same answers: the same paths.
    let scalar = tmp.path().join("scalar.jsonl");
    let o = pgvl(&[
        "plan",
        "--problems",
        p,
        "--out",
        scalar.to_str().unwrap(),
        "--shortcut",
        "--seed",
        "3",
        "--checker",
        "scalar",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let l = lines(&scalar);
    assert_eq!(
        l.iter().map(|r| r["path"].clone()).collect::<Vec<_>>(),
        runs[0],
        "scalar and certified differ"
    );
    // The best of several runs is never longer than the first run alone.
    let best = tmp.path().join("best.jsonl");
    let o = pgvl(&[
        "plan",
        "--problems",
        p,
        "--out",
        best.to_str().unwrap(),
        "--shortcut",
        "--seed",
        "3",
        "--runs",
        "3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (b, one) in lines(&best).iter().zip(&l) {
        assert!(
            b["path_length"].as_f64().unwrap() <= one["path_length"].as_f64().unwrap() + 1e-12,
            "{b} vs {one}"
        );
    }
    let o = pgvl(&["plan", "--problems", p, "--out", best.to_str().unwrap(), "--runs", "0", "--force"]);
    assert_eq!(o.status.code(), Some(2), "--runs 0: {}", stderr(&o));
    // --shortest (runs, lattices, polish): never longer than the best of its runs alone.
    let shortest = tmp.path().join("shortest.jsonl");
    let best8 = tmp.path().join("best8.jsonl");
    for (out, extra) in [(&shortest, "--shortest"), (&best8, "--shortcut")] {
        let o = pgvl(&[
            "plan",
            "--problems",
            p,
            "--out",
            out.to_str().unwrap(),
            extra,
            "--seed",
            "3",
            "--runs",
            "8",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let (sh, b8) = (lines(&shortest), lines(&best8));
    for (s, b) in sh.iter().zip(&b8) {
        assert_eq!(s["solved"], true, "{s}");
        assert!(
            s["path_length"].as_f64().unwrap() <= b["path_length"].as_f64().unwrap() + 1e-12,
            "{s} vs {b}"
        );
    }
    for bad in [["--lattice", "0.001"], ["--lattice", "nan"]] {
        let o =
            pgvl(&["plan", "--problems", p, "--out", shortest.to_str().unwrap(), bad[0], bad[1], "--force"]);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("--lattice"), "{}", stderr(&o));
    }

    // The output is not overwritten without --force.
    let a = tmp.path().join("a.jsonl");
    let o = pgvl(&["plan", "--problems", p, "--out", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
}

#[test]
fn bad_problems_get_an_error_line_and_the_others_are_solved() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("mixed.json");
    let set = json!({
        "robot": {"link_lengths": [1.0, 0.8, 0.6], "link_radius": 0.05, "base": [0.0, 0.0],
                  "joint_limits": [[-3.0, 3.0], [-2.5, 2.5], [-2.5, 2.5]]},
        "motion_resolution": 0.02,
        "comment": "extra keys are ignored",
        "problems": [
            {"id": 0, "obstacles": [[1.2, 1.2, 0.3]], "start": [0.0, 0.0, 0.0], "goal": [1.5, 0.3, 0.3]},
            {"id": 1, "obstacles": [[1.0, 0.0, 0.1]], "start": [0.0, 0.0, 0.0], "goal": [1.5, 0.3, 0.3]},
            {"id": 2, "obstacles": [[1.2, 1.2, -0.3]], "start": [0.0, 0.0, 0.0], "goal": [1.5, 0.3, 0.3]},
            {"id": 3, "obstacles": [], "start": [0.0, 0.0, 0.0], "goal": [0.0, 9.0, 0.0]},
            {"id": 4, "obstacles": [], "start": [0.0, 0.0, 0.0]},
            {"id": 5, "obstacles": [], "start": [0.0, 0.0, 0.0], "goal": [-1.0, 1.0, 1.0]}
        ]
    });
    std::fs::write(&file, serde_json::to_vec(&set).unwrap()).unwrap();
    let out = tmp.path().join("out.jsonl");
    let o = pgvl(&["plan", "--problems", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let l = lines(&out);
    assert_eq!(l.len(), 6);
    let error = |i: usize| l[i]["error"].as_str().unwrap_or("").to_string();
    assert_eq!(l[0]["solved"], true, "{}", l[0]);
    assert!(error(1).contains("start"), "in collision: {}", l[1]);
    assert!(error(2).contains("radius"), "negative radius: {}", l[2]);
    assert!(error(3).contains("goal"), "outside the limits: {}", l[3]);
    assert!(error(4).contains("goal"), "missing goal: {}", l[4]);
    assert_eq!(l[5]["solved"], true, "{}", l[5]);
    for (i, r) in l.iter().enumerate().take(5).skip(1) {
        assert_eq!(r["solved"], false);
        assert_eq!(r["id"], i as u64);
    }

    // A malformed file is one clear error naming it.
    std::fs::write(&file, b"{\"robot\": {\"link_lengths\": [1.0]}, \"problems\": [").unwrap();
    let o = pgvl(&["plan", "--problems", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("mixed.json"), "{}", stderr(&o));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    // A bad robot too.
    std::fs::write(
        &file,
        br#"{"robot": {"link_lengths": [1.0], "link_radius": -1, "base": [0, 0], "joint_limits": [[-1, 1]]}, "problems": []}"#,
    )
    .unwrap();
    let o = pgvl(&["plan", "--problems", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("link_radius"), "{}", stderr(&o));
}

#[test]
fn plans_a_generated_panda_set_and_refuses_its_bad_files() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a.json"), tmp.path().join("b.json"));
    for f in [&a, &b] {
        let args =
            ["problems", "--robot", "panda", "--out", f.to_str().unwrap(), "--count", "5", "--seed", "2"];
        let o = pgvl(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    // The same config and seed, the same bytes.
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let set: Value = serde_json::from_slice(&std::fs::read(&a).unwrap()).unwrap();
    assert_eq!(set["robot"], "panda");
    let p = a.to_str().unwrap();
    let out = tmp.path().join("r.jsonl");
    let o = pgvl(&["plan", "--problems", p, "--out", out.to_str().unwrap(), "--shortcut"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let l = lines(&out);
    assert_eq!(l.len(), 5);
    for (i, r) in l.iter().enumerate() {
        assert_eq!(r["solved"], true, "{r}");
        assert_eq!(r["path"][0], set["problems"][i]["start"]);
        assert_eq!(r["path"].as_array().unwrap().last().unwrap(), &set["problems"][i]["goal"]);
    }
    let out2 = tmp.path().join("s.jsonl");
    let o2 = out2.to_str().unwrap();
    assert_bad_at(
        &["plan", "--problems", p, "--out", o2, "--shortest"],
        &["--shortest", "Panda"],
        Some(&out2),
    );
    let mut bad = set.clone();
    bad["problems"][1]["obstacles"][0]["centre"] = json!([0.5, "x", 0.2]);
    let bad_file = tmp.path().join("bad.json");
    std::fs::write(&bad_file, serde_json::to_string(&bad).unwrap()).unwrap();
    assert_bad_at(
        &["plan", "--problems", bad_file.to_str().unwrap(), "--out", o2],
        &["problems[1].obstacles[0]"],
        Some(&out2),
    );
    let bad_families = ["problems", "--robot", "panda", "--out", o2, "--set", "families=[\"kitchen\"]"];
    assert_bad_at(&bad_families, &["families", "kitchen"], Some(&out2));
}
