//! The output-path rule: no `--out` (or `--png`) can replace the working folder, an ancestor of
//! it, an input, or a folder pgvl did not write; a second writer of one output fails fast; stale
//! staging folders are cleaned; a run that fails leaves the old output whole.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{SMALL, files, generate_small, stderr};

/// Runs `pgvl` in the folder `cwd`.
fn pgvl_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pgvl")).current_dir(cwd).args(args).output().expect("run pgvl")
}

/// Asserts exit code 2 and a one-line error that holds every one of `needles`.
fn assert_refused(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "expected exit 2, stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected, got: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr should mention `{n}`: {err}");
    }
}

/// Every file under `dir` (recursively), sorted, with its bytes.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                v.push((p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    v.sort();
    v
}

#[test]
fn force_never_replaces_the_working_folder_its_ancestors_or_an_input() {
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    let data = work.join("data");
    generate_small(&data, &[]);
    std::fs::write(work.join("notes.txt"), b"precious").unwrap();
    std::fs::write(tmp.path().join("beside.txt"), b"also precious").unwrap();
    let before = tree(tmp.path());
    let train = |out: &str| {
        pgvl_in(
            &work,
            &["train", "policy", "--data", "data", "--out", out, "--force", "--set", "fit.epochs=1"],
        )
    };
    assert_refused(&train("."), &["--out .", "ending in a name"]);
    assert_refused(&train(".."), &["--out ..", "ending in a name"]);
    assert_refused(&train("/"), &["--out /"]);
    assert_refused(&train("data/.."), &["--out data/.."]);
    assert_refused(&train("../work"), &["--out ../work", "working folder"]);
    assert_refused(&train(work.to_str().unwrap()), &["working folder"]);
    assert_refused(&train(tmp.path().to_str().unwrap()), &["working folder"]);
    assert_refused(&train("data"), &["--out data", "same path as --data"]);
    assert_refused(&train("./data/"), &["same path as --data"]);
    // An output holding an input (here --init's checkpoint) is refused too.
    let ok = pgvl_in(
        &work,
        &["train", "policy", "--data", "data", "--out", "runs/pi", "--set", "fit.epochs=1", "-q"],
    );
    assert!(ok.status.success(), "{}", stderr(&ok));
    let before_runs = tree(tmp.path());
    let o = pgvl_in(
        &work,
        &["train", "env-decoder", "--data", "data", "--init", "runs/pi", "--out", "runs", "--force"],
    );
    assert_refused(&o, &["--out runs", "holds --init runs/pi"]);
    assert_eq!(tree(tmp.path()), before_runs, "nothing changed");
    std::fs::remove_dir_all(work.join("runs")).unwrap();
    assert_eq!(tree(tmp.path()), before, "nothing changed");
    // The same rule for every command.
    let o = pgvl_in(&work, &["generate", "grid", "--out", ".", "--force"]);
    assert_refused(&o, &["--out ."]);
    let o = pgvl_in(&work, &["reproduce", "grid", "--out", "..", "--scale", "quick"]);
    assert_refused(&o, &["--out .."]);
    let o =
        pgvl_in(&work, &["inspect", "data/demo.safetensors", "--png", "data/demo.safetensors", "--force"]);
    assert_refused(&o, &["--png data/demo.safetensors", "same path as the inspected file"]);
    let o = pgvl_in(&work, &["eval", "--checkpoint", "data", "--data", "data", "--out", "data", "--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(tree(tmp.path()), before, "nothing changed");
}

#[test]
fn force_replaces_only_folders_pgvl_wrote() {
    let tmp = tempfile::tempdir().unwrap();
    let mine = tmp.path().join("photos");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("cat.jpg"), b"meow").unwrap();
    let mut args = vec!["generate", "grid", "--out", mine.to_str().unwrap(), "--force"];
    args.extend_from_slice(&SMALL);
    let o = pgvl_in(tmp.path(), &args);
    assert_refused(&o, &["photos", "holds no .pgvl marker", "pgvl did not write it"]);
    assert_eq!(files(&mine), vec![("cat.jpg".to_string(), b"meow".to_vec())]);
    // A reproduce folder must be new, empty, or an experiment folder.
    let o = pgvl_in(tmp.path(), &["reproduce", "grid", "--out", mine.to_str().unwrap(), "--scale", "quick"]);
    assert_refused(&o, &["photos", "pgvl did not write it", "or an experiment folder"]);
    assert_eq!(files(&mine), vec![("cat.jpg".to_string(), b"meow".to_vec())]);
    // A folder in place of a results file.
    let o = pgvl_in(tmp.path(), &["problems", "--out", mine.to_str().unwrap(), "--count", "2", "--force"]);
    assert_refused(&o, &["photos", "is a folder"]);
}

#[test]
fn a_second_writer_fails_fast_and_stale_staging_is_removed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    // Another command holds the output's lock.
    let lock = std::fs::File::create(tmp.path().join(".o.lock")).unwrap();
    lock.lock().unwrap();
    let mut args = vec!["generate", "grid", "--out", out.to_str().unwrap()];
    args.extend_from_slice(&SMALL);
    let o = pgvl_in(tmp.path(), &args);
    assert_refused(&o, &["--out", "another pgvl command is writing it"]);
    assert!(!out.exists());
    drop(lock);
    // A killed run's staging folder is removed by the next run into the same output.
    let stale = tmp.path().join(".o.partial-4242");
    std::fs::create_dir(&stale).unwrap();
    std::fs::write(stale.join("plan.safetensors"), b"half").unwrap();
    generate_small(&out, &[]);
    assert!(!stale.exists(), "the stale staging folder is gone");
    let left: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, vec!["o".to_string()], "nothing but the output is left beside it");
}

#[test]
fn a_bad_test_split_fails_training_before_the_old_checkpoint_is_replaced() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    generate_small(&data, &[]);
    let (d, out) = (data.to_str().unwrap(), tmp.path().join("ckpt"));
    let o = out.to_str().unwrap();
    let ok =
        pgvl_in(tmp.path(), &["train", "policy", "--data", d, "--out", o, "--set", "fit.epochs=1", "-q"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    let before = files(&out);
    let test = data.join("test.safetensors");
    let bytes = std::fs::read(&test).unwrap();
    std::fs::write(&test, &bytes[..bytes.len() / 2]).unwrap();
    let o = pgvl_in(
        tmp.path(),
        &["train", "policy", "--data", d, "--out", o, "--force", "--set", "fit.epochs=1", "--seed", "5"],
    );
    assert_refused(&o, &["test.safetensors"]);
    assert_eq!(files(&out), before, "the old checkpoint is untouched");
}

#[test]
fn the_home_folder_is_never_an_output() {
    let tmp = tempfile::tempdir().unwrap();
    let home = tmp.path().join("home");
    std::fs::create_dir(&home).unwrap();
    std::fs::write(home.join("config.json"), b"{}").unwrap();
    let mut args = vec!["generate", "grid", "--out", home.to_str().unwrap(), "--force"];
    args.extend_from_slice(&SMALL);
    let o = Command::new(env!("CARGO_BIN_EXE_pgvl"))
        .current_dir(tmp.path())
        .env("HOME", &home)
        .args(&args)
        .output()
        .unwrap();
    assert_refused(&o, &["home folder"]);
    assert_eq!(files(&home), vec![("config.json".to_string(), b"{}".to_vec())]);
}
