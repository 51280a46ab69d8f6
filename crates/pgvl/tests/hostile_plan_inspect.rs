//! Hostile input to `pgvl plan`, `pgvl problems` and `pgvl inspect --png`: out-of-range time
//! limits, motion resolutions, run and polish counts, problem sets that cannot be drawn, frames
//! of the wrong size and coordinates far off the frame. Each gets exit code 2 and a one-line
//! error naming the flag, key or file (or, for a problem that cannot be attempted, an `error`
//! in its output line), or is drawn or planned within its time limit; never a panic, an abort
//! or a hang (each run is killed after [`GUARD`], failing the test).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

mod common;

use common::{Data, Tensors, assert_bad};

/// A run still going after this long counts as a hang.
const GUARD: Duration = Duration::from_secs(20);

/// What a guarded run of the binary gave.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    took: Duration,
}

/// Runs `pgvl -q args`, killing it (and failing) when it runs past [`GUARD`].
fn pgvl(args: &[&str]) -> Run {
    let t0 = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pgvl"))
        .arg("-q")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run pgvl");
    // Read both pipes on their own threads, so that a chatty child never blocks on them.
    let drain = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = pipe.read_to_string(&mut s);
            s
        })
    };
    let out = drain(Box::new(child.stdout.take().unwrap()));
    let err = drain(Box::new(child.stderr.take().unwrap()));
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if t0.elapsed() > GUARD {
            let _ = child.kill();
            let _ = child.wait();
            panic!("pgvl {args:?} ran past {GUARD:?}: a hang");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Run { code: status.code(), stdout: out.join().unwrap(), stderr: err.join().unwrap(), took: t0.elapsed() }
}

/// Asserts success; returns the run.
fn assert_ok(args: &[&str]) -> Run {
    let r = pgvl(args);
    assert_eq!(r.code, Some(0), "pgvl {args:?} failed: {}", r.stderr);
    r
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A generated set of `count` arm problems in `dir`, as JSON.
fn problems(dir: &Path, count: usize) -> (PathBuf, Value) {
    let path = dir.join(format!("problems-{count}.json"));
    assert_ok(&["problems", "--out", s(&path), "--count", &count.to_string(), "--seed", "2", "--force"]);
    let set = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    (path, set)
}

/// Writes `set` to `dir/name`.
fn write_json(dir: &Path, name: &str, set: &Value) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_vec(set).unwrap()).unwrap();
    path
}

/// The output lines of `pgvl plan`.
fn lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn plan_time_limits_out_of_range_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (p, _) = problems(tmp.path(), 2);
    let out = tmp.path().join("out.jsonl");
    for limit in ["1e20", "1e300", "inf", "NaN", "0", "86401"] {
        assert_bad(
            &["plan", "--problems", s(&p), "--out", s(&out), "--time-limit", limit],
            &["--time-limit", "at most 86400"],
        );
        assert!(!out.exists());
    }
    assert_ok(&["plan", "--problems", s(&p), "--out", s(&out), "--time-limit", "86400"]);
    assert!(lines(&out).iter().all(|l| l["solved"] == true));
}

#[test]
fn motion_resolutions_too_fine_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, mut set) = problems(tmp.path(), 1);
    let out = tmp.path().join("out.jsonl");
    for resolution in [1e-300, 1e-9, 0.0, -0.02] {
        set["motion_resolution"] = json!(resolution);
        let p = write_json(tmp.path(), "fine.json", &set);
        assert_bad(
            &["plan", "--problems", s(&p), "--out", s(&out), "--time-limit", "1", "--checker", "scalar"],
            &["fine.json", "motion_resolution", "expected a number >="],
        );
    }
    let q = tmp.path().join("q.json");
    assert_bad(
        &["problems", "--out", s(&q), "--count", "1", "--set", "motion_resolution=1e-300"],
        &["motion_resolution", "1e-300"],
    );
    assert!(!q.exists());
}

#[test]
fn huge_runs_and_polish_stop_at_the_time_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let (p, _) = problems(tmp.path(), 1);
    let out = tmp.path().join("out.jsonl");
    for extra in
        [&["--runs", "1000000000"][..], &["--polish", "1000000000"], &["--shortest", "--runs", "1000000000"]]
    {
        let mut args = vec!["plan", "--problems", s(&p), "--out", s(&out), "--force", "--time-limit", "0.3"];
        args.extend_from_slice(extra);
        let r = assert_ok(&args);
        assert!(r.took < Duration::from_secs(10), "{extra:?} took {:?}", r.took);
        let l = lines(&out);
        assert_eq!(l[0]["solved"], true, "{extra:?}: the path found so far is kept: {}", l[0]);
        let ms = l[0]["time_ms"].as_f64().unwrap();
        assert!(ms < 3000.0, "{extra:?}: time_ms {ms} far past the 300 ms limit");
    }
    for range in ["NaN", "0", "inf"] {
        assert_bad(
            &["plan", "--problems", s(&p), "--out", s(&out), "--force", "--range", range],
            &["--range"],
        );
    }
    // A tiny range makes connections of countless steps: they stop at the limit too.
    let r = assert_ok(&[
        "plan",
        "--problems",
        s(&p),
        "--out",
        s(&out),
        "--force",
        "--time-limit",
        "0.3",
        "--range",
        "1e-12",
    ]);
    assert!(r.took < Duration::from_secs(10), "a tiny range took {:?}", r.took);
}

#[test]
fn problem_sets_whose_circles_cannot_fit_fail_naming_the_settings() {
    let tmp = tempfile::tempdir().unwrap();
    let q = tmp.path().join("q.json");
    let q = s(&q);
    // Circles covering the whole reach: no valid start or goal.
    assert_bad(
        &["problems", "--out", q, "--count", "1", "--set", "radius=[3.0, 3.0]", "--set", "obstacles=[5, 5]"],
        &["obstacles = [5, 5]", "radius = [3.0, 3.0]", "draws"],
    );
    // Circles beyond the reach: the straight motion is never blocked.
    assert_bad(
        &["problems", "--out", q, "--count", "1", "--set", "distance=[1.5, 2.0]"],
        &["distance = [1.5, 2.0]"],
    );
    assert_bad(
        &["problems", "--out", q, "--count", "1", "--set", "obstacles=[100000, 100000]"],
        &["obstacles"],
    );
    assert!(!Path::new(q).exists());
}

#[test]
fn problem_counts_too_large_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let q = tmp.path().join("q.json");
    assert_bad(
        &["problems", "--out", s(&q), "--count", "1000000000000"],
        &["--count 1000000000000", "at most"],
    );
    assert_bad(&["problems", "--out", s(&q), "--set", "count=1000000000000"], &["count = 1000000000000"]);
    assert!(!q.exists());
}

#[test]
fn problems_that_cannot_be_attempted_get_errors_of_their_own() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, set) = problems(tmp.path(), 1);
    let good = set["problems"][0].clone();
    let with = |key: &str, value: Value| {
        let mut p = good.clone();
        p[key] = value;
        p
    };
    let hostile = [
        with("start", json!([0.0, 0.0])),
        with("goal", json!([])),
        with("obstacles", json!([[0.0, 0.0, -1.0]])),
        with("obstacles", json!([[1e300, 1e300, 1e300]])),
        with("start", json!([1e300, 0.0, 0.0])),
        with("obstacles", json!([[1.0, 2.0]])),
        good.clone(),
    ];
    let mut file = set.clone();
    file["problems"] = json!(hostile.iter().enumerate().map(|(i, p)| with_id(p, i)).collect::<Vec<_>>());
    let p = write_json(tmp.path(), "hostile.json", &file);
    let out = tmp.path().join("out.jsonl");
    assert_ok(&["plan", "--problems", s(&p), "--out", s(&out), "--shortest", "--time-limit", "2"]);
    let l = lines(&out);
    assert_eq!(l.len(), hostile.len());
    for (i, r) in l.iter().enumerate() {
        if [0, 1, 2, 4, 5].contains(&i) {
            assert!(r["error"].is_string() && r["solved"] == false, "problem {i}: {r}");
        } else {
            assert!(r.get("error").is_none() && r["solved"] == true, "problem {i}: {r}");
        }
    }
    // A malformed robot fails the file, naming the key.
    let robot = |key: &str, value: Value| {
        let mut f = set.clone();
        f["robot"][key] = value;
        write_json(tmp.path(), "robot.json", &f)
    };
    let run = |p: &Path, extra: &[&str]| {
        let mut args = vec!["plan", "--problems", s(p), "--out", s(&out), "--force"];
        args.extend_from_slice(extra);
        args.iter().map(|a| a.to_string()).collect::<Vec<_>>()
    };
    let bad = |p: PathBuf, extra: &[&str], needles: &[&str]| {
        let args = run(&p, extra);
        assert_bad(&args.iter().map(String::as_str).collect::<Vec<_>>(), needles);
    };
    bad(robot("link_lengths", json!([])), &[], &["robot.json", "link_lengths"]);
    bad(robot("link_radius", json!(-1.0)), &[], &["robot.json", "link_radius"]);
    bad(robot("joint_limits", json!(vec![[-1e300, 1e300]; 3])), &[], &["robot.json", "joint_limits"]);
    // A lattice over many joints has too many neighbours per point.
    let mut many = set.clone();
    many["robot"]["link_lengths"] = json!(vec![0.1; 21]);
    many["robot"]["joint_limits"] = json!(vec![[-3.0, 3.0]; 21]);
    let (start, goal) = (vec![0.0; 21], vec![0.5; 21]);
    many["problems"] = json!([{"id": 0, "obstacles": [], "start": start, "goal": goal}]);
    bad(write_json(tmp.path(), "many.json", &many), &["--lattice", "100"], &["--lattice", "21 joints"]);
}

fn with_id(p: &Value, id: usize) -> Value {
    let mut p = p.clone();
    p["id"] = json!(id);
    p
}

impl Tensors {
    /// Keeps the top-left `size` × `size` pixels of every image.
    fn crop_images(&mut self, size: usize) {
        let (shape, Data::U8(v)) = self.tensors.get_mut("image").unwrap() else { panic!("image is u8") };
        let (n, h, w) = (shape[0], shape[1], shape[2]);
        let mut cropped = Vec::with_capacity(n * size * size);
        for i in 0..n {
            for r in 0..size {
                cropped.extend_from_slice(&v[(i * h + r) * w..(i * h + r) * w + size]);
            }
        }
        *shape = vec![n, size, size];
        *v = cropped;
    }

    fn x_mut(&mut self) -> &mut Vec<f32> {
        match self.tensors.get_mut("x").unwrap() {
            (_, Data::F32(v)) => v,
            _ => panic!("x is f32"),
        }
    }
}

/// A small grid dataset in `dir/data`.
fn dataset(dir: &Path) -> PathBuf {
    let data = dir.join("data");
    assert_ok(&[
        "generate",
        "grid",
        "--out",
        s(&data),
        "--set",
        "splits.plan.episodes=20",
        "--set",
        "splits.demo.episodes=10",
        "--set",
        "splits.test.episodes=5",
        "--set",
        "splits.auto.images=10",
    ]);
    data
}

#[test]
fn contact_sheets_of_frames_of_the_wrong_size_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(tmp.path());
    let png = tmp.path().join("sheet.png");
    for split in ["test", "auto"] {
        let mut f = Tensors::read(&data.join(format!("{split}.safetensors")));
        f.crop_images(16);
        let small = tmp.path().join(format!("{split}16.safetensors"));
        f.write(&small);
        assert_bad(
            &["inspect", s(&small), "--png", s(&png)],
            &[&format!("{split}16.safetensors"), "image", "[N, 32, 32]", "16, 16]"],
        );
        assert!(!png.exists());
    }
    // No image to draw at all.
    let mut f = Tensors::read(&data.join("auto.safetensors"));
    f.tensors.insert("image".into(), (vec![0, 32, 32], Data::U8(vec![])));
    let empty = tmp.path().join("empty.safetensors");
    f.write(&empty);
    assert_bad(&["inspect", s(&empty), "--png", s(&png)], &["empty.safetensors", "image"]);
    // Frames so large that the sheet would take gigabytes (rendered: the plan split has none).
    let mut f = Tensors::read(&data.join("plan.safetensors"));
    f.meta.insert("world_config".into(), r#"{"size":4096,"square":5,"margin":2}"#.into());
    let huge = tmp.path().join("huge.safetensors");
    f.write(&huge);
    assert_bad(&["inspect", s(&huge), "--png", s(&png)], &["--tiles 16", "4096×4096"]);
    assert!(!png.exists());
    // Offsets past the steps.
    let mut f = Tensors::read(&data.join("test.safetensors"));
    if let (_, Data::I64(o)) = f.tensors.get_mut("episode_offsets").unwrap() {
        *o.last_mut().unwrap() = 1 << 40;
    }
    let offsets = tmp.path().join("offsets.safetensors");
    f.write(&offsets);
    assert_bad(&["inspect", s(&offsets), "--png", s(&png)], &["offsets.safetensors", "episode_offsets"]);
}

#[test]
fn contact_sheets_skip_coordinates_off_the_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(tmp.path());
    let mut f = Tensors::read(&data.join("test.safetensors"));
    let x = f.x_mut();
    let last = x.len() - 2;
    for (i, v) in [(0, 1e30), (1, f32::NAN), (2, f32::INFINITY), (5, -1e30), (last, f32::MAX)] {
        x[i] = v;
    }
    let far = tmp.path().join("far.safetensors");
    f.write(&far);
    let png = tmp.path().join("far.png");
    let r = assert_ok(&["inspect", s(&far), "--png", s(&png)]);
    assert!(r.stdout.contains("contact sheet"), "{}", r.stdout);
    assert!(std::fs::metadata(&png).unwrap().len() > 0);
    // Every step far off: still drawn, and quickly.
    let mut f = Tensors::read(&data.join("test.safetensors"));
    f.x_mut().iter_mut().for_each(|v| *v = 1e30);
    f.write(&far);
    let r = assert_ok(&["inspect", s(&far), "--png", s(&png), "--force"]);
    assert!(r.took < Duration::from_secs(10), "took {:?}", r.took);
    // A rendered frame (no images in the plan split) of a state the world refuses: exit 2.
    let mut f = Tensors::read(&data.join("plan.safetensors"));
    f.x_mut()[0] = 1e30;
    let plan = tmp.path().join("plan-far.safetensors");
    f.write(&plan);
    assert_bad(&["inspect", s(&plan), "--png", s(&png), "--force"], &["plan-far.safetensors", "`x`"]);
}

/// One random change to a JSON document: a leaf replaced by an extreme value, or a key removed.
fn mutate_json(v: &mut Value, rng: &mut pgvl_world::SplitMix64) {
    let extremes = [
        Value::Null,
        json!(0),
        json!(-1),
        json!(u64::MAX),
        json!(1e300),
        json!(-1e300),
        json!(1e-300),
        json!("NaN"),
        json!([]),
        json!([1e300, 1e300, 1e300]),
        json!({}),
        json!(true),
    ];
    let mut node = v;
    loop {
        let children = match node {
            Value::Object(m) => m.len(),
            Value::Array(a) => a.len(),
            _ => 0,
        };
        if children == 0 || rng.below(4) == 0 {
            *node = extremes[rng.below(extremes.len() as u64) as usize].clone();
            return;
        }
        let k = rng.below(children as u64) as usize;
        if rng.below(8) == 0
            && let Value::Object(m) = node
        {
            let key = m.keys().nth(k).unwrap().clone();
            m.remove(&key);
            return;
        }
        node = match node {
            Value::Object(m) => m.values_mut().nth(k).unwrap(),
            Value::Array(a) => &mut a[k],
            _ => unreachable!(),
        };
    }
}

/// A bounded, seeded fuzzer for problem files: each mutated file is planned (exit 0, with an
/// `error` line for a problem that cannot be attempted) or refused (exit 2, one line), within
/// the time limit; never a panic, an abort or a hang. `PGVL_FUZZ_CASES` raises the count.
#[test]
fn mutated_problem_files_plan_or_fail_cleanly() {
    let cases: u64 = std::env::var("PGVL_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(120);
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good.json");
    let r = pgvl(&["problems", "--out", good.to_str().unwrap(), "--count", "3"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let original: Value = serde_json::from_str(&std::fs::read_to_string(&good).unwrap()).unwrap();
    let mut rng = pgvl_world::SplitMix64::new(21);
    for case in 0..cases {
        let mut v = original.clone();
        for _ in 0..=rng.below(3) {
            mutate_json(&mut v, &mut rng);
        }
        let file = tmp.path().join(format!("p{case}.json"));
        std::fs::write(&file, serde_json::to_vec(&v).unwrap()).unwrap();
        let out = tmp.path().join(format!("p{case}.jsonl"));
        let args = [
            "plan",
            "--problems",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--time-limit",
            "0.5",
        ];
        let r = pgvl(&args);
        match r.code {
            Some(0) => {}
            Some(2) => assert_eq!(r.stderr.trim_end().lines().count(), 1, "case {case}: {}", r.stderr),
            other => {
                panic!("case {case}: exit {other:?}: {}\n{}", r.stderr, serde_json::to_string(&v).unwrap())
            }
        }
    }
}
