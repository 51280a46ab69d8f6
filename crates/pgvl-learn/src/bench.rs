//! Training throughput, measured the way `bench/pytorch_train.py` measures PyTorch: the same
//! architectures, batch sizes, data and optimiser, samples per second over timed steps after
//! warm-up steps.

use std::path::Path;
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::Device;
use pgvl_world::SplitMix64;
use serde::Serialize;

use crate::fit::{Part, Task};
use crate::nn::{
    Autoencoder, Decoder, Encoder, EncoderConfig, Head, LatentMap, PolicyConfig, PolicyNet, Visuomotor,
};
use crate::procedures::{Actions, bench_auto_task, bench_demo_task, bench_policy_task};
use crate::{
    EpisodeSet, ImageSet, LearnError, Normalization, Result, Stats, VisuomotorTrainConfig, backend_name,
};

/// One line of `pgvl bench train`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchLine {
    /// `policy`, `autoencoder` or `visuomotor`.
    pub model: &'static str,
    /// Threads the backend ran on.
    pub threads: usize,
    /// Training samples per second.
    pub samples_per_s: f64,
    /// `pgvl-<backend>`.
    pub framework: String,
    /// Batch size.
    pub batch: usize,
}

fn time_steps<M: Module>(
    mut model: M,
    task: &dyn Task<M>,
    batch: usize,
    warmup: usize,
    steps: usize,
    device: &Device,
) -> f64 {
    let mut optim: ModuleOptimizer = AdamConfig::new().with_epsilon(1e-8).init();
    let n = task.rows(Part::Train);
    let mut order: Vec<usize> = (0..n).collect();
    crate::data::shuffle(&mut order, 0);
    let mut at = 0;
    let mut t0 = Instant::now();
    for step in 0..warmup + steps {
        if step == warmup {
            t0 = Instant::now();
        }
        if at + batch > n {
            at = 0;
        }
        let loss = task.loss(&model, Part::Train, &order[at..at + batch], device);
        at += batch;
        std::hint::black_box(loss.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model, grads);
    }
    (steps * batch) as f64 / t0.elapsed().as_secs_f64()
}

/// Measures training throughput of π_mp (on `plan.safetensors`), the autoencoder (on
/// `auto.safetensors`) and the E2E visuomotor network (on `demo.safetensors`) of the grid
/// dataset folder `data`, on `threads` threads.
pub fn bench_train(data: &Path, threads: usize, warmup: usize, steps: usize) -> Result<Vec<BenchLine>> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| {
        LearnError::InvalidConfig {
            field: "--threads".into(),
            value: threads.to_string(),
            expected: e.to_string(),
        }
    })?;
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false)?;
    let demo = EpisodeSet::load(&data.join("demo.safetensors"), true)?;
    let auto = ImageSet::load(&data.join("auto.safetensors"))?;
    let framework = format!("pgvl-{}", backend_name());
    pool.install(|| {
        crate::flush_denormals();
        let device = crate::device();
        let mut rng = SplitMix64::new(0);
        let mut lines = Vec::new();
        let all = |n: usize| (0..n).collect::<Vec<_>>();
        let discrete = plan.world == "grid";

        let pcfg = PolicyConfig { hidden: vec![128, 128], head: Head::Classification };
        let norm = Normalization {
            x: Stats::of(&plan.x, plan.dx, &all(plan.steps())),
            y: Stats::of(&plan.y, plan.dy, &all(plan.steps())),
            u: Stats::identity(plan.du),
        };
        let actions = Actions { head: pcfg.head, du: plan.du, stats: norm.u.clone(), discrete };
        let task = bench_policy_task(&plan, all(plan.steps()), &norm, actions.clone());
        let model = PolicyNet::new(&pcfg, plan.dx, plan.dy, plan.du, &mut rng, &device);
        let sps = time_steps(model, &task, 256, warmup, steps, &device);
        lines.push(BenchLine {
            model: "policy",
            threads,
            samples_per_s: sps,
            framework: framework.clone(),
            batch: 256,
        });

        let ecfg = EncoderConfig::default();
        let model = Autoencoder {
            encoder: Encoder::new(&ecfg, auto.h, auto.w, &mut rng, &device)?,
            decoder: Decoder::new(&ecfg, auto.h, auto.w, &mut rng, &device)?,
        };
        let task = bench_auto_task(&auto, all(auto.len()));
        let sps = time_steps(model, &task, 128, warmup, steps, &device);
        lines.push(BenchLine {
            model: "autoencoder",
            threads,
            samples_per_s: sps,
            framework: framework.clone(),
            batch: 128,
        });

        let dnorm = Stats::of(&demo.x, demo.dx, &all(demo.steps()));
        let model = Visuomotor {
            encoder: Encoder::new(&ecfg, demo.image_hw.0, demo.image_hw.1, &mut rng, &device)?,
            latent: LatentMap::new(
                ecfg.latent,
                &VisuomotorTrainConfig::default().latent_hidden,
                demo.dy,
                &mut rng,
                &device,
            ),
            policy: PolicyNet::new(&pcfg, demo.dx, demo.dy, demo.du, &mut rng, &device),
            xy: false,
        };
        let task = bench_demo_task(&demo, all(demo.steps()), &dnorm, actions);
        let sps = time_steps(model, &task, 128, warmup, steps, &device);
        lines.push(BenchLine { model: "visuomotor", threads, samples_per_s: sps, framework, batch: 128 });
        Ok(lines)
    })
}
