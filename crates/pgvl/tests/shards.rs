//! Sharded generation: `generate --shard I/N` and `merge` give the unsharded run's bytes; bad
//! shard specs and bad shard sets exit 2 with one line, writing nothing.

mod common;

use std::path::Path;

use common::{SMALL, Tensors, assert_bad_at, files, pgvl, stderr};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn generate(world: &str, out: &Path, extra: &[&str]) {
    let mut args = vec!["generate", world, "--out", s(out)];
    args.extend_from_slice(&SMALL);
    args.extend_from_slice(extra);
    let o = pgvl(&args);
    assert!(o.status.success(), "pgvl {args:?}: {}", stderr(&o));
}

#[test]
fn merged_shards_are_byte_identical_to_an_unsharded_run() {
    let tmp = tempfile::tempdir().unwrap();
    // The grid among rectangles (A*), the arm among circles (the lattice, redrawn episodes,
    // images in demo and test) and the Panda (RRT-Connect, depth images, a registered world):
    // every kind of split and metadata.
    for world in ["grid-obstacles", "arm-obstacles", "panda"] {
        let whole = tmp.path().join(format!("{world}-whole"));
        generate(world, &whole, &[]);
        // More shards than test episodes: some shards hold none of a split.
        let n = 7;
        let shards: Vec<_> = (0..n).map(|i| tmp.path().join(format!("{world}-{i}"))).collect();
        for (i, dir) in shards.iter().enumerate() {
            generate(world, dir, &["--shard", &format!("{i}/{n}"), "--set", "splits.test.episodes=5"]);
        }
        let merged = tmp.path().join(format!("{world}-merged"));
        let mut args = vec!["merge", "--out", s(&merged)];
        // Any order.
        args.extend(shards.iter().rev().map(|d| s(d)));
        let o = pgvl(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let unsharded_5 = tmp.path().join(format!("{world}-whole5"));
        generate(world, &unsharded_5, &["--set", "splits.test.episodes=5"]);
        assert_eq!(
            files(&merged),
            files(&unsharded_5),
            "{world}: merged shards differ from the unsharded run"
        );
        // A shard holds only its block: fewer plan episodes than the whole run.
        let (_, plan) = files(&shards[0]).into_iter().find(|(f, _)| f == "plan.safetensors").unwrap();
        let (_, whole_plan) = files(&whole).into_iter().find(|(f, _)| f == "plan.safetensors").unwrap();
        assert!(plan.len() < whole_plan.len() / 2, "{world}: shard 0 is not a block");
    }
}

#[test]
fn bad_shard_specs_and_shard_sets_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    for spec in ["3/2", "0/0", "2/2", "1", "a/3", "-1/3"] {
        let flag = format!("--shard={spec}");
        let mut args = vec!["generate", "grid", "--out", s(&out), &flag];
        args.extend_from_slice(&SMALL);
        assert_bad_at(&args, &["--shard", spec], Some(&out));
    }
    let shard = |i: usize, n: usize| {
        let dir = tmp.path().join(format!("s{i}of{n}"));
        if !dir.exists() {
            generate("grid", &dir, &["--shard", &format!("{i}/{n}")]);
        }
        dir
    };
    let (a, b, c) = (shard(0, 3), shard(1, 3), shard(2, 3));
    let other = shard(1, 2);
    let whole = tmp.path().join("whole");
    generate("grid", &whole, &[]);
    assert_bad_at(&["merge", "--out", s(&out), s(&a), s(&b), s(&b), s(&c)], &["given twice"], Some(&out));
    assert_bad_at(&["merge", "--out", s(&out), s(&a), s(&c)], &["1/3 is missing"], Some(&out));
    assert_bad_at(&["merge", "--out", s(&out), s(&a), s(&other), s(&c)], &["different runs"], Some(&out));
    assert_bad_at(&["merge", "--out", s(&out), s(&whole)], &["not a shard"], Some(&out));
    assert_bad_at(
        &["merge", "--out", s(&a), s(&a), s(&b), s(&c)],
        &["--out"],
        Some(&tmp.path().join("nothing")),
    );
    // Another seed: the same shard layout, another run.
    let seeded = tmp.path().join("seeded");
    generate("grid", &seeded, &["--shard", "1/3", "--seed", "5"]);
    assert_bad_at(&["merge", "--out", s(&out), s(&a), s(&seeded), s(&c)], &["different runs"], Some(&out));
    // A shard is not a dataset.
    assert_bad_at(
        &["train", "policy", "--data", s(&a), "--out", s(&out)],
        &["one shard of a sharded generation", "pgvl merge"],
        Some(&out),
    );
}

/// Hand-altered shard files: every one an error naming the file (exit 2), never a panic or a
/// wrong merged file.
#[test]
fn malformed_shards_are_refused_not_merged() {
    let tmp = tempfile::tempdir().unwrap();
    let shards: Vec<_> = (0..2).map(|i| tmp.path().join(format!("s{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        generate("grid", dir, &["--shard", &format!("{i}/2")]);
    }
    type Edit = fn(&mut Tensors);
    let edits: [(&str, &str, Edit, &str); 6] = [
        (
            "plan",
            "fewer-x-rows",
            |t| {
                let (s, v) = t.f32_mut("x");
                s[0] -= 1;
                v.truncate(v.len() - s[1]);
            },
            "`x`",
        ),
        (
            "plan",
            "wider-u",
            |t| {
                let (s, v) = t.f32_mut("u");
                let rows = s[0];
                *s = vec![rows, 1];
                v.truncate(rows);
            },
            "`u`",
        ),
        (
            "plan",
            "episodes-meta",
            |t| {
                t.meta.insert("episodes".into(), "3".into());
            },
            "episode_offsets",
        ),
        (
            "demo",
            "flat-image",
            |t| {
                let (shape, _) = t.tensors.get_mut("image").unwrap();
                *shape = vec![shape[0], shape[1] * shape[2]];
            },
            "`image`",
        ),
        (
            "demo",
            "no-image",
            |t| {
                t.tensors.remove("image");
            },
            "image",
        ),
        (
            "auto",
            "image-count",
            |t| {
                t.meta.insert("images".into(), "1".into());
            },
            "`image`",
        ),
    ];
    let out = tmp.path().join("out");
    for (split, name, edit, needle) in edits {
        let bad = tmp.path().join(name);
        std::fs::create_dir_all(&bad).unwrap();
        for (f, bytes) in files(&shards[1]) {
            std::fs::write(bad.join(f), bytes).unwrap();
        }
        let path = bad.join(format!("{split}.safetensors"));
        let mut t = Tensors::read(&path);
        edit(&mut t);
        t.write(&path);
        assert_bad_at(
            &["merge", "--out", s(&out), s(&shards[0]), s(&bad)],
            &[name_of(&path), needle],
            Some(&out),
        );
    }
}

fn name_of(p: &Path) -> &str {
    p.to_str().unwrap()
}
