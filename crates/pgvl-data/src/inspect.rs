//! `pgvl inspect`: what a dataset file holds, in numbers a person can check.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use serde::Serialize;

use crate::{DataError, Result, SafetensorsFile};

/// Summary statistics of one tensor.
#[derive(Debug, Clone, Serialize)]
pub struct TensorSummary {
    /// The tensor's name.
    pub name: String,
    /// Its safetensors dtype.
    pub dtype: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Smallest element (None for empty tensors or unsupported dtypes).
    pub min: Option<f64>,
    /// Largest element.
    pub max: Option<f64>,
    /// Mean of the elements.
    pub mean: Option<f64>,
    /// Standard deviation of the elements.
    pub std: Option<f64>,
    /// For u8 tensors with at most 8 distinct values: each value and its share of elements.
    pub values: Option<Vec<(u8, f64)>>,
}

/// The episode structure read from `episode_offsets`.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeSummary {
    /// Number of episodes.
    pub episodes: usize,
    /// Number of steps.
    pub steps: usize,
    /// Shortest episode.
    pub len_min: usize,
    /// 10th percentile of episode lengths.
    pub len_p10: usize,
    /// Median length.
    pub len_median: usize,
    /// 90th percentile.
    pub len_p90: usize,
    /// Longest episode.
    pub len_max: usize,
    /// Mean length.
    pub len_mean: f64,
}

/// Everything `pgvl inspect` prints.
#[derive(Debug, Clone, Serialize)]
pub struct InspectReport {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: usize,
    /// The `__metadata__` map.
    pub metadata: BTreeMap<String, String>,
    /// One summary per tensor, by name.
    pub tensors: Vec<TensorSummary>,
    /// The episodes, where the file has `episode_offsets`.
    pub episodes: Option<EpisodeSummary>,
}

#[derive(Default)]
struct Moments {
    n: u64,
    min: f64,
    max: f64,
    sum: f64,
    sum_sq: f64,
}

impl Moments {
    fn push(&mut self, v: f64) {
        if self.n == 0 {
            (self.min, self.max) = (v, v);
        }
        self.n += 1;
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        self.sum += v;
        self.sum_sq += v * v;
    }

    fn finish(
        self,
        name: &str,
        dtype: &str,
        shape: &[usize],
        values: Option<Vec<(u8, f64)>>,
    ) -> TensorSummary {
        let some = |v| (self.n > 0).then_some(v);
        let mean = self.sum / self.n.max(1) as f64;
        let var = (self.sum_sq / self.n.max(1) as f64 - mean * mean).max(0.0);
        TensorSummary {
            name: name.into(),
            dtype: dtype.into(),
            shape: shape.to_vec(),
            min: some(self.min),
            max: some(self.max),
            mean: some(mean),
            std: some(var.sqrt()),
            values,
        }
    }
}

fn summarise(file: &SafetensorsFile, info: &crate::TensorInfo) -> TensorSummary {
    let raw = file.raw(info);
    let mut m = Moments::default();
    let mut values = None;
    match info.dtype.as_str() {
        "F32" => raw.chunks_exact(4).for_each(|c| m.push(f32::from_le_bytes(c.try_into().unwrap()).into())),
        "I64" => raw.chunks_exact(8).for_each(|c| m.push(i64::from_le_bytes(c.try_into().unwrap()) as f64)),
        "U8" => {
            // A histogram is both faster than per-element sums and gives the distinct values.
            let mut hist = [0u64; 256];
            raw.iter().for_each(|&b| hist[b as usize] += 1);
            let total = raw.len().max(1) as f64;
            let distinct: Vec<(u8, f64)> = (0..=255u8)
                .filter(|&v| hist[v as usize] > 0)
                .map(|v| (v, hist[v as usize] as f64 / total))
                .collect();
            if distinct.len() <= 8 {
                values = Some(distinct);
            }
            for (v, &count) in hist.iter().enumerate().filter(|(_, c)| **c > 0) {
                let v = v as f64;
                if m.n == 0 {
                    (m.min, m.max) = (v, v);
                }
                m.n += count;
                m.min = m.min.min(v);
                m.max = m.max.max(v);
                m.sum += v * count as f64;
                m.sum_sq += v * v * count as f64;
            }
        }
        _ => {}
    }
    m.finish(&info.name, &info.dtype, &info.shape, values)
}

/// The episode structure of `file`, checked against its step count, or None without
/// `episode_offsets`.
fn episodes(file: &SafetensorsFile) -> Result<Option<EpisodeSummary>> {
    if file.info("episode_offsets").is_none() {
        return Ok(None);
    }
    let (_, offsets) = file.i64("episode_offsets")?;
    let bad = |found: String| DataError::BadTensor {
        path: file.path().to_path_buf(),
        name: "episode_offsets".into(),
        expected: "non-decreasing offsets from 0 to the number of steps".into(),
        found,
    };
    let steps = file.info("x").map(|i| i.shape.first().copied().unwrap_or(0));
    if offsets.first() != Some(&0) {
        return Err(bad(format!("first offset {:?}", offsets.first())));
    }
    if let (Some(n), Some(&last)) = (steps, offsets.last())
        && last != n as i64
    {
        return Err(bad(format!("last offset {last} with {n} steps in `x`")));
    }
    let mut lens = Vec::with_capacity(offsets.len().saturating_sub(1));
    for w in offsets.windows(2) {
        if w[1] < w[0] {
            return Err(bad(format!("offset {} after {}", w[1], w[0])));
        }
        lens.push((w[1] - w[0]) as usize);
    }
    if lens.is_empty() {
        return Ok(Some(EpisodeSummary {
            episodes: 0,
            steps: 0,
            len_min: 0,
            len_p10: 0,
            len_median: 0,
            len_p90: 0,
            len_max: 0,
            len_mean: 0.0,
        }));
    }
    let total: usize = lens.iter().sum();
    let mut sorted = lens.clone();
    sorted.sort_unstable();
    let q = |p: f64| sorted[((sorted.len() - 1) as f64 * p).round() as usize];
    Ok(Some(EpisodeSummary {
        episodes: lens.len(),
        steps: total,
        len_min: sorted[0],
        len_p10: q(0.1),
        len_median: q(0.5),
        len_p90: q(0.9),
        len_max: *sorted.last().unwrap(),
        len_mean: total as f64 / lens.len() as f64,
    }))
}

/// Summarises every tensor, the metadata and the episode structure of a dataset file.
pub fn inspect(file: &SafetensorsFile) -> Result<InspectReport> {
    Ok(InspectReport {
        path: file.path().to_path_buf(),
        bytes: file.len_bytes(),
        metadata: file.metadata().clone(),
        tensors: file.tensors().iter().map(|t| summarise(file, t)).collect(),
        episodes: episodes(file)?,
    })
}

fn num(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(v) if v.fract() == 0.0 && v.abs() < 1e12 => format!("{v:.0}"),
        Some(v) => format!("{v:.4}"),
    }
}

impl fmt::Display for InspectReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "file      {} ({:.1} MB)", self.path.display(), self.bytes as f64 / 1e6)?;
        writeln!(f, "metadata")?;
        for (k, v) in &self.metadata {
            writeln!(f, "  {k:<15} {v}")?;
        }
        writeln!(f, "tensors")?;
        writeln!(
            f,
            "  {:<16} {:<5} {:<16} {:>10} {:>10} {:>10} {:>10}",
            "name", "dtype", "shape", "min", "max", "mean", "std"
        )?;
        for t in &self.tensors {
            let shape = format!("{:?}", t.shape).replace(' ', "");
            writeln!(
                f,
                "  {:<16} {:<5} {:<16} {:>10} {:>10} {:>10} {:>10}",
                t.name,
                t.dtype,
                shape,
                num(t.min),
                num(t.max),
                num(t.mean),
                num(t.std)
            )?;
            if let Some(values) = &t.values {
                let shares: Vec<String> =
                    values.iter().map(|(v, s)| format!("{v}: {:.2}%", s * 100.0)).collect();
                writeln!(f, "  {:<16} values {}", "", shares.join(", "))?;
            }
        }
        match &self.episodes {
            Some(e) => write!(
                f,
                "episodes  {} episodes, {} steps; length min {} / p10 {} / median {} / mean {:.2} / p90 {} / max {}",
                e.episodes, e.steps, e.len_min, e.len_p10, e.len_median, e.len_mean, e.len_p90, e.len_max
            ),
            None => write!(f, "episodes  none (no `episode_offsets` tensor)"),
        }
    }
}
