//! Every command that writes, against every hostile output: a closed stdout, stdout on
//! `/dev/full`, a read-only output folder, a dangling symbolic link, a folder pgvl did not write,
//! a folder of another pgvl kind, and the working folder. Each row asserts the exit code, the
//! one-line message, and that no file outside the output changed; a new command gets its row in
//! [`commands`].

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

use common::{SMALL, generate_small, stderr};

/// The inputs every row reads, made once: datasets, shards, a checkpoint, a problem file.
struct Fixture {
    root: PathBuf,
}

impl Fixture {
    fn get() -> &'static Fixture {
        static F: OnceLock<Fixture> = OnceLock::new();
        F.get_or_init(|| {
            // Kept for the whole test binary: rows of several tests read it at once.
            let root = tempfile::tempdir().unwrap().keep();
            generate_small(&root.join("data"), &[]);
            let p = |a: &[&str]| {
                let o = common::pgvl(a);
                assert!(o.status.success(), "pgvl {a:?}: {}", stderr(&o));
            };
            let s = |k: &str| root.join(k).to_str().unwrap().to_string();
            let mut obs = vec!["generate", "grid-obstacles", "--out"];
            let dobs = s("obs");
            obs.push(&dobs);
            obs.extend_from_slice(&SMALL);
            p(&obs);
            for k in 0..2 {
                let shard = s(&format!("shard{k}"));
                let spec = format!("{k}/2");
                let mut a = vec!["generate", "grid", "--out", &shard, "--shard", &spec];
                a.extend_from_slice(&SMALL);
                p(&a);
            }
            p(&["train", "policy", "--data", &s("data"), "--out", &s("ckpt"), "--set", "fit.epochs=1"]);
            p(&["problems", "--out", &s("problems.json"), "--count", "3"]);
            Fixture { root }
        })
    }

    fn path(&self, name: &str) -> String {
        self.root.join(name).to_str().unwrap().to_string()
    }
}

/// What a command writes at its output.
#[derive(Clone, Copy, PartialEq)]
enum Writes {
    /// A folder of a pgvl kind: its marker names it.
    Folder(&'static str),
    /// One file.
    File,
}

/// One command of the matrix: its name, its output flag, what it writes, its arguments for an
/// output path (with `--force` where the command has it and `force` is asked), and a folder of
/// another pgvl kind than its own.
struct Cmd {
    name: &'static str,
    flag: &'static str,
    writes: Writes,
    args: fn(&Fixture, &str, bool) -> Vec<String>,
    other_kind: (&'static str, &'static str),
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn with_force(mut v: Vec<String>, force: bool) -> Vec<String> {
    if force {
        v.push("--force".into());
    }
    v
}

/// The matrix's rows: every command that writes.
fn commands() -> Vec<Cmd> {
    vec![
        Cmd {
            name: "generate",
            flag: "--out",
            writes: Writes::Folder("dataset"),
            args: |_, out, force| {
                let mut v = strings(&["-q", "generate", "grid", "--out", out]);
                v.extend(strings(&SMALL));
                with_force(v, force)
            },
            other_kind: ("ckpt", "a checkpoint folder"),
        },
        Cmd {
            name: "merge",
            flag: "--out",
            writes: Writes::Folder("dataset"),
            args: |f, out, force| {
                with_force(
                    strings(&["-q", "merge", &f.path("shard0"), &f.path("shard1"), "--out", out]),
                    force,
                )
            },
            other_kind: ("ckpt", "a checkpoint folder"),
        },
        Cmd {
            name: "train",
            flag: "--out",
            writes: Writes::Folder("checkpoint"),
            args: |f, out, force| {
                let v = [
                    "-q",
                    "train",
                    "policy",
                    "--data",
                    &f.path("data"),
                    "--out",
                    out,
                    "--set",
                    "fit.epochs=1",
                ];
                with_force(strings(&v), force)
            },
            other_kind: ("obs", "a dataset folder"),
        },
        Cmd {
            name: "dagger",
            flag: "--out",
            writes: Writes::Folder("dagger"),
            args: |f, out, force| {
                let v = [
                    "-q",
                    "dagger",
                    "--data",
                    &f.path("obs"),
                    "--out",
                    out,
                    "--set",
                    "policy.fit.epochs=1",
                    "--set",
                    "dagger.rounds=1",
                    "--set",
                    "dagger.episodes=4",
                ];
                with_force(strings(&v), force)
            },
            other_kind: ("ckpt", "a checkpoint folder"),
        },
        Cmd {
            name: "export",
            flag: "--out",
            writes: Writes::Folder("lerobot"),
            args: |f, out, force| {
                with_force(
                    strings(&["-q", "export", "lerobot", "--data", &f.path("data"), "--out", out]),
                    force,
                )
            },
            other_kind: ("obs", "a dataset folder"),
        },
        Cmd {
            name: "reproduce",
            flag: "--out",
            writes: Writes::Folder("experiment"),
            // `reproduce` continues a folder and has no --force.
            args: |_, out, _| {
                let mut v = strings(&["-q", "reproduce", "grid", "--scale", "quick", "--out", out]);
                v.extend(strings(&common::TINY));
                v
            },
            other_kind: ("ckpt", "a checkpoint folder"),
        },
        Cmd {
            name: "eval",
            flag: "--out",
            writes: Writes::File,
            args: |f, out, force| {
                let v =
                    ["-q", "eval", "--checkpoint", &f.path("ckpt"), "--data", &f.path("data"), "--out", out];
                with_force(strings(&v), force)
            },
            other_kind: ("obs", "is a folder"),
        },
        Cmd {
            name: "plan",
            flag: "--out",
            writes: Writes::File,
            args: |f, out, force| {
                with_force(
                    strings(&["-q", "plan", "--problems", &f.path("problems.json"), "--out", out]),
                    force,
                )
            },
            other_kind: ("data", "is a folder"),
        },
        Cmd {
            name: "problems",
            flag: "--out",
            writes: Writes::File,
            args: |_, out, force| {
                with_force(strings(&["-q", "problems", "--out", out, "--count", "2"]), force)
            },
            other_kind: ("data", "is a folder"),
        },
        Cmd {
            name: "inspect",
            flag: "--png",
            writes: Writes::File,
            args: |f, out, force| {
                with_force(strings(&["inspect", &f.path("data/plan.safetensors"), "--png", out]), force)
            },
            other_kind: ("obs", "is a folder"),
        },
    ]
}

/// How a row runs the command.
enum Stdout {
    /// Captured.
    Piped,
    /// A pipe whose reading end is closed before the command starts.
    Closed,
    /// `/dev/full`.
    Full,
}

fn run(cwd: Option<&Path>, args: &[String], stdout: Stdout) -> Output {
    run_as(cwd, args, stdout, None)
}

/// As [`run`], as the user `uid` where given (and the group of the same number).
fn run_as(cwd: Option<&Path>, args: &[String], stdout: Stdout, uid: Option<u32>) -> Output {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(env!("CARGO_BIN_EXE_pgvl"));
    c.args(args).stdin(Stdio::null()).stderr(Stdio::piped());
    if let Some(uid) = uid {
        c.uid(uid).gid(uid);
    }
    if let Some(d) = cwd {
        c.current_dir(d);
    }
    match stdout {
        Stdout::Piped => c.stdout(Stdio::piped()),
        Stdout::Closed => {
            let (reader, writer) = std::io::pipe().unwrap();
            drop(reader);
            c.stdout(writer)
        }
        Stdout::Full => c.stdout(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap()),
    };
    c.output().unwrap()
}

/// A folder's files, each with its bytes.
type Tree = Vec<(String, Vec<u8>)>;

/// Every file under `dir`, recursively and sorted, with its bytes (a symbolic link: its target).
fn files(dir: &Path) -> Tree {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            let name = p.strip_prefix(dir).unwrap().display().to_string();
            let meta = std::fs::symlink_metadata(&p).unwrap();
            if meta.file_type().is_symlink() {
                v.push((name, std::fs::read_link(&p).unwrap().display().to_string().into_bytes()));
            } else if meta.is_dir() {
                v.push((name + "/", Vec::new()));
                stack.push(p);
            } else {
                v.push((name, std::fs::read(&p).unwrap()));
            }
        }
    }
    v.sort();
    v
}

/// Every file of the fixture and of `scratch`, to compare before and after a row.
fn snapshot(scratch: &Path) -> (Tree, Tree) {
    (files(&Fixture::get().root), files(scratch))
}

/// Asserts exit `code` and, for a failure, one line of stderr holding every one of `needles`.
fn assert_row(row: &str, o: &Output, code: i32, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "{row}: expected exit {code}, stderr: {err}");
    if code == 0 {
        assert!(err.trim().is_empty(), "{row}: expected a quiet run, stderr: {err}");
        return;
    }
    assert_eq!(err.trim_end().lines().count(), 1, "{row}: one line expected, got: {err}");
    for n in needles {
        assert!(err.contains(n), "{row}: stderr should mention `{n}`: {err}");
    }
}

/// The output is there and whole: a folder with its kind's marker, or a non-empty file; and no
/// staging folder or lock is left beside it.
fn assert_complete(row: &str, cmd: &Cmd, out: &Path) {
    match cmd.writes {
        Writes::Folder(kind) => {
            let marker = std::fs::read_to_string(out.join(".pgvl")).unwrap_or_default();
            assert!(marker.contains(&format!("\"{kind}\"")), "{row}: marker {marker:?}");
            assert!(out.join("config.json").is_file(), "{row}: no config.json");
        }
        Writes::File => {
            assert!(std::fs::metadata(out).map(|m| m.len() > 0).unwrap_or(false), "{row}: no output")
        }
    }
    for e in std::fs::read_dir(out.parent().unwrap()).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".partial") && !name.ends_with(".lock"), "{row}: {name} left behind");
    }
}

fn output_name(cmd: &Cmd) -> &'static str {
    match (cmd.writes, cmd.name) {
        (Writes::Folder(_), _) => "out",
        (Writes::File, "inspect") => "out.png",
        (Writes::File, "plan") => "out.jsonl",
        (Writes::File, _) => "out.json",
    }
}

#[test]
fn a_closed_stdout_ends_quietly_with_every_output_written() {
    let f = Fixture::get();
    for cmd in commands() {
        let scratch = tempfile::tempdir().unwrap();
        let out = scratch.path().join(output_name(&cmd));
        let before = files(&f.root);
        let o = run(None, &(cmd.args)(f, out.to_str().unwrap(), false), Stdout::Closed);
        let row = format!("{} × closed stdout", cmd.name);
        assert_row(&row, &o, 0, &[]);
        assert_complete(&row, &cmd, &out);
        assert_eq!(files(&f.root), before, "{row}: the inputs changed");
    }
}

#[test]
fn stdout_on_a_full_device_is_one_line_and_exit_1_after_every_output_is_written() {
    let f = Fixture::get();
    for cmd in commands() {
        let scratch = tempfile::tempdir().unwrap();
        let out = scratch.path().join(output_name(&cmd));
        let before = files(&f.root);
        let o = run(None, &(cmd.args)(f, out.to_str().unwrap(), false), Stdout::Full);
        let row = format!("{} × /dev/full", cmd.name);
        assert_row(&row, &o, 1, &["cannot write to stdout", "every file the command wrote is complete"]);
        assert_complete(&row, &cmd, &out);
        assert_eq!(files(&f.root), before, "{row}: the inputs changed");
    }
}

/// Runs `cmd` with its output at `out` (and `--force`), expecting a refusal naming `needles`,
/// and nothing changed in the fixture or in `scratch`; run as the user `uid` where given.
fn assert_refused(
    cmd: &Cmd,
    cwd: Option<&Path>,
    scratch: &Path,
    out: &Path,
    condition: &str,
    needles: &[&str],
    uid: Option<u32>,
) {
    let f = Fixture::get();
    let before = snapshot(scratch);
    let o = run_as(cwd, &(cmd.args)(f, out.to_str().unwrap(), true), Stdout::Piped, uid);
    let row = format!("{} × {condition}", cmd.name);
    let mut all = vec![cmd.flag];
    all.extend_from_slice(needles);
    assert_row(&row, &o, 2, &all);
    assert_eq!(snapshot(scratch), before, "{row}: files changed");
    assert!(String::from_utf8_lossy(&o.stdout).is_empty(), "{row}: printed {:?}", o.stdout);
}

#[test]
fn a_read_only_output_folder_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let mode = |p: &Path, m: u32| std::fs::set_permissions(p, std::fs::Permissions::from_mode(m)).unwrap();
    for cmd in commands() {
        let scratch = tempfile::tempdir().unwrap();
        let ro = scratch.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        mode(&ro, 0o555);
        // Root ignores permissions: the command then runs as `nobody` (65534), which reads the
        // fixture and the scratch folder but cannot write into `ro`.
        let uid = std::fs::write(ro.join("probe"), b"").is_ok().then_some(65534);
        if uid.is_some() {
            std::fs::remove_file(ro.join("probe")).unwrap();
            mode(scratch.path(), 0o755);
            mode(&Fixture::get().root, 0o755);
        }
        let out = ro.join(output_name(&cmd));
        assert_refused(
            &cmd,
            None,
            scratch.path(),
            &out,
            "read-only folder",
            &["cannot create the lock file", "Permission denied"],
            uid,
        );
        mode(&ro, 0o755);
    }
}

#[test]
fn a_dangling_symbolic_link_is_refused() {
    for cmd in commands() {
        let scratch = tempfile::tempdir().unwrap();
        let out = scratch.path().join(output_name(&cmd));
        std::os::unix::fs::symlink(scratch.path().join("nowhere"), &out).unwrap();
        assert_refused(&cmd, None, scratch.path(), &out, "dangling link", &["dangling"], None);
        assert!(!scratch.path().join("nowhere").exists());
    }
}

#[test]
fn a_folder_pgvl_did_not_write_is_refused_even_with_a_config_json() {
    for cmd in commands() {
        let scratch = tempfile::tempdir().unwrap();
        let out = scratch.path().join("mine");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("config.json"), b"{}").unwrap();
        std::fs::write(out.join("thesis.tex"), b"years of work").unwrap();
        let needle = match cmd.writes {
            Writes::Folder(_) => "pgvl did not write it",
            Writes::File => "is a folder",
        };
        assert_refused(&cmd, None, scratch.path(), &out, "foreign folder", &[needle], None);
    }
}

#[test]
fn a_folder_of_another_pgvl_kind_is_refused_naming_it() {
    let f = Fixture::get();
    for cmd in commands() {
        let scratch = tempfile::tempdir().unwrap();
        let (input, what) = cmd.other_kind;
        let out = PathBuf::from(f.path(input));
        assert_refused(&cmd, None, scratch.path(), &out, "another kind", &[what], None);
    }
}

#[test]
fn the_working_folder_is_refused() {
    for cmd in commands() {
        let scratch = tempfile::tempdir().unwrap();
        let cwd = scratch.path().join("here");
        std::fs::create_dir(&cwd).unwrap();
        let out = cwd.clone();
        assert_refused(&cmd, Some(&cwd), scratch.path(), &out, "working folder", &["working folder"], None);
        assert!(cwd.is_dir(), "{}: the working folder is gone", cmd.name);
    }
}

#[test]
fn printing_commands_end_quietly_on_a_closed_stdout() {
    let f = Fixture::get();
    let rows: Vec<Vec<String>> = vec![
        strings(&["inspect", &f.path("data/plan.safetensors")]),
        strings(&["inspect", &f.path("data/plan.safetensors"), "--json"]),
        strings(&["generate", "grid", "--out", "unused", "--print-config"]),
        strings(&["train", "policy", "--data", &f.path("data"), "--out", "unused", "--print-config"]),
        strings(&["reproduce", "reacher", "--out", "unused", "--print-config"]),
        strings(&["dagger", "--data", &f.path("obs"), "--out", "unused", "--print-config"]),
        strings(&["problems", "--out", "unused", "--print-config"]),
    ];
    for args in rows {
        let scratch = tempfile::tempdir().unwrap();
        let o = run(Some(scratch.path()), &args, Stdout::Closed);
        assert_row(&format!("{args:?} × closed stdout"), &o, 0, &[]);
        assert!(files(scratch.path()).is_empty(), "{args:?} wrote files");
        let o = run(Some(scratch.path()), &args, Stdout::Full);
        assert_row(&format!("{args:?} × /dev/full"), &o, 1, &["cannot write to stdout"]);
    }
}

/// Asserts exit 2 with one line naming every one of `needles`, nothing at `out`, and no staging
/// folder beside it.
fn assert_bad_config(args: &[&str], out: &Path, needles: &[&str]) {
    let o = common::pgvl(args);
    assert_row(&format!("{args:?}"), &o, 2, needles);
    assert!(!out.exists(), "{args:?}: {} was written", out.display());
    let left: Vec<String> = std::fs::read_dir(out.parent().unwrap())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "{args:?}: left {left:?}");
}

#[test]
fn configs_that_cannot_generate_or_train_are_refused_naming_the_key() {
    let f = Fixture::get();
    let scratch = tempfile::tempdir().unwrap();
    let out = scratch.path().join("out");
    let o = out.to_str().unwrap();
    // Obstacles so large that almost no start and goal are free: refused before generating.
    assert_bad_config(
        &["generate", "arm-obstacles", "--out", o, "--set", "reacher.obstacles.radius=[2,3]"],
        &out,
        &["reacher.obstacles", "collision-free"],
    );
    // A hidden layer of no units.
    let data = f.path("data");
    assert_bad_config(
        &["train", "policy", "--data", &data, "--out", o, "--set", "policy.hidden=[128,0]"],
        &out,
        &["policy.hidden", "at least 1"],
    );
    assert_bad_config(
        &["reproduce", "grid", "--scale", "quick", "--out", o, "--set", "policy.policy.hidden=[0]"],
        &out,
        &["policy.policy.hidden", "at least 1"],
    );
    assert_bad_config(
        &["reproduce", "grid", "--scale", "quick", "--out", o, "--set", "visuomotor.latent_hidden=[64,0]"],
        &out,
        &["visuomotor.latent_hidden"],
    );
    assert_bad_config(
        &["train", "image-bc", "--data", &data, "--out", o, "--set", "hidden=[0]"],
        &out,
        &["hidden", "at least 1"],
    );
    // More DAgger rollouts per round than the split has trajectories to start from.
    assert_bad_config(
        &["dagger", "--data", &f.path("obs"), "--out", o, "--set", "dagger.episodes=61"],
        &out,
        &["dagger.episodes = 61", "at most the 60 trajectories"],
    );
}

#[test]
fn shards_whose_config_contradicts_their_data_are_not_merged() {
    let f = Fixture::get();
    let scratch = tempfile::tempdir().unwrap();
    // A copy of shard 1 whose config.json says another seed than its data.
    let fake = scratch.path().join("shard1");
    std::fs::create_dir(&fake).unwrap();
    for e in std::fs::read_dir(f.root.join("shard1")).unwrap().flatten() {
        std::fs::copy(e.path(), fake.join(e.file_name())).unwrap();
    }
    let text = std::fs::read_to_string(fake.join("config.json")).unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    json["seed"] = serde_json::json!(7);
    std::fs::write(fake.join("config.json"), serde_json::to_string_pretty(&json).unwrap()).unwrap();
    let out = scratch.path().join("merged");
    // Shard 0's config.json differs from the fake's: refused as shards of different runs.
    let shard0 = f.path("shard0");
    let (o, fk) = (out.to_str().unwrap(), fake.to_str().unwrap());
    assert_bad_config(&["merge", &shard0, fk, "--out", o], &out, &["config.json differs"]);
    // Alone, the fake's config disagrees with its own data.
    assert_bad_config(&["merge", fk, "--out", o], &out, &["metadata `seed`", "config.json"]);
}

#[test]
fn a_saved_config_json_reproduces_its_run() {
    let f = Fixture::get();
    let scratch = tempfile::tempdir().unwrap();
    let s = |n: &str| scratch.path().join(n).to_str().unwrap().to_string();
    let ok = |a: &[&str]| {
        let o = common::pgvl(a);
        assert!(o.status.success(), "pgvl {a:?}: {}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // A checkpoint's config.json: the same stage config, so the same weights.
    let ckpt_cfg = f.path("ckpt/config.json");
    ok(&["-q", "train", "policy", "--data", &f.path("data"), "--out", &s("again"), "--config", &ckpt_cfg]);
    assert_eq!(
        std::fs::read(scratch.path().join("again/weights.safetensors")).unwrap(),
        std::fs::read(f.root.join("ckpt/weights.safetensors")).unwrap(),
        "a checkpoint retrained from its config.json"
    );
    // A dataset's config.json: the same bytes.
    ok(&["-q", "generate", "grid", "--out", &s("data2"), "--config", &f.path("data/config.json")]);
    for split in ["plan", "demo", "auto", "test"] {
        let name = format!("{split}.safetensors");
        assert_eq!(
            std::fs::read(scratch.path().join("data2").join(&name)).unwrap(),
            std::fs::read(f.root.join("data").join(&name)).unwrap(),
            "{name}"
        );
    }
    // An experiment's config.json: accepted, its scale taken from it, the same resolved config,
    // and a rerun from it into the same folder reproduces the results.
    let exp = s("exp");
    let mut a = vec!["-q", "reproduce", "grid", "--scale", "quick", "--out", &exp];
    a.extend_from_slice(&common::TINY);
    ok(&a);
    a.push("--print-config");
    let printed = ok(&a);
    let saved = format!("{exp}/config.json");
    let again = ok(&["reproduce", "grid", "--out", &exp, "--config", &saved, "--print-config"]);
    assert_eq!(again, printed, "the saved experiment config resolves to the same config");
    let results = std::fs::read(format!("{exp}/results.csv")).unwrap();
    let copy = s("exp-config.json");
    std::fs::copy(&saved, &copy).unwrap();
    let fresh = s("exp2");
    ok(&["-q", "reproduce", "grid", "--out", &fresh, "--config", &copy]);
    assert_eq!(std::fs::read(format!("{fresh}/results.csv")).unwrap(), results, "results.csv");
    // A DAgger run's config.json is its config itself.
    let dag = s("dagger");
    let obs = f.path("obs");
    let d = [
        "-q",
        "dagger",
        "--data",
        &obs,
        "--out",
        &dag,
        "--set",
        "dagger.rounds=1",
        "--set",
        "dagger.episodes=4",
    ];
    ok(&d);
    let printed = ok(&[&d[..], &["--print-config"]].concat());
    let dag_cfg = format!("{dag}/config.json");
    assert_eq!(
        ok(&["dagger", "--data", &obs, "--out", "unused", "--config", &dag_cfg, "--print-config"]),
        printed
    );
}
