//! A bounded fuzzer for the readers at the boundary: dataset splits and checkpoint folders,
//! mutated at random (bytes flipped, headers edited, files truncated, JSON values replaced by
//! extreme ones, keys removed), must load or fail with an error, never panic or abort. The
//! mutations come from a fixed seed, so a failure repeats; `PGVL_FUZZ_CASES` raises the count.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use pgvl_data::{
    DatasetConfig, EpisodeSplitConfig, GreedyGridExpert, ImageSplitConfig, SplitsConfig, generate_all,
};
use pgvl_learn::*;
use pgvl_world::{GridConfig, GridWorld, SplitMix64};

fn cases() -> u64 {
    std::env::var("PGVL_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(300)
}

fn dataset(dir: &Path) -> PathBuf {
    let cfg = DatasetConfig {
        seed: 3,
        stay_steps: 0,
        splits: SplitsConfig {
            plan: EpisodeSplitConfig { episodes: 40, images: false },
            demo: EpisodeSplitConfig { episodes: 10, images: true },
            auto: ImageSplitConfig { images: 20 },
            test: EpisodeSplitConfig { episodes: 5, images: true },
        },
    };
    let world = GridConfig::default();
    let meta = serde_json::to_string(&world).unwrap();
    std::fs::create_dir_all(dir).unwrap();
    generate_all(&GridWorld::new(world).unwrap(), &GreedyGridExpert, &meta, &cfg, dir, &()).unwrap();
    dir.to_path_buf()
}

/// One random change to a file's bytes. The header (the first `8 + length` bytes) is hit more
/// often than the data: that is where lengths, shapes and offsets live.
fn mutate_bytes(bytes: &mut Vec<u8>, rng: &mut SplitMix64) {
    let header = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().unwrap()) as usize + 8)
        .unwrap_or(8)
        .min(bytes.len());
    let at = |rng: &mut SplitMix64, n: usize| rng.below(n.max(1) as u64) as usize;
    match rng.below(6) {
        0 if !bytes.is_empty() => {
            let i = at(rng, bytes.len());
            bytes[i] ^= 1 << rng.below(8);
        }
        1 if header > 8 => {
            // A digit or a JSON character in the header.
            let i = 8 + at(rng, header - 8);
            bytes[i] = b"0123456789-[],:\"e.9"[at(rng, 19)];
        }
        2 => {
            let n = at(rng, bytes.len());
            bytes.truncate(n);
        }
        3 if header > 8 => {
            // A header digit run replaced by a huge number.
            let i = 8 + at(rng, header - 8);
            if bytes[i].is_ascii_digit() {
                let end = (i..header).find(|&j| !bytes[j].is_ascii_digit()).unwrap_or(header);
                let huge = b"18446744073709551615";
                bytes.splice(i..end, huge.iter().copied());
                let len = (u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize + huge.len())
                    .saturating_sub(end - i);
                bytes[..8].copy_from_slice(&(len as u64).to_le_bytes());
            }
        }
        4 => {
            let n = 8.min(bytes.len());
            bytes[..n].iter_mut().for_each(|b| *b = rng.below(256) as u8);
        }
        _ => {
            let (i, j) = (at(rng, bytes.len()), at(rng, bytes.len()));
            let (i, j) = (i.min(j), i.max(j));
            let copy = bytes[i..j].to_vec();
            bytes.extend(copy);
        }
    }
}

/// One random change to a JSON document: a leaf replaced by an extreme value, or a key removed.
fn mutate_json(v: &mut serde_json::Value, rng: &mut SplitMix64) {
    use serde_json::Value;
    let extremes = || {
        [
            Value::Null,
            0.into(),
            (-1).into(),
            u64::MAX.into(),
            4_000_000_000u64.into(),
            1e300.into(),
            "NaN".into(),
            Value::Array(vec![]),
            serde_json::json!([100000000]),
            serde_json::json!({}),
            true.into(),
        ]
    };
    let mut node = v;
    loop {
        let children = match node {
            Value::Object(m) if !m.is_empty() => m.len(),
            Value::Array(a) if !a.is_empty() => a.len(),
            _ => 0,
        };
        if children == 0 || rng.below(4) == 0 {
            let e = extremes();
            *node = e[rng.below(e.len() as u64) as usize].clone();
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

/// Runs `f`, failing the test with `what` if it panics.
fn no_panic<T>(what: &str, f: impl FnOnce() -> T) {
    if catch_unwind(AssertUnwindSafe(f)).is_err() {
        panic!("panicked on {what}");
    }
}

#[test]
fn mutated_dataset_splits_load_or_fail_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(&tmp.path().join("data"));
    let mut rng = SplitMix64::new(11);
    for split in ["plan", "demo", "test", "auto"] {
        let original = std::fs::read(data.join(format!("{split}.safetensors"))).unwrap();
        for case in 0..cases() {
            let mut bytes = original.clone();
            for _ in 0..=rng.below(3) {
                mutate_bytes(&mut bytes, &mut rng);
            }
            let path = tmp.path().join(format!("{split}-{case}.safetensors"));
            std::fs::write(&path, &bytes).unwrap();
            no_panic(&format!("{split} case {case}"), || {
                let _ = EpisodeSet::load(&path, false);
                let _ = EpisodeSet::load(&path, true);
                let _ = ImageSet::load(&path);
                if let Ok(f) = pgvl_data::SafetensorsFile::open(&path) {
                    let _ = pgvl_data::inspect(&f);
                }
            });
            std::fs::remove_file(&path).unwrap();
        }
    }
}

#[test]
fn mutated_checkpoints_open_and_act_or_fail_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(&tmp.path().join("data"));
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false).unwrap();
    let cfg = PolicyTrainConfig {
        policy: PolicyConfig { hidden: vec![8], head: Head::Classification, ..PolicyConfig::default() },
        fit: FitConfig { epochs: 1, ..FitConfig::default() },
    };
    let good = train_policy(&plan, &cfg, StageDir::new(&tmp.path().join("policy"))).unwrap().dir;
    let mut rng = SplitMix64::new(12);
    let files = ["config.json", "normalization.json", "weights.safetensors"];
    for case in 0..cases() {
        let dir = tmp.path().join(format!("ck-{case}"));
        std::fs::create_dir_all(&dir).unwrap();
        for f in files {
            std::fs::copy(good.join(f), dir.join(f)).unwrap();
        }
        let file = files[rng.below(3) as usize];
        let path = dir.join(file);
        if file.ends_with(".json") {
            let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
            for _ in 0..=rng.below(2) {
                mutate_json(&mut v, &mut rng);
            }
            std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
        } else {
            let mut bytes = std::fs::read(&path).unwrap();
            mutate_bytes(&mut bytes, &mut rng);
            std::fs::write(&path, bytes).unwrap();
        }
        no_panic(&format!("checkpoint case {case} ({file})"), || {
            if let Ok(ck) = Checkpoint::open(&dir)
                && let Ok(policy) = MpPolicy::load(&ck)
            {
                let n = 3;
                let _ = policy.act(&plan.x[..n * plan.dx], &plan.y[..n * plan.dy]);
            }
        });
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
