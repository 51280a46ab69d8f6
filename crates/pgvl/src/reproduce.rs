//! `pgvl reproduce grid`: the paper's whole grid experiment (Section III-A, Table II) in one
//! command: generate, train π_mp, the autoencoder, the six variants and both baselines,
//! evaluate each, and write `results.json`, `results.csv` and `report.md`.
//!
//! Every stage writes its outputs atomically and records a fingerprint of its config and its
//! inputs (`stage.json`); a rerun into the same folder skips stages whose fingerprint matches
//! and redoes those whose config (or whose inputs) changed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use indicatif::MultiProgress;
use pgvl_eval::{MethodSummary, RolloutConfig, RolloutKind};
use pgvl_learn::{
    AutoencoderTrainConfig, BaselineTrainConfig, Checkpoint, EncoderConfig, EpisodeSet, Head, ImageSet,
    PolicyTrainConfig, Variant, VisuomotorTrainConfig,
};
use serde::{Deserialize, Serialize};

use crate::generate::{
    ArmObstaclesGenerateConfig, GridData, GridGenerateConfig, GridObstaclesGenerateConfig, Preset,
    ReacherData, ReacherGenerateConfig, WorldData,
};
use crate::output::{OutKind, OutPath, write_atomic};
use crate::train::TrainBar;
use crate::{BadInput, ReproduceArgs, WorldName, config};

mod figures;
mod report;
mod schedule;
mod stages;

use figures::{write_figures, write_gifs};
use report::{csv, report};
use stages::{StageTime, execute, fingerprint, reused};

/// The size presets of `--scale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Scale {
    /// The paper's dataset sizes and our default epochs.
    Paper,
    /// The same pipeline on small data, in a few minutes.
    Quick,
}

/// The full config of `pgvl reproduce <world>`, saved as `DIR/config.json`; `D` is the world's
/// `generate` config.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct ReproduceConfig<D> {
    /// The datasets.
    pub(crate) data: D,
    /// π_mp (Eq. 1).
    pub(crate) policy: PolicyTrainConfig,
    /// The autoencoder (Eq. 2).
    pub(crate) autoencoder: AutoencoderTrainConfig,
    /// The six variants (Eq. 4).
    pub(crate) visuomotor: VisuomotorTrainConfig,
    /// Both baselines.
    pub(crate) baseline: BaselineTrainConfig,
    /// Rollouts.
    pub(crate) eval: RolloutConfig,
}

/// `pgvl reproduce grid`'s config.
pub(crate) type ReproduceGridConfig = ReproduceConfig<GridGenerateConfig>;
/// `pgvl reproduce reacher`'s config.
pub(crate) type ReproduceReacherConfig = ReproduceConfig<ReacherGenerateConfig>;

impl<P: Preset> ReproduceConfig<GridData<P>> {
    /// The grid's settings, with or without obstacles.
    fn for_scale(scale: Scale) -> Self {
        let mut c = Self::default();
        // One "stay" step at the goal per trajectory: without it no policy ever sees the robot
        // on its goal, and the fixed-horizon rollouts wander off it (π_mp on ground-truth y:
        // 56 % horizon success without, 100 % with). The paper's 130,000 steps become 140,000.
        c.data.stay_steps = 1;
        if scale == Scale::Quick {
            c.data.splits.plan.episodes = 2000;
            c.data.splits.demo.episodes = 1000;
            c.data.splits.auto.images = 5000;
            c.data.splits.test.episodes = 100;
            c.policy.fit.epochs = 15;
            c.autoencoder.fit.epochs = 15; // it leaves the mean-image plateau after ~300 steps
            c.visuomotor.latent.epochs = 10;
            c.visuomotor.e2e.epochs = 4;
            c.baseline.fit.epochs = 4;
        }
        c
    }
}

impl<P: Preset> ReproduceConfig<ReacherData<P>> {
    /// The reacher's settings (Section III-B), with or without obstacles.
    fn for_scale(scale: Scale) -> Self {
        let mut c = Self::default();
        // As on the grid: one "stay" step shows the policies the goal state.
        c.data.stay_steps = 1;
        // Continuous actions: every policy head regresses u (Eq. 1 and 4 as squared errors).
        c.policy.policy.head = Head::Regression;
        c.policy.policy.hidden = vec![256, 256];
        // As the paper (Section III-B); 900 trajectories are cheap. Among obstacles there are
        // ten times as many: 30 epochs take three times the steps.
        c.policy.fit.epochs = if P::OBSTACLES { 30 } else { 100 };
        c.baseline.head = Head::Regression;
        // 64×64 images: a fourth stride-2 layer keeps the flattened features at 4×4×32.
        let encoder = EncoderConfig { channels: vec![8, 16, 32, 32], latent: 32 };
        c.autoencoder.encoder = encoder.clone();
        c.baseline.encoder = encoder;
        c.autoencoder.fit.epochs = 50; // the paper's count
        c.visuomotor.latent.epochs = 30;
        c.visuomotor.e2e.epochs = 30;
        c.baseline.fit.epochs = 30;
        if scale == Scale::Quick {
            c.data.splits.plan.episodes = if P::OBSTACLES { 500 } else { 300 };
            c.data.splits.demo.episodes = 200;
            c.data.splits.auto.images = 3000;
            c.data.splits.test.episodes = 20;
            c.policy.fit.epochs = if P::OBSTACLES { 20 } else { 30 };
            c.autoencoder.fit.epochs = 4;
            c.visuomotor.latent.epochs = 5;
            c.visuomotor.e2e.epochs = 3;
            c.baseline.fit.epochs = 3;
        }
        c
    }
}

/// The work of a stage: fills the given folder, reporting training progress to the bar.
type Work<'a> = Box<dyn FnOnce(&Path, &TrainBar) -> anyhow::Result<()> + Send + 'a>;

/// A training stage for [`Pipeline::run_graph`].
struct Job<'a> {
    name: String,
    out: PathBuf,
    fp: String,
    /// Indices (into the same job list) of the stages whose outputs this one reads.
    after: Vec<usize>,
    /// Among the jobs ready to start, the highest goes first: longest first, so that the last
    /// stage to start is a short one.
    priority: u32,
    work: Work<'a>,
}

struct Pipeline {
    dir: PathBuf,
    quiet: bool,
    /// Training stages run at once.
    jobs: usize,
    /// Threads of the global pool (`--threads`).
    threads: usize,
    bars: MultiProgress,
    stages: Vec<StageTime>,
}

impl Pipeline {
    /// A log line above the progress bars (or on plain stderr when they are hidden).
    fn log(&self, line: &str) {
        if self.quiet {
            return;
        }
        if self.bars.is_hidden() {
            eprintln!("{line}");
        } else {
            let _ = self.bars.println(line);
        }
    }

    /// Runs `work` into `out` unless `out/stage.json` holds `fp`; returns the fingerprint.
    fn stage(
        &mut self,
        name: &str,
        out: &Path,
        fp: String,
        work: impl FnOnce(&Path) -> anyhow::Result<()>,
    ) -> anyhow::Result<String> {
        if let Some(seconds) = reused(out, &fp) {
            self.stages.push(StageTime { name: name.into(), seconds, reused: true });
            return Ok(fp);
        }
        self.log(&format!("[{}] {name}", self.stages.len() + 1));
        let seconds = execute(out, &fp, work).with_context(|| format!("stage {name}"))?;
        self.stages.push(StageTime { name: name.into(), seconds, reused: false });
        Ok(fp)
    }

    /// Runs the jobs that are not already done, up to `self.jobs` at once, with
    /// [`schedule::run`]'s dependency, priority and thread rules. A stage's bytes do not depend
    /// on its threads: pgvl's kernels give the same bits on any thread count, and burn-flex's
    /// own ops run on the calling thread. Records the stages in list order; after a failure the
    /// running stages finish (and stay reusable) and the first error by list order is returned.
    fn run_graph(&mut self, jobs: Vec<Job<'_>>) -> anyhow::Result<()> {
        let names: Vec<String> = jobs.iter().map(|j| j.name.clone()).collect();
        let mut times: Vec<Option<(f64, bool)>> = vec![None; jobs.len()];
        let started = std::sync::atomic::AtomicUsize::new(self.stages.len());
        let this = &*self;
        let tasks: Vec<_> = jobs
            .into_iter()
            .enumerate()
            .map(|(i, job)| {
                if let Some(seconds) = reused(&job.out, &job.fp) {
                    times[i] = Some((seconds, true));
                    return None;
                }
                let started = &started;
                Some(schedule::Task {
                    after: job.after,
                    priority: job.priority,
                    work: Box::new(move |threads: usize| {
                        let k = started.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
                        let plural = if threads > 1 { "s" } else { "" };
                        this.log(&format!("[{k}] {} ({threads} thread{plural})", job.name));
                        let bar = TrainBar::in_multi(&this.bars, this.quiet);
                        execute(&job.out, &job.fp, |w| (job.work)(w, &bar))
                            .with_context(|| format!("stage {}", job.name))
                    }),
                })
            })
            .collect();
        for (i, r) in schedule::run(tasks, self.jobs, self.threads).into_iter().enumerate() {
            match r {
                Some(Ok(seconds)) => times[i] = Some((seconds, false)),
                Some(Err(e)) => return Err(e),
                None => {}
            }
        }
        for (name, t) in names.into_iter().zip(times) {
            let (seconds, reused) = t.context("a stage was left unrun")?;
            self.stages.push(StageTime { name, seconds, reused });
        }
        Ok(())
    }
}

fn json(v: &impl Serialize) -> String {
    serde_json::to_string(v).expect("serialisable")
}

/// `results.json`.
#[derive(Debug, Serialize)]
struct Results {
    world: &'static str,
    scale: Scale,
    methods: Vec<MethodSummary>,
    stages: Vec<StageTime>,
}

/// Runs `pgvl reproduce <world>`.
pub(crate) fn run(args: ReproduceArgs, quiet: bool) -> anyhow::Result<()> {
    match args.world {
        WorldName::Grid => run_world(ReproduceGridConfig::for_scale(args.scale), args, quiet),
        WorldName::Reacher => run_world(ReproduceReacherConfig::for_scale(args.scale), args, quiet),
        WorldName::ArmObstacles => {
            run_world(ReproduceConfig::<ArmObstaclesGenerateConfig>::for_scale(args.scale), args, quiet)
        }
        WorldName::GridObstacles => {
            run_world(ReproduceConfig::<GridObstaclesGenerateConfig>::for_scale(args.scale), args, quiet)
        }
    }
}

fn run_world<D: WorldData>(
    defaults: ReproduceConfig<D>,
    args: ReproduceArgs,
    quiet: bool,
) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let scale = args.scale;
    let mut sets = args.layers.sets.clone();
    if let Some(sim) = args.sim {
        sets.push(D::sim_set(sim, "data.")?);
    }
    let cfg: ReproduceConfig<D> = config::resolve_from(defaults, args.layers.config.as_deref(), &sets)?;
    cfg.data.validate()?;
    // An encoder that cannot take the world's images fails now, before any data is generated.
    let side = cfg.data.image_side();
    for (key, encoder) in [("autoencoder", &cfg.autoencoder.encoder), ("baseline", &cfg.baseline.encoder)] {
        encoder.final_side(side, side).map_err(|e| BadInput(format!("{key}.{e}")))?;
    }
    if args.print_config {
        print!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let config_input = args.layers.config.as_deref().map(|c| ("--config", c));
    let _claim = OutPath::claim("--out", &args.out, OutKind::Experiment, config_input.as_slice(), false)?;
    let dir = args.out.clone();
    std::fs::create_dir_all(&dir)
        .map_err(|e| BadInput(format!("--out {}: cannot create ({e})", dir.display())))?;
    let saved = serde_json::to_string_pretty(&serde_json::json!({ "scale": scale, "config": &cfg }))? + "\n";
    write_atomic(&dir.join("config.json"), saved.as_bytes()).context("writing config.json")?;
    let bars = MultiProgress::with_draw_target(crate::progress::draw_target(quiet));
    let jobs = args.jobs.map_or_else(rayon::current_num_threads, |j| j as usize).max(1);
    let threads = rayon::current_num_threads();
    let mut p = Pipeline { dir: dir.clone(), quiet, jobs, threads, bars, stages: Vec::new() };
    let ck = |name: &str| p_dir(&dir, name);

    // Datasets.
    let data_dir = dir.join("data");
    let data_fp = p.stage("generate", &data_dir, fingerprint(&[&json(&cfg.data)]), |w| {
        cfg.data.generate(w, &crate::progress::Bar::new(quiet))?;
        write_atomic(&w.join("config.json"), (serde_json::to_string_pretty(&cfg.data)? + "\n").as_bytes())?;
        Ok(())
    })?;
    let load =
        |split: &str, images: bool| EpisodeSet::load(&data_dir.join(format!("{split}.safetensors")), images);

    // Training: π_mp and the autoencoder, then the six variants and the two baselines (image BC
    // needs neither), as many at once as `jobs` allows.
    let demo = load("demo", true)?;
    let policy_fp = fingerprint(&[&data_fp, &json(&cfg.policy)]);
    let ae_fp = fingerprint(&[&data_fp, &json(&cfg.autoencoder)]);
    let (demo_, cfg_, dir_, data_dir) = (&demo, &cfg, &dir, &data_dir);
    let open = move |name: &str| Checkpoint::open(&p_dir(dir_, name));
    // The first two jobs, by index, for the others' `after`.
    const PI_MP: usize = 0;
    const AUTOENCODER: usize = 1;
    let mut jobs: Vec<Job<'_>> = vec![
        Job {
            name: "train pi_mp".into(),
            out: ck("pi_mp"),
            fp: policy_fp.clone(),
            after: vec![],
            priority: 6, // short, and every stage but image BC waits for it
            work: Box::new(move |w, bar| {
                let plan = EpisodeSet::load(&data_dir.join("plan.safetensors"), false)?;
                pgvl_learn::train_policy(&plan, &cfg_.policy, w, false, bar)?;
                Ok(())
            }),
        },
        Job {
            name: "train autoencoder".into(),
            out: ck("autoencoder"),
            fp: ae_fp.clone(),
            after: vec![],
            priority: 5,
            work: Box::new(move |w, bar| {
                let auto = ImageSet::load(&data_dir.join("auto.safetensors"))?;
                pgvl_learn::train_autoencoder(&auto, &cfg_.autoencoder, w, false, bar)?;
                Ok(())
            }),
        },
    ];
    let mut methods: Vec<(String, String)> = vec![("pi_mp".into(), policy_fp.clone())];
    let mut method_jobs = vec![("env_decoder".to_string(), None)];
    method_jobs.extend(Variant::ALL.map(|v| (v.name().replace('/', "_"), Some(v))));
    method_jobs.push(("image_bc".into(), None));
    for (name, variant) in method_jobs {
        // Rough relative cost: the Finetune variants train twice, the Latent ones on cached latents.
        let priority = match variant {
            Some(Variant::FinetuneY | Variant::FinetuneXy) => 4,
            Some(Variant::E2eY | Variant::E2eXy) => 3,
            Some(Variant::LatentY | Variant::LatentXy) => 1,
            None => 2,
        };
        let (fp, after, work): (String, Vec<usize>, Work<'_>) = match (name.as_str(), variant) {
            (_, Some(v)) => (
                fingerprint(&[&data_fp, &policy_fp, &ae_fp, v.name(), &json(&cfg.visuomotor)]),
                vec![PI_MP, AUTOENCODER],
                Box::new(move |w, bar| {
                    let (policy, ae) = (open("pi_mp")?, open("autoencoder")?);
                    pgvl_learn::train_visuomotor(demo_, &policy, &ae, v, &cfg_.visuomotor, w, false, bar)?;
                    Ok(())
                }),
            ),
            ("env_decoder", None) => (
                fingerprint(&[&data_fp, &policy_fp, &json(&cfg.baseline)]),
                vec![PI_MP],
                Box::new(move |w, bar| {
                    pgvl_learn::train_env_decoder(demo_, &open("pi_mp")?, &cfg_.baseline, w, false, bar)?;
                    Ok(())
                }),
            ),
            _ => (
                fingerprint(&[&data_fp, &json(&cfg.baseline)]),
                vec![],
                Box::new(move |w, bar| {
                    pgvl_learn::train_image_bc(demo_, &cfg_.baseline, w, false, bar)?;
                    Ok(())
                }),
            ),
        };
        methods.push((name.clone(), fp.clone()));
        jobs.push(Job { name: format!("train {name}"), out: ck(&name), fp, after, priority, work });
    }
    p.run_graph(jobs)?;

    // Evaluation.
    let test = load("test", false)?;
    let mut summaries = Vec::new();
    for (name, fp) in &methods {
        let out = dir.join("eval").join(name);
        p.stage(&format!("eval {name}"), &out, fingerprint(&[fp, &json(&cfg.eval)]), |w| {
            let report = crate::eval::evaluate(&Checkpoint::open(&ck(name))?, &test, &cfg.eval)?;
            write_atomic(
                &w.join("results.json"),
                (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
            )?;
            Ok(())
        })?;
        let text = std::fs::read_to_string(out.join("results.json"))?;
        let report: serde_json::Value = serde_json::from_str(&text)?;
        for m in report["methods"].as_array().cloned().unwrap_or_default() {
            summaries.push(serde_json::from_value::<MethodSummary>(m)?);
        }
    }

    write_figures(&dir, &methods.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(), D::CONTINUOUS)?;
    let best = write_gifs(&dir, &summaries, &test, &cfg.eval)?;
    let results = Results { world: D::NAME, scale, methods: summaries, stages: p.stages.clone() };
    write_atomic(&dir.join("results.json"), (serde_json::to_string_pretty(&results)? + "\n").as_bytes())?;
    write_atomic(&dir.join("results.csv"), csv(&results.methods).as_bytes())?;
    write_atomic(
        &dir.join("report.md"),
        report(&results, &cfg, t0.elapsed().as_secs_f64(), p.jobs, &best).as_bytes(),
    )?;
    for m in &results.methods {
        println!("{}", crate::eval::summary_line(m));
    }
    println!(
        "reproduce {} ({scale:?}) in {:.1} s: {}",
        D::NAME,
        t0.elapsed().as_secs_f64(),
        p.dir.join("report.md").display()
    );
    Ok(())
}

fn p_dir(dir: &Path, name: &str) -> PathBuf {
    dir.join("checkpoints").join(name)
}
