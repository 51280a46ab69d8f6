//! The learning stages' view of the datasets: columns in memory, trajectory-level splits and
//! normalisation statistics.

use std::path::{Path, PathBuf};

use pgvl_data::SafetensorsFile;
use pgvl_world::SplitMix64;
use serde::{Deserialize, Serialize};

use crate::{LearnError, Result};

/// An episode split (`plan`, `demo` or `test`) loaded into memory.
#[derive(Debug, Clone)]
pub struct EpisodeSet {
    /// The file it came from.
    pub path: PathBuf,
    /// The world's name (`grid`).
    pub world: String,
    /// The world's parameters as JSON, from the file's metadata.
    pub world_config: String,
    /// Length of x.
    pub dx: usize,
    /// Length of u.
    pub du: usize,
    /// Length of y.
    pub dy: usize,
    /// Robot states, [N, dx].
    pub x: Vec<f32>,
    /// Expert actions, [N, du].
    pub u: Vec<f32>,
    /// Environment states, [N, dy].
    pub y: Vec<f32>,
    /// Images, [N, H, W], where loaded.
    pub image: Option<Vec<u8>>,
    /// Image height and width (from the file's image tensor, or 0 without one).
    pub image_hw: (usize, usize),
    /// Episode boundaries, [E + 1].
    pub offsets: Vec<usize>,
    /// Whether the world's actions are discrete (from its [`pgvl_world::WorldSpec`]).
    pub discrete_actions: bool,
}

fn mismatch(path: &Path, reason: impl Into<String>) -> LearnError {
    LearnError::DatasetMismatch { path: path.to_path_buf(), reason: reason.into() }
}

/// The world a file's metadata names, or an error naming the metadata key.
fn world_of(path: &Path, world: &str, world_config: &str) -> Result<pgvl_world::AnyWorld> {
    pgvl_world::AnyWorld::from_meta(world, world_config)
        .map_err(|e| mismatch(path, format!("metadata `world`/`world_config`: {e}")))
}

/// The shapes of the world a file's metadata names, or an error naming the metadata key.
fn world_spec(path: &Path, world: &str, world_config: &str) -> Result<pgvl_world::WorldSpec> {
    use pgvl_world::World;
    world_of(path, world, world_config).map(|w| w.spec())
}

/// The first few values of a list, for error messages.
fn preview(v: &[i64]) -> String {
    let head: Vec<String> = v.iter().take(6).map(i64::to_string).collect();
    if v.len() > 6 {
        format!("[{}, .. {} in all]", head.join(", "), v.len())
    } else {
        format!("[{}]", head.join(", "))
    }
}

fn rows(path: &Path, name: &str, shape: &[usize]) -> Result<(usize, usize)> {
    match shape {
        [n, d] => Ok((*n, *d)),
        _ => Err(mismatch(path, format!("tensor `{name}` has shape {shape:?}, expected [N, d]"))),
    }
}

/// Refuses one shard of a sharded generation (it holds only some episodes).
fn check_whole(file: &SafetensorsFile) -> Result<()> {
    if let Some(shard) = file.metadata().get(pgvl_data::SHARD) {
        return Err(pgvl_data::DataError::BadMetadata {
            path: file.path().to_path_buf(),
            key: pgvl_data::SHARD.into(),
            reason: format!(
                "`{shard}`: one shard of a sharded generation; join the shards with `pgvl merge` first"
            ),
        }
        .into());
    }
    Ok(())
}

impl EpisodeSet {
    /// Loads an episode split; `need_images` makes a missing `image` tensor an error.
    pub fn load(path: &Path, need_images: bool) -> Result<Self> {
        Self::from_file(&SafetensorsFile::open(path)?, need_images)
    }

    /// [`EpisodeSet::load`] of a file already read.
    pub fn from_file(file: &SafetensorsFile, need_images: bool) -> Result<Self> {
        check_whole(file)?;
        let path = file.path();
        let (xs, x) = file.f32("x")?;
        let (us, u) = file.f32("u")?;
        let (ys, y) = file.f32("y")?;
        let (n, dx) = rows(path, "x", &xs)?;
        let (nu, du) = rows(path, "u", &us)?;
        let (ny, dy) = rows(path, "y", &ys)?;
        if nu != n || ny != n {
            return Err(mismatch(path, format!("x, u and y have {n}, {nu} and {ny} rows")));
        }
        let (os, offsets) = file.i64("episode_offsets")?;
        if os.len() != 1 || offsets.len() < 2 {
            return Err(mismatch(
                path,
                format!("episode_offsets has shape {os:?}, expected [E + 1] with E >= 1"),
            ));
        }
        if offsets[0] != 0 || offsets.last() != Some(&(n as i64)) || offsets.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(mismatch(
                path,
                format!(
                    "episode_offsets must rise strictly from 0 to the {n} steps (no empty episode), found {}",
                    preview(&offsets)
                ),
            ));
        }
        let offsets: Vec<usize> = offsets.into_iter().map(|o| o as usize).collect();
        for (name, v, d) in [("x", &x, dx), ("u", &u, du), ("y", &y, dy)] {
            if let Some(i) = v.iter().position(|e| !e.is_finite()) {
                let d = d.max(1);
                return Err(mismatch(
                    path,
                    format!("tensor `{name}` holds {} at step {}, expected finite values", v[i], i / d),
                ));
            }
        }
        let (image, image_hw) = match file.info("image") {
            Some(_) => {
                let (shape, data) = file.u8("image")?;
                match shape[..] {
                    [m, h, w] if m == n => (Some(data.to_vec()), (h, w)),
                    _ => {
                        return Err(mismatch(
                            path,
                            format!("image has shape {shape:?}, expected [{n}, H, W]"),
                        ));
                    }
                }
            }
            None if need_images => {
                return Err(mismatch(
                    path,
                    "no `image` tensor: this stage needs a split with images (demo or test)",
                ));
            }
            None => (None, (0, 0)),
        };
        let world = file.meta("world")?.to_string();
        let world_config = file.meta("world_config")?.to_string();
        let spec = world_spec(path, &world, &world_config)?;
        for (name, found, expected) in
            [("x", dx, spec.state_dim), ("u", du, spec.action_dim), ("y", dy, spec.env_dim)]
        {
            if found != expected {
                return Err(mismatch(
                    path,
                    format!(
                        "tensor `{name}` has {found} columns, but the `{world}` world of its metadata has {expected}"
                    ),
                ));
            }
        }
        if image.is_some() && image_hw != (spec.image_height, spec.image_width) {
            return Err(mismatch(
                path,
                format!(
                    "images are {}×{}, but the `{world}` world of its metadata renders {}×{}",
                    image_hw.0, image_hw.1, spec.image_height, spec.image_width
                ),
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            world,
            world_config,
            dx,
            du,
            dy,
            x,
            u,
            y,
            image,
            image_hw,
            offsets,
            discrete_actions: spec.discrete_actions,
        })
    }

    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.x.len() / self.dx.max(1)
    }

    /// Number of episodes.
    pub fn episodes(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Keeps only the first `n` episodes (for data-efficiency studies).
    pub fn truncate_episodes(&mut self, n: usize) {
        if n >= self.episodes() {
            return;
        }
        let steps = self.offsets[n];
        self.offsets.truncate(n + 1);
        self.x.truncate(steps * self.dx);
        self.u.truncate(steps * self.du);
        self.y.truncate(steps * self.dy);
        if let Some(img) = &mut self.image {
            img.truncate(steps * self.image_hw.0 * self.image_hw.1);
        }
    }

    /// Where this set's y holds obstacle slots (its world's [`pgvl_world::Layout`]), for the
    /// policy option at config key `field`; an error naming `field` when y has no slots.
    pub fn slot_layout(&self, field: &str) -> Result<crate::SlotLayout> {
        use pgvl_world::World;
        let l = world_of(&self.path, &self.world, &self.world_config)?.layout();
        let layout = crate::SlotLayout { goal_dim: l.goal_dim, slot_width: l.slot_width };
        match layout.slots(self.dy) {
            Some(_) => Ok(layout),
            None => Err(LearnError::InvalidConfig {
                field: field.into(),
                value: format!("set (the `{}` world's y has no obstacle slots)", self.world),
                expected: "a world whose y holds obstacle slots (grid or reacher with obstacles, panda), or no `obstacles`".into(),
            }),
        }
    }

    /// Splits the steps by trajectory, never by step: a shuffled `val_fraction` of the episodes
    /// (at least one when there are two or more) goes to validation. Returns the step indices
    /// of (train, validation).
    pub fn split_by_episode(&self, val_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
        let e = self.episodes();
        let mut order: Vec<usize> = (0..e).collect();
        shuffle(&mut order, seed);
        let n_val = if e >= 2 && val_fraction > 0.0 {
            ((e as f64 * val_fraction).round() as usize).clamp(1, e - 1)
        } else {
            0
        };
        let mut val_eps = order[..n_val].to_vec();
        let mut train_eps = order[n_val..].to_vec();
        val_eps.sort_unstable();
        train_eps.sort_unstable();
        let steps = |eps: &[usize]| eps.iter().flat_map(|&i| self.offsets[i]..self.offsets[i + 1]).collect();
        (steps(&train_eps), steps(&val_eps))
    }

    /// Checks that the file holds `world` with images of `hw` (when given).
    pub fn expect_world(&self, world: &str, hw: Option<(usize, usize)>) -> Result<()> {
        if self.world != world {
            return Err(mismatch(
                &self.path,
                format!("dataset of world `{}`, expected `{world}`", self.world),
            ));
        }
        if let Some(hw) = hw
            && self.image.is_some()
            && self.image_hw != hw
        {
            return Err(mismatch(
                &self.path,
                format!("images are {}×{}, expected {}×{}", self.image_hw.0, self.image_hw.1, hw.0, hw.1),
            ));
        }
        Ok(())
    }
}

/// Unlabelled images (`D_auto`) loaded into memory.
#[derive(Debug, Clone)]
pub struct ImageSet {
    /// The file it came from.
    pub path: PathBuf,
    /// The world's name.
    pub world: String,
    /// Image height.
    pub h: usize,
    /// Image width.
    pub w: usize,
    /// The images, [N, H, W].
    pub images: Vec<u8>,
}

impl ImageSet {
    /// Loads the `image` tensor of any split.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_file(&SafetensorsFile::open(path)?)
    }

    /// [`ImageSet::load`] of a file already read.
    pub fn from_file(file: &SafetensorsFile) -> Result<Self> {
        check_whole(file)?;
        let path = file.path();
        let (shape, data) = file.u8("image")?;
        let [_, h, w] = shape[..] else {
            return Err(mismatch(path, format!("image has shape {shape:?}, expected [N, H, W]")));
        };
        let world = file.meta("world")?.to_string();
        let spec = world_spec(path, &world, file.meta("world_config")?)?;
        if (h, w) != (spec.image_height, spec.image_width) {
            return Err(mismatch(
                path,
                format!(
                    "images are {h}×{w}, but the `{world}` world of its metadata renders {}×{}",
                    spec.image_height, spec.image_width
                ),
            ));
        }
        Ok(Self { path: path.to_path_buf(), world, h, w, images: data.to_vec() })
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.images.len() / (self.h * self.w).max(1)
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Fisher-Yates shuffle from a seed (portable: the same order everywhere).
pub(crate) fn shuffle<T>(v: &mut [T], seed: u64) {
    let mut rng = SplitMix64::new(seed);
    for i in (1..v.len()).rev() {
        v.swap(i, rng.below(i as u64 + 1) as usize);
    }
}

/// Per-column mean and standard deviation, used to normalise network inputs and targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Column means.
    pub mean: Vec<f32>,
    /// Column standard deviations (1 where a column is constant).
    pub std: Vec<f32>,
}

impl Stats {
    /// Statistics of the `rows` of a row-major `[N, dim]` matrix.
    pub fn of(values: &[f32], dim: usize, rows: &[usize]) -> Self {
        let n = rows.len().max(1) as f64;
        let mut mean = vec![0f64; dim];
        let mut sq = vec![0f64; dim];
        for &r in rows {
            for d in 0..dim {
                let v = f64::from(values[r * dim + d]);
                mean[d] += v;
                sq[d] += v * v;
            }
        }
        let mean: Vec<f64> = mean.iter().map(|m| m / n).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(s, m)| {
                let sd = (s / n - m * m).max(0.0).sqrt();
                if sd < 1e-6 { 1.0 } else { sd as f32 }
            })
            .collect();
        Self { mean: mean.into_iter().map(|m| m as f32).collect(), std }
    }

    /// Like [`Stats::of`] over `dim` columns, but every obstacle slot of `slots` shares one
    /// mean and deviation per value within a slot (taken over all slots, empty ones too), so that
    /// an obstacle normalises the same whichever slot holds it; the goal's columns are their own.
    pub fn of_slots(values: &[f32], dim: usize, rows: &[usize], slots: crate::SlotLayout) -> Self {
        let per = Self::of(values, dim, rows);
        let Some(n) = slots.slots(dim) else { return per };
        let (g, w) = (slots.goal_dim, slots.slot_width);
        let count = (rows.len() * n).max(1) as f64;
        let (mut mean, mut sq) = (vec![0f64; w], vec![0f64; w]);
        for &r in rows {
            for slot in values[r * dim + g..(r + 1) * dim].chunks_exact(w) {
                for (k, &v) in slot.iter().enumerate() {
                    mean[k] += f64::from(v);
                    sq[k] += f64::from(v) * f64::from(v);
                }
            }
        }
        let mut out = per;
        for k in 0..w {
            let m = mean[k] / count;
            let sd = (sq[k] / count - m * m).max(0.0).sqrt();
            for s in 0..n {
                out.mean[g + s * w + k] = m as f32;
                out.std[g + s * w + k] = if sd < 1e-6 { 1.0 } else { sd as f32 };
            }
        }
        out
    }

    /// No normalisation: mean 0, std 1.
    pub fn identity(dim: usize) -> Self {
        Self { mean: vec![0.0; dim], std: vec![1.0; dim] }
    }

    /// Normalises one value of column `d`.
    pub fn norm(&self, d: usize, v: f32) -> f32 {
        (v - self.mean[d]) / self.std[d]
    }

    /// Undoes [`Stats::norm`].
    pub fn denorm(&self, d: usize, v: f32) -> f32 {
        v * self.std[d] + self.mean[d]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_and_shuffle() {
        let v = [1.0, 10.0, 3.0, 10.0];
        let s = Stats::of(&v, 2, &[0, 1]);
        assert_eq!(s.mean, vec![2.0, 10.0]);
        assert_eq!(s.std, vec![1.0, 1.0], "constant column gets std 1");
        let mut a: Vec<usize> = (0..50).collect();
        shuffle(&mut a, 3);
        let mut b = a.clone();
        b.sort_unstable();
        assert_eq!(b, (0..50).collect::<Vec<_>>());
        assert_ne!(a, b);
    }
}
