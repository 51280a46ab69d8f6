//! Training throughput, measured the way `bench/pytorch_train.py` measures PyTorch: the same
//! architectures, batch sizes, data and optimiser, samples per second over timed steps after
//! warm-up steps.

use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::Device;
use pgvl_world::SplitMix64;
use serde::Serialize;

use crate::fit::{Part, Task};
use crate::nn::{
    Autoencoder, Decoder, Encoder, EncoderConfig, Head, LatentMap, PolicyConfig, PolicyNet, SlotLayout,
    Visuomotor,
};
use crate::procedures::{Actions, bench_auto_task, bench_demo_task, bench_policy_task};
use crate::{
    EpisodeSet, ImageSet, LearnError, Normalization, Result, Stats, VisuomotorTrainConfig, backend_name,
};

/// A network `pgvl bench train` can time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchNet {
    /// π_mp on the planner data.
    Policy,
    /// The autoencoder on the unlabelled images.
    Autoencoder,
    /// The E2E visuomotor network on the image demonstrations.
    Visuomotor,
}

impl BenchNet {
    /// Every network.
    pub const ALL: [BenchNet; 3] = [BenchNet::Policy, BenchNet::Autoencoder, BenchNet::Visuomotor];

    /// The name `pgvl bench train --model` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Policy => "policy",
            Self::Autoencoder => "autoencoder",
            Self::Visuomotor => "visuomotor",
        }
    }

    /// One line for `--help`.
    pub fn about(self) -> &'static str {
        match self {
            Self::Policy => "π_mp on the planner data",
            Self::Autoencoder => "The autoencoder on the unlabelled images",
            Self::Visuomotor => "The E2E visuomotor network on the image demonstrations",
        }
    }
}

/// One line of `pgvl bench train`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchLine {
    /// The dataset's world (its networks follow it: see [`bench_train`]).
    pub world: String,
    /// The image side in pixels.
    pub image: usize,
    /// `policy`, `autoencoder` or `visuomotor`.
    pub model: &'static str,
    /// Threads the backend ran on.
    pub threads: usize,
    /// Training samples per second: timed steps × batch over their total wall time.
    pub samples_per_s: f64,
    /// The batch over the median step's wall time: the rate with the steps that other work on
    /// the machine slowed left out, steadier than `samples_per_s` from run to run.
    pub samples_per_s_median: f64,
    /// `pgvl-<backend>`.
    pub framework: String,
    /// Batch size.
    pub batch: usize,
    /// Floating-point operations of one training sample ([`TrainFlops`]).
    pub flop_per_sample: u64,
    /// `samples_per_s × flop_per_sample`, in GFLOP/s.
    pub gflops: f64,
    /// This CPU's nominal fp32 peak on `threads` cores, GFLOP/s ([`nominal_peak_gflops`]).
    pub peak_gflops: Option<f64>,
}

/// The floating-point operations of one training sample of a network: for every convolution and
/// linear layer, 2 × its forward multiply-adds for the forward pass, as many for the weight
/// gradient and, unless the layer reads the data itself (an image or π_mp's inputs), as many for
/// the input gradient. Activations, the loss and the optimiser are not counted. The same count
/// serves `bench/pytorch_train.py`, whose networks are the same.
#[derive(Debug, Default, Clone, Copy)]
pub struct TrainFlops(u64);

impl TrainFlops {
    /// Adds a layer of `macs` forward multiply-adds per sample.
    fn layer(&mut self, macs: usize, input_grad: bool) {
        self.0 += 2 * macs as u64 * if input_grad { 3 } else { 2 };
    }

    /// An MLP with widths `sizes`, its first layer's input needing a gradient or not.
    fn mlp(&mut self, sizes: &[usize], input_grad: bool) {
        for (i, w) in sizes.windows(2).enumerate() {
            self.layer(w[0] * w[1], input_grad || i > 0);
        }
    }

    /// g_enc on `side × side` images (its first convolution reads the image).
    fn encoder(&mut self, cfg: &EncoderConfig, side: usize) {
        let (mut s, mut c_in) = (side, 1);
        for (i, &c) in cfg.channels.iter().enumerate() {
            s /= 2;
            self.layer(s * s * c * c_in * 9, i > 0);
            c_in = c;
        }
        self.layer(c_in * s * s * cfg.latent, true);
    }

    /// g_dec to `side × side` images.
    fn decoder(&mut self, cfg: &EncoderConfig, side: usize) {
        let mut s = side >> cfg.channels.len();
        let mut c_in = *cfg.channels.last().unwrap_or(&1);
        self.layer(cfg.latent * c_in * s * s, true);
        let outs = cfg.channels.iter().rev().skip(1).copied().chain([1]);
        for c in outs {
            self.layer(s * s * c_in * c * 16, true);
            s *= 2;
            c_in = c;
        }
    }
}

/// This CPU's nominal fp32 peak on `threads` cores, in GFLOP/s: two FMA units per core × the SIMD
/// lanes (16 with AVX-512, 8 with AVX2 and FMA, 4 otherwise) × 2 FLOP per fused multiply-add ×
/// the clock (the highest `cpu MHz` in Linux's `/proc/cpuinfo`). A core that boosts above that
/// clock can beat it. `None` where the clock is not known.
pub fn nominal_peak_gflops(threads: usize) -> Option<f64> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let mhz = info
        .lines()
        .filter(|l| l.starts_with("cpu MHz"))
        .filter_map(|l| l.split(':').nth(1)?.trim().parse::<f64>().ok())
        .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))?;
    #[cfg(target_arch = "x86_64")]
    let lanes = if std::is_x86_feature_detected!("avx512f") {
        16.0
    } else if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        8.0
    } else {
        4.0
    };
    #[cfg(not(target_arch = "x86_64"))]
    let lanes = 4.0;
    Some(threads as f64 * 2.0 * lanes * 2.0 * mhz / 1e3)
}

/// The encoder channels the benchmark uses for `side`-pixel images: the grid's 8/16/32, then 32
/// for each further halving, down to a 4 × 4 feature map (the reacher's 8/16/32/32 at 64 px).
fn bench_channels(side: usize) -> Result<Vec<usize>> {
    let mut channels = Vec::new();
    let mut s = side;
    while s > 4 && s.is_multiple_of(2) {
        channels.push([8, 16, 32].get(channels.len()).copied().unwrap_or(32));
        s /= 2;
    }
    if s != 4 {
        return Err(LearnError::InvalidConfig {
            field: "--data".into(),
            value: format!("{side}×{side} images"),
            expected: "square images of 4 × 2^k pixels (32 for the grid, 64 for the reacher)".into(),
        });
    }
    Ok(channels)
}

/// One pool's share of [`time_steps`]: its threads and what its steps took.
struct Timed<'a> {
    pool: &'a rayon::ThreadPool,
    /// Each timed step's wall time, seconds.
    times: Vec<f64>,
}

/// For each pool: samples per second of `steps` timed steps after `warmup` on that pool (over the
/// timed steps' total wall time, and the batch over the median step's); `what` names the network
/// and its data for errors. With several pools the model trains on, the steps run in turns of
/// `block` steps on each pool, so that the machine's drift falls on every pool alike.
#[allow(clippy::too_many_arguments)]
fn time_steps<M: Module>(
    what: &str,
    model: M,
    task: &(dyn Task<M> + Sync),
    batch: usize,
    warmup: usize,
    steps: usize,
    block: usize,
    pools: &[rayon::ThreadPool],
    device: &Device,
) -> Result<Vec<(f64, f64)>> {
    let n = task.rows(Part::Train);
    if n < batch {
        return Err(LearnError::InvalidConfig {
            field: "--data".into(),
            value: format!("{n} training rows for the {what}"),
            expected: format!("at least one batch of {batch} rows"),
        });
    }
    let mut order: Vec<usize> = (0..n).collect();
    crate::data::shuffle(&mut order, 0);
    // The model (between steps), the optimiser, the next batch's first row.
    let mut state = (Some(model), crate::cpu::adam(), 0usize);
    // `count` steps on `pool`, each step's wall time pushed to `times` if given.
    let mut run = |pool: &rayon::ThreadPool, count: usize, mut times: Option<&mut Vec<f64>>| {
        pool.install(|| {
            for _ in 0..count {
                let (slot, optim, at) = &mut state;
                let model = slot.take().expect("the model between steps");
                let start = Instant::now();
                if *at + batch > n {
                    *at = 0;
                }
                let loss = task.loss(&model, Part::Train, &order[*at..*at + batch], device);
                *at += batch;
                std::hint::black_box(loss.clone().into_scalar::<f32>());
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                *slot = Some(optim.step(1e-3, model, grads));
                if let Some(t) = times.as_deref_mut() {
                    t.push(start.elapsed().as_secs_f64());
                }
            }
        })
    };
    let mut timed: Vec<Timed> =
        pools.iter().map(|pool| Timed { pool, times: Vec::with_capacity(steps) }).collect();
    for t in &timed {
        run(t.pool, warmup, None);
    }
    while timed.iter().any(|t| t.times.len() < steps) {
        for t in &mut timed {
            let count = block.max(1).min(steps - t.times.len());
            run(t.pool, count, Some(&mut t.times));
        }
    }
    Ok(timed
        .into_iter()
        .map(|mut t| {
            let total: f64 = t.times.iter().sum();
            t.times.sort_by(f64::total_cmp);
            let median = t.times.get(t.times.len() / 2).copied().unwrap_or(total);
            ((steps * batch) as f64 / total, batch as f64 / median)
        })
        .collect())
}

/// Measures training throughput of π_mp (on `plan.safetensors`), the autoencoder (on
/// `auto.safetensors`) and the E2E visuomotor network (on `demo.safetensors`) of the dataset
/// folder `data`, on each of `threads` thread counts: one after the other per network, or, with
/// `alternate` = `Some(block)`, in turns of `block` steps on each count within one training run
/// (the machine's drift then falls on every count alike, so their ratio is steadier). One line per
/// network and thread count. The networks follow the world, as in `pgvl reproduce`:
/// π_mp 128/128 with a classification head for discrete actions (the grid), 256/256 with a
/// regression head otherwise (the reacher); the encoder 8/16/32 channels and a further 32 per
/// halving down to 4 × 4 (so 8/16/32/32 at 64 px), a 32-dimensional latent; f_latent 256/256.
/// Only the networks in `nets` are timed (all three if it is empty).
pub fn bench_train(
    data: &Path,
    threads: &[usize],
    alternate: Option<usize>,
    warmup: usize,
    steps: usize,
    nets: &[BenchNet],
) -> Result<Vec<BenchLine>> {
    let mut pools = Vec::with_capacity(threads.len());
    for &t in threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().map_err(|e| {
            LearnError::InvalidConfig {
                field: "--threads".into(),
                value: t.to_string(),
                expected: e.to_string(),
            }
        })?;
        pools.push(pool);
    }
    if pools.is_empty() {
        return Ok(Vec::new());
    }
    // Whole runs one count after the other, or all counts in one run, taking turns.
    let groups: Vec<&[rayon::ThreadPool]> = match alternate {
        Some(_) => vec![&pools[..]],
        None => pools.chunks(1).collect(),
    };
    let block = alternate.unwrap_or(steps).max(1);
    let mut lines = Vec::new();
    for group in groups {
        lines.extend(bench_pools(data, group, block, warmup, steps, nets)?);
    }
    Ok(lines)
}

/// [`bench_train`] on `pools` together, in turns of `block` steps.
fn bench_pools(
    data: &Path,
    pools: &[rayon::ThreadPool],
    block: usize,
    warmup: usize,
    steps: usize,
    nets: &[BenchNet],
) -> Result<Vec<BenchLine>> {
    let timed = |n: BenchNet| nets.is_empty() || nets.contains(&n);
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false)?;
    let demo = EpisodeSet::load(&data.join("demo.safetensors"), true)?;
    let auto = ImageSet::load(&data.join("auto.safetensors"))?;
    let world = pgvl_world::AnyWorld::from_meta(&plan.world, &plan.world_config)
        .map_err(|e| LearnError::DatasetMismatch { path: plan.path.clone(), reason: e.to_string() })?;
    let discrete = pgvl_world::World::spec(&world).discrete_actions;
    let side = auto.h;
    let channels = bench_channels(side)?;
    let framework = format!("pgvl-{}", backend_name());
    let line =
        |model, pool: &rayon::ThreadPool, (sps, median): (f64, f64), batch, flops: TrainFlops| BenchLine {
            world: plan.world.clone(),
            image: side,
            model,
            threads: pool.current_num_threads(),
            samples_per_s: sps,
            samples_per_s_median: median,
            framework: framework.clone(),
            batch,
            flop_per_sample: flops.0,
            gflops: sps * flops.0 as f64 / 1e9,
            peak_gflops: nominal_peak_gflops(pool.current_num_threads()),
        };
    let per_pool = |lines: &mut Vec<BenchLine>, model, rates: Vec<(f64, f64)>, batch, flops| {
        for (pool, r) in pools.iter().zip(rates) {
            lines.push(line(model, pool, r, batch, flops));
        }
    };
    pools[0].install(|| {
        crate::flush_denormals();
        let device = crate::device();
        let mut rng = SplitMix64::new(0);
        let mut lines = Vec::new();
        let all = |n: usize| (0..n).collect::<Vec<_>>();

        let pcfg = if discrete {
            PolicyConfig { hidden: vec![128, 128], head: Head::Classification, ..PolicyConfig::default() }
        } else {
            PolicyConfig { hidden: vec![256, 256], head: Head::Regression, ..PolicyConfig::default() }
        };
        let norm = Normalization {
            x: Stats::of(&plan.x, plan.dx, &all(plan.steps())),
            y: Stats::of(&plan.y, plan.dy, &all(plan.steps())),
            u: if discrete {
                Stats::identity(plan.du)
            } else {
                Stats::of(&plan.u, plan.du, &all(plan.steps()))
            },
        };
        let actions = Actions::new(&pcfg, plan.du, norm.u.clone(), discrete);
        let task = bench_policy_task(&plan, all(plan.steps()), &norm, actions.clone());
        // Every network is built, timed or not, so that each one's initial weights (drawn from
        // one generator in this order) do not depend on which are timed.
        let model =
            PolicyNet::new(&pcfg, plan.dx, plan.dy, plan.du, SlotLayout::default(), &mut rng, &device)?;
        if timed(BenchNet::Policy) {
            let rates = time_steps(
                "policy (plan.safetensors)",
                model,
                &task,
                256,
                warmup,
                steps,
                block,
                pools,
                &device,
            )?;
            let mut flops = TrainFlops::default();
            flops.mlp(&pcfg.sizes(plan.dx + plan.dy, plan.du), false);
            per_pool(&mut lines, "policy", rates, 256, flops);
        }

        let ecfg = EncoderConfig { channels, latent: 32 };
        let model = Autoencoder {
            encoder: Encoder::new(&ecfg, auto.h, auto.w, &mut rng, &device)?,
            decoder: Decoder::new(&ecfg, auto.h, auto.w, &mut rng, &device)?,
        };
        let task = bench_auto_task(&auto, all(auto.len()));
        if timed(BenchNet::Autoencoder) {
            let what = "autoencoder (auto.safetensors)";
            let rates = time_steps(what, model, &task, 128, warmup, steps, block, pools, &device)?;
            let mut flops = TrainFlops::default();
            flops.encoder(&ecfg, side);
            flops.decoder(&ecfg, side);
            per_pool(&mut lines, "autoencoder", rates, 128, flops);
        }

        let dnorm = Stats::of(&demo.x, demo.dx, &all(demo.steps()));
        let latent_hidden = VisuomotorTrainConfig::default().latent_hidden;
        let model = Visuomotor {
            encoder: Encoder::new(&ecfg, demo.image_hw.0, demo.image_hw.1, &mut rng, &device)?,
            latent: LatentMap::new(ecfg.latent, &latent_hidden, demo.dy, &mut rng, &device),
            policy: PolicyNet::new(
                &pcfg,
                demo.dx,
                demo.dy,
                demo.du,
                SlotLayout::default(),
                &mut rng,
                &device,
            )?,
            xy: false,
        };
        let dactions = Actions {
            stats: if discrete {
                Stats::identity(demo.du)
            } else {
                Stats::of(&demo.u, demo.du, &all(demo.steps()))
            },
            ..actions
        };
        let task = bench_demo_task(&demo, all(demo.steps()), &dnorm, dactions);
        if timed(BenchNet::Visuomotor) {
            let rates = time_steps(
                "visuomotor network (demo.safetensors)",
                model,
                &task,
                128,
                warmup,
                steps,
                block,
                pools,
                &device,
            )?;
            let mut flops = TrainFlops::default();
            flops.encoder(&ecfg, side);
            let mut sizes = vec![ecfg.latent];
            sizes.extend(&latent_hidden);
            sizes.push(demo.dy);
            flops.mlp(&sizes, true);
            flops.mlp(&pcfg.sizes(demo.dx + demo.dy, demo.du), true);
            per_pool(&mut lines, "visuomotor", rates, 128, flops);
        }
        Ok(lines)
    })
}
