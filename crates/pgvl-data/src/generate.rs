//! Parallel, deterministic generation of the four splits.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use pgvl_world::{World, derive_seed};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::split::Split;
use crate::store::{TensorRef, write_safetensors};
use crate::{DataError, Expert, FORMAT, FORMAT_VERSION, Result};

/// A split made of expert trajectories.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeSplitConfig {
    /// Number of trajectories.
    pub episodes: usize,
    /// Whether to store the rendered `image` of every step.
    pub images: bool,
}

/// A split of unlabelled images.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageSplitConfig {
    /// Number of images.
    pub images: usize,
}

/// The sizes of the four splits.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitsConfig {
    /// `D_plan`. Default: 10,000 trajectories without images (π_mp never sees images).
    pub plan: EpisodeSplitConfig,
    /// `D_demo`. Default: 10,000 trajectories with images, as in the paper's grid experiment.
    pub demo: EpisodeSplitConfig,
    /// `D_auto`. Default: 20,000 images (the paper gives no grid figure).
    pub auto: ImageSplitConfig,
    /// The test split. Default: 500 trajectories with images.
    pub test: EpisodeSplitConfig,
}

impl Default for SplitsConfig {
    fn default() -> Self {
        Self {
            plan: EpisodeSplitConfig { episodes: 10_000, images: false },
            demo: EpisodeSplitConfig { episodes: 10_000, images: true },
            auto: ImageSplitConfig { images: 20_000 },
            test: EpisodeSplitConfig { episodes: 500, images: true },
        }
    }
}

/// What `generate` needs besides the world: the seed, the split sizes and the trajectory ends.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetConfig {
    /// The master seed; each split and each episode draws from its own stream derived from it.
    pub seed: u64,
    /// Steps appended to every trajectory after arrival, with the "stay" action (all zeros) at
    /// the goal. 0 (the default) ends trajectories on arrival, as the paper's step counts imply;
    /// 1 or more shows policies the goal state, so they learn to stay there.
    pub stay_steps: usize,
    /// The split sizes.
    pub splits: SplitsConfig,
}

impl DatasetConfig {
    /// Checks the split sizes.
    pub fn validate(&self) -> Result<()> {
        let sizes = [
            ("splits.plan.episodes", self.splits.plan.episodes),
            ("splits.demo.episodes", self.splits.demo.episodes),
            ("splits.auto.images", self.splits.auto.images),
            ("splits.test.episodes", self.splits.test.episodes),
        ];
        if self.stay_steps > 1000 {
            return Err(DataError::InvalidConfig {
                field: "stay_steps".into(),
                value: self.stay_steps.to_string(),
                expected: "expected at most 1000".into(),
            });
        }
        for (field, n) in sizes {
            if n == 0 || n > 100_000_000 {
                return Err(DataError::InvalidConfig {
                    field: field.into(),
                    value: n.to_string(),
                    expected: "expected an integer between 1 and 100000000".into(),
                });
            }
        }
        Ok(())
    }
}

/// Receives generation progress; the CLI shows it as a progress bar.
pub trait Progress: Sync {
    /// A split starts; `total` units (episodes or images) will follow.
    fn start(&self, split: Split, total: u64);
    /// `n` more units are done.
    fn advance(&self, n: u64);
    /// The current split is written.
    fn finish(&self);
}

impl Progress for () {
    fn start(&self, _: Split, _: u64) {}
    fn advance(&self, _: u64) {}
    fn finish(&self) {}
}

/// What was written for one split.
#[derive(Debug, Clone, Serialize)]
pub struct SplitReport {
    /// The split's name.
    pub split: &'static str,
    /// The file written.
    pub path: PathBuf,
    /// Trajectories (0 for the image-only split).
    pub episodes: usize,
    /// Steps, or images for the image-only split.
    pub steps: usize,
    /// Expert steps whose motion touched an obstacle (0 in worlds without obstacles).
    pub collisions: usize,
    /// Episodes redrawn because the expert found no plan for them (their start cut off from
    /// the goal, or the planner out of budget).
    pub redraws: usize,
    /// File size.
    pub bytes: u64,
    /// Wall time to generate and write the split.
    pub seconds: f64,
}

/// What [`generate_all`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct GenerateReport {
    /// One entry per split.
    pub splits: Vec<SplitReport>,
    /// Total wall time.
    pub seconds: f64,
}

/// The columns of an episode split, concatenated over its trajectories.
struct EpisodeColumns {
    x: Vec<f32>,
    u: Vec<f32>,
    y: Vec<f32>,
    x_next: Vec<f32>,
    episode_index: Vec<i64>,
    frame_index: Vec<i64>,
    episode_offsets: Vec<i64>,
    /// Expert steps whose motion touched an obstacle.
    collisions: usize,
    /// Episodes redrawn because the expert found no plan.
    redraws: usize,
}

/// One trajectory of the expert executed in the world.
struct Episode {
    x: Vec<f32>,
    u: Vec<f32>,
    y: Vec<f32>,
    x_next: Vec<f32>,
    /// Steps whose motion touched an obstacle.
    collisions: usize,
    /// Episodes drawn before this one and dropped, the expert having found no plan.
    redraws: usize,
}

/// The seed stream of an episode's expert (a randomised planner), beside the world's.
const EXPERT_STREAM: u64 = 0x6578_7065_7274; // "expert"
/// The seed stream of an episode's redraws.
const REDRAW_STREAM: u64 = 0x7265_6472_6177; // "redraw"
/// Episodes redrawn in a row before generation fails.
const MAX_REDRAWS: usize = 50;

/// Most steps an expert may take in one episode before generation fails.
const MAX_EPISODE_STEPS: usize = 10_000;

/// Starts the episode of `seed` as dataset generation does: `world.reset(seed)`, then the
/// expert's [`Expert::begin`] with the episode's expert seed. A planner that finds no path (the
/// start may be cut off from the goal by obstacles) gets a fresh episode drawn from the next seed
/// of this episode's own stream, up to 50 times. Returns the expert's plan and the number of
/// redraws, or why no episode could be started. An expert run from here reproduces the dataset
/// episode of the same seed step for step.
pub fn start_episode<W: World, E: Expert<W>>(
    world: &mut W,
    expert: &E,
    seed: u64,
) -> std::result::Result<(E::Episode, usize), StartError> {
    let mut redraws = 0;
    loop {
        world.reset(if redraws == 0 { seed } else { derive_seed(seed, REDRAW_STREAM + redraws as u64) })?;
        match expert.begin(world, derive_seed(seed, EXPERT_STREAM + redraws as u64)) {
            Ok(plan) => return Ok((plan, redraws)),
            Err(_) if redraws < MAX_REDRAWS => redraws += 1,
            Err(reason) => {
                return Err(StartError::Unsolved(format!(
                    "{reason}; {MAX_REDRAWS} episodes redrawn in a row, none solved"
                )));
            }
        }
    }
}

/// Why [`start_episode`] could not start an episode.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The world's config left no valid episode to draw (bad input).
    #[error(transparent)]
    World(#[from] pgvl_world::WorldError),
    /// The expert found no plan for any of the redrawn episodes.
    #[error("{0}")]
    Unsolved(String),
}

/// Runs the expert from episode `index`'s start, asking it for each action from the state
/// reached (paper Section II-A), recording `(x_t, u_t, y_t, x_{t+1})` until it declares the
/// goal reached; then `stay_steps` "stay" actions (zeros) at the goal.
fn run_episode<W: World, E: Expert<W>>(
    world: &mut W,
    expert: &E,
    seed: u64,
    index: usize,
    stay_steps: usize,
) -> Result<Episode> {
    let spec = world.spec();
    let (mut plan, redraws) = start_episode(world, expert, seed).map_err(|e| match e {
        StartError::World(e) => DataError::World(e),
        StartError::Unsolved(reason) => {
            DataError::ExpertFailed { expert: expert.name(), episode: index, reason }
        }
    })?;
    let y = world.y();
    let mut ep =
        Episode { x: Vec::new(), u: Vec::new(), y: Vec::new(), x_next: Vec::new(), collisions: 0, redraws };
    let mut stay = 0;
    for t in 0.. {
        let u = match expert.next(&mut plan, world) {
            Some(u) if t < MAX_EPISODE_STEPS => u,
            Some(_) => {
                return Err(DataError::ExpertStuck { expert: expert.name(), episode: index, steps: t });
            }
            None if stay < stay_steps => {
                stay += 1;
                vec![0.0; spec.action_dim]
            }
            None => break,
        };
        ep.x.extend(world.x());
        ep.y.extend_from_slice(&y);
        let step = world.step(&u)?;
        if step.refused {
            return Err(DataError::ExpertRefused { expert: expert.name(), episode: index, step: t });
        }
        ep.collisions += usize::from(step.collided);
        ep.u.extend(u);
        ep.x_next.extend(step.x);
    }
    Ok(ep)
}

fn episodes<W: World, E: Expert<W>>(
    world: &W,
    expert: &E,
    split_seed: u64,
    range: std::ops::Range<usize>,
    stay_steps: usize,
    progress: &dyn Progress,
) -> Result<EpisodeColumns> {
    let (first, count) = (range.start, range.len());
    let eps: Vec<Episode> = range
        .into_par_iter()
        .with_min_len(64)
        .map_init(
            || world.clone(),
            |w, i| {
                let ep = run_episode(w, expert, derive_seed(split_seed, i as u64), i, stay_steps);
                progress.advance(1);
                ep
            },
        )
        .collect::<Result<_>>()?;
    let dx = world.spec().state_dim;
    let n: usize = eps.iter().map(|e| e.x.len() / dx).sum();
    let mut c = EpisodeColumns {
        x: Vec::with_capacity(n * dx),
        u: Vec::with_capacity(n * world.spec().action_dim),
        y: Vec::with_capacity(n * world.spec().env_dim),
        x_next: Vec::with_capacity(n * dx),
        episode_index: Vec::with_capacity(n),
        frame_index: Vec::with_capacity(n),
        episode_offsets: Vec::with_capacity(count + 1),
        collisions: 0,
        redraws: 0,
    };
    c.episode_offsets.push(0);
    for (k, ep) in eps.into_iter().enumerate() {
        let (i, len) = (first + k, ep.x.len() / dx);
        c.x.extend(ep.x);
        c.u.extend(ep.u);
        c.y.extend(ep.y);
        c.x_next.extend(ep.x_next);
        c.collisions += ep.collisions;
        c.redraws += ep.redraws;
        c.episode_index.extend(std::iter::repeat_n(i as i64, len));
        c.frame_index.extend(0..len as i64);
        c.episode_offsets.push(c.episode_index.len() as i64);
    }
    Ok(c)
}

/// Renders step `k`'s `(x, y)` (rows of `x` `[N, dx]` and `y` `[N, dy]`) into the `k`-th
/// `H * W` chunk of `images` (`[N, H, W]`), in parallel, one clone of `world` per worker.
pub fn render_steps<W: World>(world: &W, x: &[f32], y: &[f32], images: &mut [u8]) -> Result<()> {
    let spec = world.spec();
    images.par_chunks_mut(spec.image_len()).enumerate().with_min_len(256).try_for_each_init(
        || world.clone(),
        |w, (k, img)| {
            w.set_state(&x[k * spec.state_dim..][..spec.state_dim], &y[k * spec.env_dim..][..spec.env_dim])?;
            w.render(img).map_err(DataError::from)
        },
    )
}

/// Errors unless every split fits into the memory available (where known): a split is built in
/// memory before it is written, and holds at least one step per episode and, with images, one
/// image per step.
fn check_memory(spec: &pgvl_world::WorldSpec, config: &DatasetConfig) -> Result<()> {
    let available = crate::available_memory().unwrap_or(1 << 40);
    let hw = spec.image_len() as u128;
    let row = 4 * (2 * spec.state_dim + spec.action_dim + spec.env_dim) as u128 + 16;
    let s = &config.splits;
    let episodes = |name: &'static str, e: &EpisodeSplitConfig| {
        let bytes = e.episodes as u128 * (row + if e.images { hw } else { 0 });
        (
            name,
            format!("splits.{name}.episodes and the world's image size (grid.size, reacher.image_size)"),
            bytes,
        )
    };
    for (split, keys, needed) in [
        episodes("plan", &s.plan),
        episodes("demo", &s.demo),
        episodes("test", &s.test),
        (
            "auto",
            "splits.auto.images and the world's image size (grid.size, reacher.image_size)".to_string(),
            s.auto.images as u128 * hw,
        ),
    ] {
        if needed > available {
            return Err(DataError::TooLarge { split, keys, needed, available });
        }
    }
    Ok(())
}

/// Generates the four splits of `config` for `world` and its `expert` into the existing folder
/// `dir`, one safetensors file per split. `world_meta` is recorded in each file's metadata
/// (`world_config`, JSON), so a reader can rebuild the world. Same inputs ⇒ the same bytes.
pub fn generate_all<W: World, E: Expert<W>>(
    world: &W,
    expert: &E,
    world_meta: &str,
    config: &DatasetConfig,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<GenerateReport> {
    generate_shard(world, expert, world_meta, config, crate::Shard::WHOLE, dir, progress)
}

/// As [`generate_all`], only the episodes (and autoencoder images) of `shard`: each split's
/// episodes `shard.range(episodes)`, with the same seeds, episode indices and bytes per episode
/// as in an unsharded run. [`crate::merge_shards`] joins the `N` shards' folders into files
/// byte-identical to [`generate_all`]'s. `Shard::WHOLE` is [`generate_all`].
pub fn generate_shard<W: World, E: Expert<W>>(
    world: &W,
    expert: &E,
    world_meta: &str,
    config: &DatasetConfig,
    shard: crate::Shard,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<GenerateReport> {
    config.validate()?;
    let started = Instant::now();
    let spec = world.spec();
    // A shard needs memory for its own block only.
    let mut block = config.clone();
    for e in [&mut block.splits.plan, &mut block.splits.demo, &mut block.splits.test] {
        e.episodes = shard.range(e.episodes).len();
    }
    block.splits.auto.images = shard.range(block.splits.auto.images).len();
    check_memory(&spec, &block)?;
    let mut reports = Vec::new();
    for split in Split::ALL {
        let t0 = Instant::now();
        let split_seed = derive_seed(config.seed, split.stream());
        let mut meta = BTreeMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("format_version".into(), FORMAT_VERSION.into()),
            ("generator".into(), format!("pgvl {}", env!("CARGO_PKG_VERSION"))),
            ("world".into(), spec.name.into()),
            ("world_config".into(), world_meta.into()),
            ("split".into(), split.name().into()),
            ("seed".into(), config.seed.to_string()),
            ("split_seed".into(), split_seed.to_string()),
        ]);
        shard.annotate(&mut meta);
        let path = dir.join(split.file_name());
        let (hw, (h, w)) = (spec.image_len(), (spec.image_height, spec.image_width));
        let (episodes_n, steps, collisions, redraws) = match split {
            Split::Auto => {
                let range = shard.range(config.splits.auto.images);
                let (first, n) = (range.start, range.len());
                shard.annotate_first(&mut meta, first);
                progress.start(split, n as u64);
                let mut images = vec![0u8; n * hw];
                images.par_chunks_mut(hw).enumerate().with_min_len(256).try_for_each_init(
                    || world.clone(),
                    |wd, (k, img)| {
                        wd.sample_scene(derive_seed(split_seed, (first + k) as u64));
                        progress.advance(1);
                        wd.render(img)
                    },
                )?;
                meta.insert("images".into(), n.to_string());
                write_safetensors(&path, &[("image", vec![n, h, w], TensorRef::U8(&images))], &meta)?;
                (0, n, 0, 0)
            }
            _ => {
                let cfg = match split {
                    Split::Plan => &config.splits.plan,
                    Split::Demo => &config.splits.demo,
                    _ => &config.splits.test,
                };
                let range = shard.range(cfg.episodes);
                let count = range.len();
                shard.annotate_first(&mut meta, range.start);
                progress.start(split, count as u64);
                let c = episodes(world, expert, split_seed, range, config.stay_steps, progress)?;
                let n = c.episode_index.len();
                let images = if cfg.images {
                    let mut images = vec![0u8; n * hw];
                    render_steps(world, &c.x, &c.y, &mut images)?;
                    Some(images)
                } else {
                    None
                };
                meta.insert("expert".into(), expert.name().into());
                meta.insert("stay_steps".into(), config.stay_steps.to_string());
                meta.insert("episodes".into(), count.to_string());
                meta.insert("steps".into(), n.to_string());
                // Only where it happened, so that datasets of worlds without obstacles keep their bytes.
                if c.collisions > 0 {
                    meta.insert("expert_collision_steps".into(), c.collisions.to_string());
                }
                if c.redraws > 0 {
                    meta.insert("expert_redraws".into(), c.redraws.to_string());
                }
                let (dx, du, dy) = (spec.state_dim, spec.action_dim, spec.env_dim);
                let mut tensors = vec![
                    ("x", vec![n, dx], TensorRef::F32(&c.x)),
                    ("u", vec![n, du], TensorRef::F32(&c.u)),
                    ("y", vec![n, dy], TensorRef::F32(&c.y)),
                    ("x_next", vec![n, dx], TensorRef::F32(&c.x_next)),
                    ("episode_index", vec![n], TensorRef::I64(&c.episode_index)),
                    ("frame_index", vec![n], TensorRef::I64(&c.frame_index)),
                    ("episode_offsets", vec![count + 1], TensorRef::I64(&c.episode_offsets)),
                ];
                if let Some(images) = &images {
                    tensors.push(("image", vec![n, h, w], TensorRef::U8(images)));
                }
                write_safetensors(&path, &tensors, &meta)?;
                (count, n, c.collisions, c.redraws)
            }
        };
        progress.finish();
        let bytes = std::fs::metadata(&path).map_err(DataError::io(&path))?.len();
        reports.push(SplitReport {
            split: split.name(),
            path,
            episodes: episodes_n,
            steps,
            collisions,
            redraws,
            bytes,
            seconds: t0.elapsed().as_secs_f64(),
        });
    }
    Ok(GenerateReport { splits: reports, seconds: started.elapsed().as_secs_f64() })
}
