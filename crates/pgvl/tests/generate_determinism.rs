//! Same config and seed ⇒ the same bytes; each split has its own seed stream.

mod common;

use common::{files, generate_small, pgvl};

#[test]
fn same_seed_same_bytes_other_seed_other_data() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (tmp.path().join("a"), tmp.path().join("b"), tmp.path().join("c"));
    generate_small(&a, &["--seed", "7"]);
    generate_small(&b, &["--seed", "7"]);
    generate_small(&c, &["--seed", "8"]);
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    let names: Vec<&str> = fa.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            ".pgvl",
            "auto.safetensors",
            "config.json",
            "demo.safetensors",
            "plan.safetensors",
            "test.safetensors"
        ]
    );
    assert_eq!(fa[0].1, b"{\"kind\":\"dataset\"}\n", "the marker");
    assert_eq!(fa, fb, "same config and seed must give identical bytes");
    for ((name, x), (_, y)) in fa.iter().zip(&fc).filter(|((n, _), _)| n != ".pgvl") {
        assert_ne!(x, y, "{name} must differ for another seed");
    }
}

#[test]
fn resizing_one_split_leaves_the_others_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    generate_small(&a, &[]);
    generate_small(&b, &["--set", "splits.demo.episodes=41"]);
    let (fa, fb) = (files(&a), files(&b));
    for ((name, x), (_, y)) in fa.iter().zip(&fb) {
        match name.as_str() {
            "demo.safetensors" | "config.json" => assert_ne!(x, y, "{name}"),
            _ => assert_eq!(x, y, "{name} changed when only the demo split was resized"),
        }
    }
}

#[test]
fn saved_config_reproduces_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    generate_small(&a, &["--seed", "3", "--set", "grid.size=24"]);
    let cfg = a.join("config.json");
    let o = pgvl(&["generate", "grid", "--out", b.to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert_eq!(files(&a), files(&b));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&cfg).unwrap()).unwrap();
    assert_eq!(json["seed"], 3);
    assert_eq!(json["grid"]["size"], 24);
    assert_eq!(json["splits"]["demo"]["episodes"], 40);
}

#[test]
fn force_replaces_an_existing_output_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    generate_small(&out, &["--seed", "1"]);
    std::fs::write(out.join("stale.txt"), b"old").unwrap();
    generate_small(&out, &["--seed", "2", "--force"]);
    assert!(!out.join("stale.txt").exists(), "the old folder is replaced, not merged");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(json["seed"], 2);
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers, vec![std::ffi::OsString::from("run")], "no staging folders left behind");
}
