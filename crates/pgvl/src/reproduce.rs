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

mod schedule;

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

/// The paper's Table III, for the report: (method, goal loss avg, goal loss worst, trajectory
/// loss avg, policy loss avg, success %).
const TABLE_III: [(&str, f64, f64, f64, f64, f64); 3] = [
    ("image_bc", 0.030, 0.083, 0.061, 0.0092, 100.0),
    ("e2e_y", 0.0051, 0.021, 0.055, 0.0093, 100.0),
    ("e2e_xy", 0.016, 0.031, 0.079, 0.012, 100.0),
];

/// The paper's Table II, for the report: (method, accuracy avg %, goal deviation avg, worst, success %).
const TABLE_II: [(&str, f64, f64, f64, f64); 5] = [
    ("env_decoder", 99.38, 0.025, 1.0, 96.0),
    ("latent_y", 88.64, 0.90, 24.5, 60.8),
    ("finetune_y", 99.18, 0.016, 1.0, 97.6),
    ("latent_xy", 95.84, 0.12, 1.5, 79.2),
    ("finetune_xy", 99.06, 0.013, 1.0, 98.6),
];

/// What `stage.json` records.
#[derive(Debug, Serialize, Deserialize)]
struct StageRecord {
    fingerprint: String,
    seconds: f64,
}

/// FNV-1a of text, as hex: enough to notice a changed config.
fn fingerprint(parts: &[&str]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.bytes().chain([0u8]) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// One stage's timing, for results.json.
#[derive(Debug, Clone, Serialize)]
struct StageTime {
    name: String,
    seconds: f64,
    reused: bool,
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

/// The seconds a finished stage took, if `out/stage.json` holds fingerprint `fp`.
fn reused(out: &Path, fp: &str) -> Option<f64> {
    let text = std::fs::read_to_string(out.join("stage.json")).ok()?;
    let r = serde_json::from_str::<StageRecord>(&text).ok()?;
    (r.fingerprint == fp).then_some(r.seconds)
}

/// Runs `work` in a fresh `.out.partial` folder, records `fp` there and moves it into place as
/// `out`; returns the seconds it took.
fn execute(out: &Path, fp: &str, work: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let t0 = Instant::now();
    let work_dir = crate::output::partial_dir(out);
    if work_dir.exists() {
        std::fs::remove_dir_all(&work_dir).with_context(|| format!("removing {}", work_dir.display()))?;
    }
    std::fs::create_dir_all(&work_dir).with_context(|| format!("creating {}", work_dir.display()))?;
    work(&work_dir)?;
    let seconds = t0.elapsed().as_secs_f64();
    let text = serde_json::to_string_pretty(&StageRecord { fingerprint: fp.into(), seconds })? + "\n";
    write_atomic(&work_dir.join("stage.json"), text.as_bytes())?;
    crate::output::move_into_place(&work_dir, out)
        .with_context(|| format!("moving {} into place", out.display()))?;
    Ok(seconds)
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

/// `goal_deviation.svg` (box plots like the paper's Fig. 5, both rollout lengths) and
/// `loss_curves.svg` (every stage's training loss per epoch).
/// `continuous`: the reacher's deviations, in radians and spanning decades (a log-axis plot too);
/// otherwise grid cells.
fn write_figures(dir: &Path, methods: &[String], continuous: bool) -> anyhow::Result<()> {
    let unit = if continuous { "rad" } else { "cells" };
    for (kind, file, title) in [
        ("exact", "goal_deviation.svg", "Goal deviation per method, rollouts of the ground-truth length"),
        ("horizon", "goal_deviation_horizon.svg", "Goal deviation per method, rollouts of the fixed horizon"),
    ] {
        let mut series = Vec::new();
        for name in methods {
            let text = std::fs::read_to_string(dir.join("eval").join(name).join("results.json"))?;
            let r: serde_json::Value = serde_json::from_str(&text)?;
            let v: Vec<f64> = r["per_trajectory"]
                .as_array()
                .map(|a| a.iter().filter_map(|t| t[kind]["goal_deviation"].as_f64()).collect())
                .unwrap_or_default();
            series.push((name.clone(), v));
        }
        let label = format!("goal deviation ({unit})");
        write_figure(dir, file, &pgvl_eval::box_plot_svg(&series, title, &label))?;
        if continuous {
            let svg = pgvl_eval::box_plot_log_svg(&series, title, &label);
            write_figure(dir, &file.replace(".svg", "_log.svg"), &svg)?;
        }
    }
    let mut curves = Vec::new();
    for name in std::iter::once("autoencoder").chain(methods.iter().map(String::as_str)) {
        let text = std::fs::read_to_string(p_dir(dir, name).join("metrics.jsonl")).unwrap_or_default();
        let mut by_stage: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
        for line in text.lines() {
            let Ok(r) = serde_json::from_str::<pgvl_learn::EpochRecord>(line) else { continue };
            let label = match r.stage.split_once('/') {
                Some((_, phase)) => format!("{name} {phase}"),
                None => name.to_string(),
            };
            match by_stage.iter_mut().find(|(l, _)| *l == label) {
                Some((_, pts)) => pts.push((r.epoch as f64, r.train_loss)),
                None => by_stage.push((label, vec![(r.epoch as f64, r.train_loss)])),
            }
        }
        curves.extend(by_stage);
    }
    let svg = pgvl_eval::line_plot_svg(&curves, "Training loss per epoch", "epoch", "training loss", true);
    write_figure(dir, "loss_curves.svg", &svg)
}

/// Writes `file` (SVG) and the same figure as PNG beside it.
fn write_figure(dir: &Path, file: &str, svg: &str) -> anyhow::Result<()> {
    write_atomic(&dir.join(file), svg.as_bytes())?;
    let png = pgvl_eval::svg_to_png(svg).map_err(|e| anyhow::anyhow!("rendering {file}: {e}"))?;
    write_atomic(&dir.join(file.replace(".svg", ".png")), &png)?;
    Ok(())
}

/// GIFs of the best image policy's best and worst test rollouts; returns that policy's name.
fn write_gifs(
    dir: &Path,
    summaries: &[MethodSummary],
    test: &EpisodeSet,
    eval: &RolloutConfig,
) -> anyhow::Result<String> {
    let exact = |m: &&MethodSummary| m.rollout == RolloutKind::Exact && m.name != "pi_mp";
    let best = summaries
        .iter()
        .filter(exact)
        .max_by(|a, b| {
            // Success first; then accuracy (discrete actions) or the smaller goal deviation.
            let key = |m: &MethodSummary| {
                (m.success_rate, m.policy_accuracy_avg.unwrap_or(0.0), -m.goal_deviation_avg)
            };
            key(a).partial_cmp(&key(b)).unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(|m| m.name.clone())
        .context("no image policy was evaluated")?;
    let text = std::fs::read_to_string(dir.join("eval").join(&best).join("results.json"))?;
    let r: serde_json::Value = serde_json::from_str(&text)?;
    let per = r["per_trajectory"].as_array().cloned().unwrap_or_default();
    let dev = |i: usize| per[i]["exact"]["goal_deviation"].as_f64().unwrap_or(0.0);
    let len = |i: usize| per[i]["length"].as_u64().unwrap_or(0);
    let idx: Vec<usize> = (0..per.len()).collect();
    // Best: the longest of the most accurate trajectories; worst: the largest deviation.
    let b =
        idx.iter().copied().min_by(|&i, &j| dev(i).total_cmp(&dev(j)).then(len(j).cmp(&len(i)))).unwrap_or(0);
    let w = idx.iter().copied().max_by(|&i, &j| dev(i).total_cmp(&dev(j))).unwrap_or(0);
    let tests = crate::eval::test_trajectories(test);
    let horizon = r["horizon"].as_u64().unwrap_or(0) as usize;
    let world = crate::world::of_dataset(test)?;
    let policy = crate::eval::Trained::load(&Checkpoint::open(&p_dir(dir, &best))?)?;
    for (i, file) in [(b, "rollout_best.gif"), (w, "rollout_worst.gif")] {
        let t = &tests[i..=i];
        let rollout = pgvl_eval::rollout_all(&world, &policy, t, &|_| horizon, eval)?;
        let bytes = pgvl_eval::rollout_gif(&world, &t[0], &rollout[0], 8)?;
        write_atomic(&dir.join(file), &bytes)?;
    }
    Ok(best)
}

fn p_dir(dir: &Path, name: &str) -> PathBuf {
    dir.join("checkpoints").join(name)
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map(|v| format!("{:.*}", digits, v * scale)).unwrap_or_else(|| "-".into())
}

fn csv(methods: &[MethodSummary]) -> String {
    let mut s = String::from(
        "name,rollout,success_rate,goal_deviation_avg,goal_deviation_worst,trajectory_error_avg,policy_error_avg,policy_accuracy_avg,policy_accuracy_worst,collision_rate\n",
    );
    for m in methods {
        let kind = if m.rollout == RolloutKind::Exact { "exact" } else { "horizon" };
        let _ = writeln!(
            s,
            "{},{kind},{},{},{},{},{},{},{},{}",
            m.name,
            m.success_rate,
            m.goal_deviation_avg,
            m.goal_deviation_worst,
            m.trajectory_error_avg,
            m.policy_error_avg,
            opt(m.policy_accuracy_avg, 1.0, 6).replace('-', ""),
            opt(m.policy_accuracy_worst, 1.0, 6).replace('-', ""),
            m.collision_rate
        );
    }
    s
}

/// How `m` compares with the paper's Table II row of the same method: `meets`, the metrics that
/// fall short, or `-` for a method the paper does not report on the grid.
fn versus_paper(m: &MethodSummary) -> String {
    let Some(&(_, acc, dev, worst, success)) = TABLE_II.iter().find(|p| p.0 == m.name) else {
        return "-".into();
    };
    let mut short = Vec::new();
    let ours_acc = m.policy_accuracy_avg.unwrap_or(0.0) * 100.0;
    // Compared at the precision the tables print.
    if (ours_acc * 100.0).round() < (acc * 100.0).round() {
        short.push(format!("accuracy {ours_acc:.2} < {acc}"));
    }
    if (m.goal_deviation_avg * 1e4).round() > (dev * 1e4).round() {
        short.push(format!("goal dev avg {:.4} > {dev}", m.goal_deviation_avg));
    }
    if (m.goal_deviation_worst * 100.0).round() > (worst * 100.0).round() {
        short.push(format!("goal dev worst {:.2} > {worst}", m.goal_deviation_worst));
    }
    if (m.success_rate * 1000.0).round() < (success * 10.0).round() {
        short.push(format!("success {:.1} < {success}", m.success_rate * 100.0));
    }
    if short.is_empty() { "meets".into() } else { format!("**short**: {}", short.join(", ")) }
}

/// The reacher's table, shaped like the paper's Table III, with the collision rate.
/// `paper`: whether to compare with Table III (not for the reacher among obstacles).
fn table_iii<'a>(s: &mut String, methods: impl Iterator<Item = &'a MethodSummary>, paper: bool) {
    let theirs =
        if paper { " paper: goal avg / worst / trajectory / policy / success % | vs paper |" } else { "" };
    let _ = writeln!(
        s,
        "| method | goal loss avg | goal loss worst | trajectory loss avg | policy loss avg | success % | collision % |{theirs}"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|{}", if paper { "---|---|" } else { "" });
    for m in methods {
        let _ = write!(
            s,
            "| {} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {:.1} | {:.1} |",
            m.name,
            m.goal_deviation_avg,
            m.goal_deviation_worst,
            m.trajectory_error_avg,
            m.policy_error_avg,
            m.success_rate * 100.0,
            m.collision_rate * 100.0,
        );
        if paper {
            let row = TABLE_III
                .iter()
                .find(|p| p.0 == m.name)
                .map(|p| format!("{} / {} / {} / {} / {}", p.1, p.2, p.3, p.4, p.5))
                .unwrap_or_else(|| "-".into());
            let _ = write!(s, " {row} | {} |", versus_table_iii(m));
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s);
}

/// As [`versus_paper`], against Table III: losses compared at the two significant digits the
/// paper prints (ours rounded the same way must not exceed it), success in whole percent.
fn versus_table_iii(m: &MethodSummary) -> String {
    let Some(&(_, avg, worst, traj, policy, success)) = TABLE_III.iter().find(|p| p.0 == m.name) else {
        return "-".into();
    };
    let two = |v: f64| format!("{v:.1e}").parse::<f64>().unwrap_or(v);
    let mut short = Vec::new();
    for (what, ours, theirs) in [
        ("goal loss avg", m.goal_deviation_avg, avg),
        ("goal loss worst", m.goal_deviation_worst, worst),
        ("trajectory loss", m.trajectory_error_avg, traj),
        ("policy loss", m.policy_error_avg, policy),
    ] {
        if two(ours) > theirs {
            short.push(format!("{what} {ours:.2e} > {theirs}"));
        }
    }
    if (m.success_rate * 100.0).round() < success {
        short.push(format!("success {:.1} < {success}", m.success_rate * 100.0));
    }
    if short.is_empty() { "meets".into() } else { format!("**short**: {}", short.join(", ")) }
}

fn report<D: WorldData>(
    r: &Results,
    cfg: &ReproduceConfig<D>,
    seconds: f64,
    jobs: usize,
    best: &str,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# pgvl reproduce {} ({:?} scale)\n", D::NAME, r.scale);
    let reused = r.stages.iter().filter(|s| s.reused).count();
    let splits = cfg.data.dataset().splits;
    let paper = if D::OBSTACLES && D::CONTINUOUS {
        "Beyond the paper (which has no obstacles): Section III-B's reacher among circles. The expert is \
         RRT-Connect with shortcutting, y holds the goal and every obstacle, and `collision %` is the share of \
         rollouts whose path touched an obstacle. Compare the image policies with `pi_mp` (the true y) and \
         `image_bc`; the paper's columns do not apply"
    } else if D::OBSTACLES {
        "Beyond the paper (which has no obstacles): Section III-A's grid with blocked rectangles. The expert is \
         A* (shortest eight-connected paths, no corner cutting), y holds the goal and every rectangle, and \
         `collision %` is the share of rollouts that entered a blocked cell. Compare the image policies with \
         `pi_mp` (the true y) and `image_bc`; the paper's columns do not apply"
    } else if D::CONTINUOUS {
        "Paper Section III-B, Table III"
    } else {
        "Paper Section III-A, Table II"
    };
    let _ = writeln!(
        s,
        "{paper}. {} planner and {} demonstration trajectories, {} autoencoder images, {} test trajectories. \
         This run took {seconds:.0} s of wall time; its stages' own times add up to {:.0} s (training {jobs} stages at a time{}).\n",
        splits.plan.episodes,
        splits.demo.episodes,
        splits.auto.images,
        splits.test.episodes,
        r.stages.iter().map(|s| s.seconds).sum::<f64>(),
        if reused > 0 { format!("; {reused} stages reused from an earlier run") } else { String::new() }
    );
    for kind in [RolloutKind::Exact, RolloutKind::Horizon] {
        let title = if kind == RolloutKind::Exact {
            "exactly the ground-truth length T"
        } else {
            "the fixed horizon H"
        };
        let _ = writeln!(s, "## Rollouts of {title}\n");
        if D::CONTINUOUS {
            table_iii(&mut s, r.methods.iter().filter(|m| m.rollout == kind), !D::OBSTACLES);
            continue;
        }
        let paper = !D::OBSTACLES;
        let theirs =
            if paper { " paper: accuracy % / goal dev avg / worst / success % | vs paper |" } else { "" };
        let _ = writeln!(
            s,
            "| method | accuracy % avg | accuracy % worst | trajectory error avg | goal deviation avg | goal deviation worst | success % | collision % |{theirs}"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|{}", if paper { "---|---|" } else { "" });
        for m in r.methods.iter().filter(|m| m.rollout == kind) {
            let _ = write!(
                s,
                "| {} | {} | {} | {:.4} | {:.4} | {:.2} | {:.1} | {:.1} |",
                m.name,
                opt(m.policy_accuracy_avg, 100.0, 2),
                opt(m.policy_accuracy_worst, 100.0, 1),
                m.trajectory_error_avg,
                m.goal_deviation_avg,
                m.goal_deviation_worst,
                m.success_rate * 100.0,
                m.collision_rate * 100.0,
            );
            if paper {
                let row = TABLE_II
                    .iter()
                    .find(|p| p.0 == m.name)
                    .map(|p| format!("{} / {} / {} / {}", p.1, p.2, p.3, p.4))
                    .unwrap_or_else(|| "-".into());
                let _ = write!(s, " {row} | {} |", versus_paper(m));
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "The paper does not say which rollout length its table used; both are shown.\n");
    let _ = writeln!(s, "![goal deviation per method](goal_deviation.png)\n");
    if D::CONTINUOUS {
        let _ = writeln!(s, "![goal deviation per method, log scale](goal_deviation_log.png)\n");
    }
    let _ = writeln!(s, "![goal deviation per method, horizon](goal_deviation_horizon.png)\n");
    let _ = writeln!(s, "![training losses](loss_curves.png)\n");
    let _ = writeln!(
        s,
        "The best image policy by exact-length success, `{best}`, on its best and worst test trajectories \
         (fixed-horizon rollouts; planner's path in green, the policy's in red):\n\n\
         ![best rollout](rollout_best.gif) ![worst rollout](rollout_worst.gif)\n"
    );
    let _ = writeln!(s, "## Stages\n\n| stage | seconds | reused |\n|---|---|---|");
    for st in &r.stages {
        let _ = writeln!(s, "| {} | {:.1} | {} |", st.name, st.seconds, if st.reused { "yes" } else { "" });
    }
    let _ =
        writeln!(s, "\n## Config\n\n```json\n{}\n```", serde_json::to_string_pretty(cfg).unwrap_or_default());
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(name: &str, acc: f64, dev: f64, worst: f64, success: f64) -> MethodSummary {
        MethodSummary {
            name: name.into(),
            rollout: RolloutKind::Exact,
            success_rate: success,
            goal_deviation_avg: dev,
            goal_deviation_worst: worst,
            trajectory_error_avg: 0.0,
            policy_error_avg: 0.0,
            policy_accuracy_avg: Some(acc),
            policy_accuracy_worst: Some(0.0),
            collision_rate: 0.0,
        }
    }

    #[test]
    fn the_report_names_what_falls_short_of_table_ii() {
        // Finetune/y in the paper: 99.18 % / 0.016 / 1.0 / 97.6 %.
        assert_eq!(versus_paper(&summary("finetune_y", 0.9918, 0.016, 1.0, 0.976)), "meets");
        assert_eq!(versus_paper(&summary("finetune_y", 0.995, 0.002, 1.0, 0.998)), "meets");
        assert_eq!(
            versus_paper(&summary("finetune_y", 0.9917, 0.02, 1.41, 0.975)),
            "**short**: accuracy 99.17 < 99.18, goal dev avg 0.0200 > 0.016, goal dev worst 1.41 > 1, success 97.5 < 97.6"
        );
        assert_eq!(versus_paper(&summary("image_bc", 0.5, 9.0, 9.0, 0.1)), "-");
    }
}
