//! Files whose parts disagree with each other, with their world or with the checkpoint, and
//! sizes that cannot fit: each gets exit 2 and a one-line error naming the file, key or flag,
//! never a panic, an abort on allocation or a silently accepted result.

mod common;

use std::path::{Path, PathBuf};

use common::{SMALL, Tensors as File, assert_bad, generate_small, pgvl, stderr};

/// A dataset folder copied from `src` with `test.safetensors` (or every split, with `all`)
/// changed by `f`.
fn altered(src: &Path, dst: &Path, all: bool, f: impl Fn(&mut File)) -> PathBuf {
    std::fs::create_dir_all(dst).unwrap();
    for split in ["plan", "demo", "auto", "test"] {
        let name = format!("{split}.safetensors");
        let mut file = File::read(&src.join(&name));
        if all || split == "test" {
            f(&mut file);
        }
        file.write(&dst.join(&name));
    }
    dst.to_path_buf()
}

/// Copies a checkpoint folder, then changes its `config.json` and `normalization.json` as JSON.
fn altered_checkpoint(
    src: &Path,
    dst: &Path,
    f: impl Fn(&mut serde_json::Value, &mut serde_json::Value),
) -> PathBuf {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dst.join(e.file_name())).unwrap();
    }
    let read = |n: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dst.join(n)).unwrap()).unwrap()
    };
    let (mut config, mut norm) = (read("config.json"), read("normalization.json"));
    f(&mut config, &mut norm);
    std::fs::write(dst.join("config.json"), serde_json::to_string_pretty(&config).unwrap()).unwrap();
    std::fs::write(dst.join("normalization.json"), serde_json::to_string_pretty(&norm).unwrap()).unwrap();
    dst.to_path_buf()
}

/// A small grid dataset and a π_mp trained on it (one epoch), in `dir`.
fn dataset_and_policy(dir: &Path) -> (PathBuf, PathBuf) {
    let data = dir.join("data");
    generate_small(&data, &[]);
    let policy = dir.join("policy");
    let o = pgvl(&[
        "train",
        "policy",
        "--data",
        data.to_str().unwrap(),
        "--out",
        policy.to_str().unwrap(),
        "--set",
        "fit.epochs=1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    (data, policy)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn test_files_that_disagree_with_their_world_or_themselves() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, policy) = dataset_and_policy(tmp.path());
    let out = tmp.path().join("eval.json");
    let eval = |d: &Path, needles: &[&str]| {
        assert_bad(&["eval", "--checkpoint", s(&policy), "--data", s(d), "--out", s(&out)], needles);
        assert!(!out.exists());
    };

    // x with a third column in a 2-D world.
    let d = altered(&data, &tmp.path().join("x3"), false, |f| {
        let (shape, x) = f.f32_mut("x");
        let n = shape[0];
        *x = x.chunks(2).flat_map(|r| [r[0], r[1], 0.0]).collect();
        *shape = vec![n, 3];
    });
    eval(&d, &["test.safetensors", "`x` has 3 columns", "grid"]);

    // An empty last episode.
    let d = altered(&data, &tmp.path().join("empty"), false, |f| {
        let (shape, o) = f.i64_mut("episode_offsets");
        o.push(*o.last().unwrap());
        shape[0] += 1;
    });
    eval(&d, &["test.safetensors", "episode_offsets", "no empty episode"]);

    // A NaN state.
    let d = altered(&data, &tmp.path().join("nan"), false, |f| f.f32_mut("x").1[7] = f32::NAN);
    eval(&d, &["test.safetensors", "`x` holds NaN", "finite"]);
}

#[test]
fn datasets_whose_metadata_names_no_usable_world_do_not_train() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    for (name, key, value, needle) in [
        ("mars", "world", "mars", "one of grid, reacher"),
        ("json", "world_config", "{nope", "world_config"),
        ("size0", "world_config", r#"{"size":0,"square":5,"margin":2}"#, "grid.size = 0"),
    ] {
        let d = altered(&data, &tmp.path().join(name), true, |f| {
            f.meta.insert(key.into(), value.into());
        });
        let out = tmp.path().join(format!("out-{name}"));
        assert_bad(
            &["train", "policy", "--data", s(&d), "--out", s(&out), "--set", "fit.epochs=1"],
            &["plan.safetensors", needle],
        );
        assert!(!out.exists());
    }
}

/// A change to a checkpoint's `config.json` and `normalization.json`.
type Edit = dyn Fn(&mut serde_json::Value, &mut serde_json::Value);

#[test]
fn checkpoints_whose_parts_disagree_are_refused_when_read() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, policy) = dataset_and_policy(tmp.path());
    let out = tmp.path().join("eval.json");
    let cases: [(&str, &Edit, &str); 4] = [
        (
            "empty-normalization",
            &|_, n| {
                for k in ["x", "y", "u"] {
                    n[k] = serde_json::json!({ "mean": [], "std": [] });
                }
            },
            "normalization.json `x` has 0 means",
        ),
        ("no-architecture", &|c, _| c["architecture"]["policy"] = serde_json::Value::Null, "lacks a part"),
        (
            "huge-hidden",
            &|c, _| c["architecture"]["policy"]["hidden"] = serde_json::json!([100000000]),
            "parameters, weights.safetensors holds",
        ),
        ("huge-dims", &|c, _| c["dims"]["dy"] = serde_json::json!(4000000000u64), "`dims.dy` = 4000000000"),
    ];
    for (name, f, needle) in cases {
        let ck = altered_checkpoint(&policy, &tmp.path().join(name), f);
        assert_bad(&["eval", "--checkpoint", s(&ck), "--data", s(&data), "--out", s(&out)], &[name, needle]);
        let envdec = tmp.path().join(format!("envdec-{name}"));
        assert_bad(
            &[
                "train",
                "env-decoder",
                "--data",
                s(&data),
                "--init",
                s(&ck),
                "--out",
                s(&envdec),
                "--set",
                "fit.epochs=1",
            ],
            &["--init", needle],
        );
        assert!(!out.exists() && !envdec.exists());
    }
}

#[test]
fn a_policy_of_another_world_config_is_not_evaluated_on_this_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, _) = dataset_and_policy(tmp.path());
    let obstacles = tmp.path().join("obstacles");
    let mut args = vec!["generate", "grid-obstacles", "--out", s(&obstacles)];
    args.extend_from_slice(&SMALL);
    assert!(pgvl(&args).status.success());
    let policy = tmp.path().join("policy-obstacles");
    let o = pgvl(&["train", "policy", "--data", s(&obstacles), "--out", s(&policy), "--set", "fit.epochs=1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = tmp.path().join("eval.json");
    assert_bad(
        &["eval", "--checkpoint", s(&policy), "--data", s(&data), "--out", s(&out)],
        &["--data", "columns", "trained on"],
    );
}

#[test]
fn sizes_that_cannot_fit_are_refused_with_an_estimate() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("g");
    assert_bad(
        &["generate", "grid", "--out", s(&out), "--set", "splits.auto.images=100000000"],
        &["split `auto`", "splits.auto.images", "available"],
    );
    assert_bad(
        &["generate", "grid", "--out", s(&out), "--set", "grid.size=4096"],
        &["grid.size", "available"],
    );
    assert!(!out.exists());
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let policy = tmp.path().join("policy");
    assert_bad(
        &["train", "policy", "--data", s(&data), "--out", s(&policy), "--set", "policy.hidden=[100000000]"],
        &["π_mp needs about", "policy.hidden"],
    );
    assert!(!policy.exists());
}

#[test]
fn config_errors_name_their_key() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let out = tmp.path().join("o");
    for (key, value) in [("policy.head", "\"x\""), ("fit.schedule", "\"x\"")] {
        let set = format!("{key}={value}");
        assert_bad(
            &["train", "policy", "--data", s(&data), "--out", s(&out), "--set", &set],
            &[&format!("config key `{key}`"), "unknown variant"],
        );
    }
    assert_bad(
        &["generate", "reacher", "--out", s(&out), "--set", "reacher.task=\"x\""],
        &["config key `reacher.task`", "fixed-goal"],
    );
}

#[test]
fn resume_refuses_other_data_or_settings() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let other = tmp.path().join("other");
    generate_small(&other, &["--seed", "5"]);
    let out = tmp.path().join("policy");
    let train = |d: &Path, extra: &[&str]| {
        let mut args = vec!["train", "policy", "--data", s(d), "--out", s(&out), "--resume"];
        args.extend_from_slice(extra);
        pgvl(&args)
    };
    // An unfinished run: the staging folder of a run that completed one of its epochs.
    let o = train(&data, &["--set", "fit.epochs=1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let staging = tmp.path().join(".policy.partial");
    std::fs::rename(&out, &staging).unwrap();
    let state = staging.join("state-policy.json");
    let text = std::fs::read_to_string(&state).unwrap().replace("\"finished\": true", "\"finished\": false");
    std::fs::write(&state, text).unwrap();
    assert_bad(
        &[
            "train",
            "policy",
            "--data",
            s(&data),
            "--out",
            s(&out),
            "--resume",
            "--set",
            "fit.epochs=1",
            "--set",
            "fit.lr=0.01",
        ],
        &["config.json", "`train.fit.lr` was 0.001", "now 0.01"],
    );
    assert_bad(
        &["train", "policy", "--data", s(&other), "--out", s(&out), "--resume", "--set", "fit.epochs=1"],
        &["config.json", "`data` was"],
    );
    let o = train(&data, &["--set", "fit.epochs=1"]);
    assert!(o.status.success(), "the same inputs resume: {}", stderr(&o));
}

#[test]
fn a_horizon_too_long_to_roll_out_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, policy) = dataset_and_policy(tmp.path());
    let out = tmp.path().join("eval.json");
    assert_bad(
        &[
            "eval",
            "--checkpoint",
            s(&policy),
            "--data",
            s(&data),
            "--out",
            s(&out),
            "--horizon",
            "1000000000000",
        ],
        &["--horizon 1000000000000", "at most 100000"],
    );
    assert!(!out.exists());
}

#[test]
fn devices_and_thread_counts_beyond_reason_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    assert_bad(&["inspect", "/dev/zero"], &["/dev/zero", "not a regular file"]);
    assert_bad(
        &["train", "policy", "--data", "/dev/zero", "--out", s(&out)],
        &["/dev/zero", "not a regular file"],
    );
    assert_bad(
        &["generate", "grid", "--out", s(&out), "--config", "/dev/zero"],
        &["--config /dev/zero", "not a regular file"],
    );
    assert_bad(
        &["plan", "--problems", "/dev/zero", "--out", s(&out)],
        &["--problems /dev/zero", "not a regular file"],
    );
    assert_bad(&["--threads", "100000", "generate", "grid", "--out", s(&out)], &["--threads 100000", "1024"]);
    assert!(!out.exists());
}
