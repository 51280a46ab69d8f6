//! The LeRobot v3.0 layout (LeRobot 0.4 and later):
//!
//! ```text
//! OUT/meta/info.json                              codebase_version, fps, features, splits, paths
//! OUT/meta/stats.json                             min, max, mean, std, count, q01..q99 per feature
//! OUT/meta/tasks.parquet                          task (the pandas index), task_index
//! OUT/meta/episodes/chunk-000/file-000.parquet    one row per episode: length, its rows, stats
//! OUT/data/chunk-000/file-000.parquet             one row per frame
//! ```
//!
//! Frame columns: `observation.state` (x), `observation.environment_state` (y), `action` (u), as
//! fixed-size lists of float32; `observation.image` (where the split has images) as
//! `struct<bytes: binary, path: string>` holding a grey PNG, as Hugging Face `datasets` stores an
//! `Image` feature; `timestamp` (float32, `frame_index / fps`), `frame_index`, `episode_index`,
//! `index` (the row) and `task_index` (int64). All frames go into one data file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, ListArray, RecordBatch, StringArray,
    StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema};
use parquet::arrow::ArrowWriter;
use serde_json::{Value, json};

use crate::{Episodes, ExportConfig, ExportError, Result};

/// The LeRobot dataset format version written.
pub const CODEBASE_VERSION: &str = "v3.0";

const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
const QUANTILES: [(&str, f64); 5] =
    [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)];

/// What [`write_lerobot`] wrote.
#[derive(Debug, Clone)]
pub struct LeRobotReport {
    /// Episodes.
    pub episodes: usize,
    /// Frames.
    pub frames: usize,
    /// Every file, relative to the dataset folder.
    pub files: Vec<PathBuf>,
}

/// Writes `src` as a LeRobot v3.0 dataset into the folder `out` (created if missing).
pub fn write_lerobot(src: &Episodes<'_>, cfg: &ExportConfig, out: &Path) -> Result<LeRobotReport> {
    let (dx, du, dy) = src.dims;
    let n = src.offsets.last().copied().unwrap_or(0);
    check(src, cfg, n)?;
    let episodes = src.offsets.len() - 1;
    let mut frame_index = Vec::with_capacity(n);
    let mut episode_index = Vec::with_capacity(n);
    for e in 0..episodes {
        let len = src.offsets[e + 1] - src.offsets[e];
        frame_index.extend(0..len as i64);
        episode_index.extend(std::iter::repeat_n(e as i64, len));
    }
    let timestamp: Vec<f32> = frame_index.iter().map(|&f| f as f32 / cfg.fps as f32).collect();
    let index: Vec<i64> = (0..n as i64).collect();
    let task_index = vec![0i64; n];

    // Features, in the order of the data file's columns.
    let names = |prefix: &str, d: usize| (0..d).map(|i| format!("{prefix}{i}")).collect::<Vec<_>>();
    let mut features = serde_json::Map::new();
    let mut columns: Vec<(String, ArrayRef)> = Vec::new();
    let mut stats = serde_json::Map::new();
    for (key, data, d, prefix) in [
        ("observation.state", src.x, dx, "x"),
        ("observation.environment_state", src.y, dy, "y"),
        ("action", src.u, du, "u"),
    ] {
        features.insert(key.into(), json!({ "dtype": "float32", "shape": [d], "names": names(prefix, d) }));
        columns.push((key.into(), fixed_list(key, data, d)?));
        stats.insert(key.into(), column_stats(data.iter().map(|&v| f64::from(v)), d, n));
    }
    if let Some((pixels, (h, w))) = src.images {
        features.insert(
            "observation.image".into(),
            json!({ "dtype": "image", "shape": [h, w, 1], "names": ["height", "width", "channels"] }),
        );
        columns.push(("observation.image".into(), png_column(pixels, h, w, n)?));
        stats.insert("observation.image".into(), image_stats(pixels, n));
    }
    features.insert("timestamp".into(), json!({ "dtype": "float32", "shape": [1], "names": null }));
    columns.push(("timestamp".into(), Arc::new(Float32Array::from(timestamp.clone()))));
    stats.insert("timestamp".into(), column_stats(timestamp.iter().map(|&v| f64::from(v)), 1, n));
    for (key, data) in [
        ("frame_index", &frame_index),
        ("episode_index", &episode_index),
        ("index", &index),
        ("task_index", &task_index),
    ] {
        features.insert(key.into(), json!({ "dtype": "int64", "shape": [1], "names": null }));
        columns.push((key.into(), Arc::new(Int64Array::from(data.clone()))));
        stats.insert(key.into(), column_stats(data.iter().map(|&v| v as f64), 1, n));
    }

    let mut files = Vec::new();
    let data_file = PathBuf::from("data/chunk-000/file-000.parquet");
    write_parquet(&out.join(&data_file), columns, HashMap::new())?;
    files.push(data_file);

    // One row per episode: where its frames are, and its own statistics of the numeric features.
    let mut ep_cols: Vec<(String, ArrayRef)> = Vec::new();
    let e_idx: Vec<i64> = (0..episodes as i64).collect();
    let (from, to): (Vec<i64>, Vec<i64>) =
        (0..episodes).map(|e| (src.offsets[e] as i64, src.offsets[e + 1] as i64)).unzip();
    let lengths: Vec<i64> = from.iter().zip(&to).map(|(a, b)| b - a).collect();
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for _ in 0..episodes {
        tasks.values().append_value(&cfg.task);
        tasks.append(true);
    }
    ep_cols.push(("episode_index".into(), Arc::new(Int64Array::from(e_idx.clone()))));
    ep_cols.push(("tasks".into(), Arc::new(tasks.finish())));
    ep_cols.push(("length".into(), Arc::new(Int64Array::from(lengths))));
    for key in ["data/chunk_index", "data/file_index"] {
        ep_cols.push((key.into(), Arc::new(Int64Array::from(vec![0i64; episodes]))));
    }
    ep_cols.push(("dataset_from_index".into(), Arc::new(Int64Array::from(from.clone()))));
    ep_cols.push(("dataset_to_index".into(), Arc::new(Int64Array::from(to.clone()))));
    for key in ["meta/episodes/chunk_index", "meta/episodes/file_index"] {
        ep_cols.push((key.into(), Arc::new(Int64Array::from(vec![0i64; episodes]))));
    }
    for (key, data, d) in [
        ("observation.state", src.x, dx),
        ("observation.environment_state", src.y, dy),
        ("action", src.u, du),
    ] {
        let per: Vec<Value> = (0..episodes)
            .map(|e| {
                let rows = &data[from[e] as usize * d..to[e] as usize * d];
                column_stats(rows.iter().map(|&v| f64::from(v)), d, rows.len() / d.max(1))
            })
            .collect();
        for stat in ["min", "max", "mean", "std", "count"] {
            let lists: Vec<Vec<f64>> = per
                .iter()
                .map(|s| {
                    s[stat]
                        .as_array()
                        .map(|a| a.iter().filter_map(Value::as_f64).collect())
                        .unwrap_or_default()
                })
                .collect();
            ep_cols.push((format!("stats/{key}/{stat}"), list_f64(&lists)));
        }
    }
    let episodes_file = PathBuf::from("meta/episodes/chunk-000/file-000.parquet");
    write_parquet(&out.join(&episodes_file), ep_cols, HashMap::new())?;
    files.push(episodes_file);

    // tasks.parquet as pandas writes a frame indexed by `task`, so that `pd.read_parquet` gives
    // LeRobot the index it looks tasks up in.
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{ "name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": { "encoding": "UTF-8" } }],
        "columns": [
            { "name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null },
            { "name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null }
        ],
        "creator": { "library": "pgvl", "version": env!("CARGO_PKG_VERSION") },
        "pandas_version": "2.2.0"
    });
    let tasks_file = PathBuf::from("meta/tasks.parquet");
    write_parquet(
        &out.join(&tasks_file),
        vec![
            ("task_index".into(), Arc::new(Int64Array::from(vec![0i64]))),
            ("task".into(), Arc::new(StringArray::from(vec![cfg.task.as_str()]))),
        ],
        HashMap::from([("pandas".to_string(), pandas.to_string())]),
    )?;
    files.push(tasks_file);

    let info = json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": format!("pgvl-{}", src.world),
        "total_episodes": episodes,
        "total_frames": n,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": cfg.fps,
        "splits": { "train": format!("0:{episodes}") },
        "data_path": DATA_PATH,
        "video_path": null,
        "features": features,
    });
    for (file, value) in [("meta/info.json", info), ("meta/stats.json", Value::Object(stats))] {
        let path = out.join(file);
        let text = serde_json::to_string_pretty(&value).expect("JSON values serialise") + "\n";
        std::fs::write(&path, text).map_err(|source| ExportError::Io { path: path.clone(), source })?;
        files.push(PathBuf::from(file));
    }
    Ok(LeRobotReport { episodes, frames: n, files })
}

fn check(src: &Episodes<'_>, cfg: &ExportConfig, n: usize) -> Result<()> {
    let bad = |reason: String| Err(ExportError::Inconsistent { reason });
    let (dx, du, dy) = src.dims;
    if src.offsets.first() != Some(&0) || src.offsets.windows(2).any(|w| w[1] < w[0]) {
        return bad("episode offsets must rise from 0".into());
    }
    for (name, len, d) in [("x", src.x.len(), dx), ("u", src.u.len(), du), ("y", src.y.len(), dy)] {
        if len != n * d {
            return bad(format!("`{name}` has {len} values, expected {n} rows of {d}"));
        }
    }
    if let Some((pixels, (h, w))) = src.images
        && pixels.len() != n * h * w
    {
        return bad(format!("`image` has {} values, expected {n} images of {h}×{w}", pixels.len()));
    }
    if cfg.fps == 0 {
        return Err(ExportError::InvalidConfig {
            field: "fps",
            value: "0".into(),
            expected: "expected at least 1",
        });
    }
    Ok(())
}

/// `[N, d]` values as a fixed-size list column.
fn fixed_list(column: &str, data: &[f32], d: usize) -> Result<ArrayRef> {
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    let values = Arc::new(Float32Array::from(data.to_vec()));
    let arrow = |source| ExportError::Arrow { column: column.into(), source };
    Ok(Arc::new(FixedSizeListArray::try_new(item, d as i32, values, None).map_err(arrow)?))
}

/// One list of f64 per row.
fn list_f64(rows: &[Vec<f64>]) -> ArrayRef {
    Arc::new(ListArray::from_iter_primitive::<arrow_array::types::Float64Type, _, _>(
        rows.iter().map(|r| Some(r.iter().map(|&v| Some(v)))),
    ))
}

/// Each `h×w` image as a grey PNG in a Hugging Face `Image` struct (`bytes`, `path` null).
fn png_column(pixels: &[u8], h: usize, w: usize, n: usize) -> Result<ArrayRef> {
    let mut encoded = Vec::with_capacity(n);
    for (row, img) in pixels.chunks_exact((h * w).max(1)).take(n).enumerate() {
        let mut buf = Vec::new();
        let png_err = |e: png::EncodingError| ExportError::Png { row, message: e.to_string() };
        let mut enc = png::Encoder::new(&mut buf, w as u32, h as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(png_err)?;
        writer.write_image_data(img).map_err(png_err)?;
        writer.finish().map_err(png_err)?;
        encoded.push(buf);
    }
    let bytes = Arc::new(BinaryArray::from_iter_values(encoded.iter())) as ArrayRef;
    let paths = Arc::new(StringArray::from(vec![None::<&str>; n])) as ArrayRef;
    let fields = Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ]);
    let arrow = |source| ExportError::Arrow { column: "observation.image".into(), source };
    Ok(Arc::new(StructArray::try_new(fields, vec![bytes, paths], None).map_err(arrow)?))
}

/// Per-dimension statistics of `[rows, d]` values, as LeRobot's `stats.json` holds them:
/// `min`, `max`, `mean`, `std` (population), `count` and the quantiles `q01`..`q99` (linear
/// interpolation, numpy's default).
fn column_stats(values: impl Iterator<Item = f64>, d: usize, rows: usize) -> Value {
    let d = d.max(1);
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(rows); d];
    for (i, v) in values.enumerate() {
        cols[i % d].push(v);
    }
    let mut out = serde_json::Map::new();
    let per = |f: &dyn Fn(&[f64]) -> f64| -> Value { json!(cols.iter().map(|c| f(c)).collect::<Vec<_>>()) };
    let mean = |c: &[f64]| if c.is_empty() { 0.0 } else { c.iter().sum::<f64>() / c.len() as f64 };
    out.insert("min".into(), per(&|c| c.iter().copied().fold(f64::INFINITY, f64::min)));
    out.insert("max".into(), per(&|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max)));
    out.insert("mean".into(), per(&mean));
    out.insert(
        "std".into(),
        per(&|c| {
            let m = mean(c);
            if c.is_empty() {
                0.0
            } else {
                (c.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / c.len() as f64).sqrt()
            }
        }),
    );
    out.insert("count".into(), json!([rows]));
    let sorted: Vec<Vec<f64>> = cols
        .into_iter()
        .map(|mut c| {
            c.sort_by(f64::total_cmp);
            c
        })
        .collect();
    for (name, q) in QUANTILES {
        let v: Vec<f64> = sorted
            .iter()
            .map(|c| {
                if c.is_empty() {
                    return 0.0;
                }
                let h = (c.len() - 1) as f64 * q;
                let lo = h.floor() as usize;
                let hi = (lo + 1).min(c.len() - 1);
                c[lo] + (h - lo as f64) * (c[hi] - c[lo])
            })
            .collect();
        out.insert(name.into(), json!(v));
    }
    Value::Object(out)
}

/// LeRobot's image statistics: per channel (one, grey) on values scaled to [0, 1], each shaped
/// `[C, 1, 1]`, and `count` the number of images; from a histogram of the 256 grey levels, so the
/// quantiles are exact (numpy's linear interpolation) in constant memory.
fn image_stats(pixels: &[u8], images: usize) -> Value {
    let mut hist = [0u64; 256];
    for &p in pixels {
        hist[p as usize] += 1;
    }
    let total: u64 = hist.iter().sum();
    let level = |v: usize| v as f64 / 255.0;
    // The k-th smallest value (0-based).
    let nth = |k: u64| {
        let mut seen = 0;
        for (v, &c) in hist.iter().enumerate() {
            seen += c;
            if seen > k {
                return level(v);
            }
        }
        level(255)
    };
    let nested = |v: f64| json!([[[v]]]);
    let mut out = serde_json::Map::new();
    if total == 0 {
        for key in ["min", "max", "mean", "std"].into_iter().chain(QUANTILES.map(|q| q.0)) {
            out.insert(key.into(), nested(0.0));
        }
    } else {
        let mean = hist.iter().enumerate().map(|(v, &c)| level(v) * c as f64).sum::<f64>() / total as f64;
        let var = hist.iter().enumerate().map(|(v, &c)| (level(v) - mean).powi(2) * c as f64).sum::<f64>()
            / total as f64;
        out.insert("min".into(), nested(nth(0)));
        out.insert("max".into(), nested(nth(total - 1)));
        out.insert("mean".into(), nested(mean));
        out.insert("std".into(), nested(var.sqrt()));
        for (name, q) in QUANTILES {
            let h = (total - 1) as f64 * q;
            let lo = h.floor() as u64;
            let (a, b) = (nth(lo), nth((lo + 1).min(total - 1)));
            out.insert(name.into(), nested(a + (h - lo as f64) * (b - a)));
        }
    }
    out.insert("count".into(), json!([images]));
    Value::Object(out)
}

/// Writes `columns` as one parquet file at `path` (its folder created), with `metadata` on the
/// schema.
fn write_parquet(
    path: &Path,
    columns: Vec<(String, ArrayRef)>,
    metadata: HashMap<String, String>,
) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| ExportError::Io { path: dir.to_path_buf(), source })?;
    }
    let fields: Vec<Field> = columns
        .iter()
        .map(|(name, a)| {
            Field::new(name, a.data_type().clone(), a.null_count() > 0 || name == "observation.image")
        })
        .collect();
    let schema = Arc::new(Schema::new(fields).with_metadata(metadata));
    let arrow = |source| ExportError::Arrow { column: path.display().to_string(), source };
    let batch =
        RecordBatch::try_new(schema.clone(), columns.into_iter().map(|(_, a)| a).collect()).map_err(arrow)?;
    let file =
        std::fs::File::create(path).map_err(|source| ExportError::Io { path: path.to_path_buf(), source })?;
    let pq = |source| ExportError::Parquet { path: path.to_path_buf(), source };
    let mut writer = ArrowWriter::try_new(file, schema, None).map_err(pq)?;
    writer.write(&batch).map_err(pq)?;
    writer.close().map_err(pq)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_follow_numpy() {
        // numpy: np.quantile([1, 2, 3, 4], 0.1) == 1.3, std (ddof 0) == 1.118033988749895.
        let s = column_stats([1.0, 10.0, 2.0, 20.0, 3.0, 30.0, 4.0, 40.0].into_iter(), 2, 4);
        assert_eq!(s["min"], json!([1.0, 10.0]));
        assert_eq!(s["max"], json!([4.0, 40.0]));
        assert_eq!(s["mean"], json!([2.5, 25.0]));
        assert!((s["std"][0].as_f64().unwrap() - 1.118033988749895).abs() < 1e-12);
        assert!((s["q10"][0].as_f64().unwrap() - 1.3).abs() < 1e-12);
        assert_eq!(s["count"], json!([4]));
    }

    #[test]
    fn image_statistics_from_the_histogram_equal_the_sorted_values() {
        let pixels: Vec<u8> = (0..1000u32).map(|i| ((i * 37) % 251) as u8).collect();
        let h = image_stats(&pixels, 10);
        let s = column_stats(pixels.iter().map(|&p| f64::from(p) / 255.0), 1, pixels.len());
        for key in ["min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"] {
            let (a, b) = (h[key][0][0][0].as_f64().unwrap(), s[key][0].as_f64().unwrap());
            assert!((a - b).abs() < 1e-12, "{key}: {a} vs {b}");
        }
        assert_eq!(h["count"], json!([10]));
    }
}
