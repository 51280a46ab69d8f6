//! Bad input: a one-line error naming what was wrong, exit code 2, and nothing left at the
//! output path.

mod common;

use common::{SMALL, assert_bad_at, generate_small, pgvl, stderr};

fn generate_args<'a>(out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["generate", "grid", "--out", out];
    v.extend_from_slice(&SMALL);
    v.extend_from_slice(extra);
    v
}

#[test]
fn unknown_world() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    assert_bad_at(&["generate", "moon", "--out", out.to_str().unwrap()], &["moon", "grid"], Some(&out));
}

#[test]
fn unknown_set_key() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let o = out.to_str().unwrap();
    assert_bad_at(
        &generate_args(o, &["--set", "splits.plan.episodez=5"]),
        &["splits.plan.episodez", "unknown key", "episodes"],
        Some(&out),
    );
    assert_bad_at(
        &generate_args(o, &["--set", "grid.colour=3"]),
        &["grid.colour", "unknown key"],
        Some(&out),
    );
    assert_bad_at(&generate_args(o, &["--set", "novalue"]), &["--set novalue", "key=value"], Some(&out));
}

#[test]
fn negative_or_non_numeric_sizes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let o = out.to_str().unwrap();
    assert_bad_at(
        &generate_args(o, &["--set", "splits.plan.episodes=-5"]),
        &["splits.plan.episodes", "non-negative", "-5"],
        Some(&out),
    );
    assert_bad_at(
        &generate_args(o, &["--set", "splits.auto.images=many"]),
        &["splits.auto.images", "integer", "many"],
        Some(&out),
    );
    assert_bad_at(
        &generate_args(o, &["--set", "splits.test.episodes=0"]),
        &["splits.test.episodes", "between 1"],
        Some(&out),
    );
    assert_bad_at(&generate_args(o, &["--set", "grid.square=4"]), &["grid.square", "odd"], Some(&out));
    assert_bad_at(&["generate", "grid", "--out", o, "--seed=-1"], &["--seed", "-1"], Some(&out));
    assert_bad_at(&["generate", "grid", "--out", o, "--seed", "x"], &["--seed", "x"], Some(&out));
}

#[test]
fn bad_config_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "seed = 1\n[splits.plan]\nepisodes = \n").unwrap();
    let (o, c) = (out.to_str().unwrap(), cfg.to_str().unwrap());
    assert_bad_at(
        &["generate", "grid", "--out", o, "--config", c],
        &["bad.toml", "invalid TOML", "line 3"],
        Some(&out),
    );
    std::fs::write(&cfg, "[grid]\nsize = 32\nwalls = 3\n").unwrap();
    assert_bad_at(
        &["generate", "grid", "--out", o, "--config", c],
        &["bad.toml", "grid.walls", "unknown key"],
        Some(&out),
    );
    assert_bad_at(
        &["generate", "grid", "--out", o, "--config", "/nonexistent/x.toml"],
        &["/nonexistent/x.toml"],
        Some(&out),
    );
}

#[test]
fn unwritable_out() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("sub");
    assert_bad_at(&generate_args(out.to_str().unwrap(), &[]), &["--out", "sub"], Some(&out));
    assert_bad_at(&generate_args(file.to_str().unwrap(), &[]), &["--out", "not a folder"], None);
    assert_eq!(std::fs::read(&file).unwrap(), b"x", "the existing file is untouched");
}

#[test]
fn existing_output_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    generate_small(&out, &[]);
    let before = common::files(&out);
    assert_bad_at(
        &generate_args(out.to_str().unwrap(), &["--seed", "9"]),
        &["already exists", "--force"],
        None,
    );
    assert_eq!(common::files(&out), before, "the existing output is untouched");
}

#[test]
fn inspect_truncated_or_foreign_files() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    generate_small(&out, &[]);
    let plan = std::fs::read(out.join("plan.safetensors")).unwrap();
    let cut = tmp.path().join("cut.safetensors");
    std::fs::write(&cut, &plan[..plan.len() / 2]).unwrap();
    assert_bad_at(&["inspect", cut.to_str().unwrap()], &["cut.safetensors", "truncated"], None);
    let tiny = tmp.path().join("tiny.safetensors");
    std::fs::write(&tiny, &plan[..5]).unwrap();
    assert_bad_at(
        &["inspect", tiny.to_str().unwrap()],
        &["tiny.safetensors", "not a valid safetensors"],
        None,
    );
    let text = tmp.path().join("notes.txt");
    std::fs::write(&text, "hello, these are not tensors at all").unwrap();
    assert_bad_at(&["inspect", text.to_str().unwrap()], &["notes.txt", "not a valid safetensors"], None);
    assert_bad_at(&["inspect", "/nonexistent/file.safetensors"], &["/nonexistent/file.safetensors"], None);
    let png = tmp.path().join("sheet.png");
    let bad_png = tmp.path().join("nope").join("sheet.png");
    assert_bad_at(
        &["inspect", out.join("demo.safetensors").to_str().unwrap(), "--png", bad_png.to_str().unwrap()],
        &["--png", "sheet.png"],
        Some(&bad_png),
    );
    assert!(!png.exists());
}

#[test]
fn train_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let (d, out) = (data.to_str().unwrap(), tmp.path().join("ckpt"));
    let o = out.to_str().unwrap();
    assert_bad_at(&["train", "visuomotor", "--data", d, "--out", o], &["--variant", "required"], Some(&out));
    assert_bad_at(
        &["train", "visuomotor", "--data", d, "--out", o, "--variant", "sideways/y"],
        &["sideways/y", "finetune/xy"],
        Some(&out),
    );
    assert_bad_at(
        &["train", "visuomotor", "--data", d, "--out", o, "--variant", "e2e/y"],
        &["--init", "policy"],
        Some(&out),
    );
    assert_bad_at(
        &["train", "policy", "--data", d, "--out", o, "--init", d],
        &["--init", "config.json"],
        Some(&out),
    );
    assert_bad_at(
        &["train", "policy", "--data", tmp.path().to_str().unwrap(), "--out", o],
        &["--data", "plan.safetensors"],
        Some(&out),
    );
    assert_bad_at(
        &["train", "policy", "--data", d, "--out", o, "--set", "fit.epochs=0"],
        &["fit.epochs", "at least 1"],
        Some(&out),
    );
    assert_bad_at(
        &["train", "policy", "--data", d, "--out", o, "--set", "fit.lr=fast"],
        &["fit.lr", "fast"],
        Some(&out),
    );
    assert_bad_at(
        &["train", "autoencoder", "--data", d, "--out", o, "--set", "encoder.channels=[4, 4, 4, 4, 4, 4]"],
        &["encoder.channels", "32×32"],
        Some(&out),
    );
    assert!(!tmp.path().join(".ckpt.partial").exists(), "no unfinished run left by bad input");
}

#[test]
fn a_failed_training_run_leaves_the_old_checkpoint_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let (d, out) = (data.to_str().unwrap(), tmp.path().join("ckpt"));
    let o = out.to_str().unwrap();
    let ok = pgvl(&["train", "policy", "--data", d, "--out", o, "--set", "fit.epochs=1", "-q"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    let before = common::files(&out);
    assert_bad_at(
        &["train", "policy", "--data", d, "--out", o, "--set", "fit.epochs=1"],
        &["already exists", "--force"],
        None,
    );
    let nan = pgvl(&[
        "train",
        "policy",
        "--data",
        d,
        "--out",
        o,
        "--force",
        "--set",
        "fit.lr=1e30",
        "--set",
        "fit.epochs=3",
        "--set",
        "policy.head=\"regression\"",
    ]);
    assert_eq!(nan.status.code(), Some(1), "a NaN loss is a failure while running: {}", stderr(&nan));
    assert!(stderr(&nan).contains("loss became"), "{}", stderr(&nan));
    assert_eq!(common::files(&out), before, "the existing checkpoint is untouched");
}
