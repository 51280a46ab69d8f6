//! `pgvl reproduce <world>`: the paper's whole experiment (Section III, Tables II and III) as
//! one pipeline: generate, train π_mp, the autoencoder, the six variants and both baselines,
//! evaluate each, and write `results.json`, `results.csv` and `report.md`.
//!
//! Every stage writes its outputs atomically and records a fingerprint of its config and its
//! inputs (`stage.json`); a rerun into the same folder skips stages whose fingerprint matches
//! and redoes those whose config (or whose inputs) changed.
//!
//! ```no_run
//! use pgvl_experiment::{GridGenerateConfig, WorldEntry, reproduce};
//!
//! let mut cfg = GridGenerateConfig::reproduce_defaults(reproduce::Scale::Quick);
//! cfg.policy.fit.epochs = 2;
//! cfg.validate()?;
//! let results = reproduce::run(&cfg, reproduce::Scale::Quick, "runs/quick".as_ref(), None, &())?;
//! for m in &results.methods {
//!     println!("{} {:.1} %", m.name, m.success_rate * 100.0);
//! }
//! # Ok::<(), pgvl_experiment::ExperimentError>(())
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use pgvl_eval::{MethodSummary, RolloutConfig, RolloutKind};
use pgvl_learn::{
    BaselineTrainConfig, Checkpoint, EpisodeSet, ImageSet, StageDir, TrainProgress, Variant,
    VisuomotorTrainConfig,
};
use serde::{Deserialize, Serialize};

use crate::fs::{write_atomic, write_json};
pub use crate::settings::{ReproduceConfig, Scale};
use crate::worlds::WorldEntry;
use crate::{ExperimentError, Result};

mod demos;
mod figures;
mod observer;
mod paper;
mod pipeline;
mod report;
mod results;
mod schedule;
mod seeds;
mod stages;

pub use demos::{
    DemoPoint, DemoResults, DemoRun, DemoSummary, MAX_COUNTS, MAX_EPOCH_FACTOR, STUDY_METHODS, check_counts,
    check_demos, run_demos, study_epochs,
};
use figures::{write_figures, write_gifs};
use report::{csv, report};
pub use seeds::{MAX_SEEDS, SeedResults, SeedRow, SeedVerdict, run_seeds, seeded, t_interval};
pub use stages::StageTime;
use stages::{execute, fingerprint, reused};

pub use observer::Observer;
use pipeline::*;
pub use results::{DaggerMethod, Results, checkpoint_dir};
use results::{Mode, check_mode, json};

impl<D: WorldEntry> ReproduceConfig<D> {
    /// The config at `scale` (the world's preset) with a file's and `--set`'s keys over it, checked.
    pub fn resolve(scale: Scale, file: Option<&Path>, sets: &[String]) -> Result<Self> {
        let cfg: Self = crate::config::resolve_from(D::reproduce_defaults(scale), file, sets)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks the datasets' config, and that both encoders take the world's images, before
    /// anything is generated.
    pub fn validate(&self) -> Result<()> {
        self.data.validate()?;
        self.dagger.validate("dagger.")?;
        self.policy.validate("policy.")?;
        self.visuomotor.validate("visuomotor.")?;
        self.baseline.validate("baseline.")?;
        self.autoencoder.fit.validate("autoencoder.fit")?;
        let side = self.data.image_side();
        for (key, encoder) in
            [("autoencoder", &self.autoencoder.encoder), ("baseline", &self.baseline.encoder)]
        {
            encoder.final_side(side, side).map_err(|e| ExperimentError::input(format!("{key}.{e}")))?;
        }
        Ok(())
    }
}

/// Runs the whole experiment `cfg` (checked with [`ReproduceConfig::validate`]) into `dir`, with
/// at most `jobs` training stages at once (default: rayon's threads), and returns what
/// `results.json` holds. `dir` is created if missing; stages already done there with the same
/// fingerprint are reused. The caller guards `dir` (the CLI refuses folders it did not make).
pub fn run<D: WorldEntry>(
    cfg: &ReproduceConfig<D>,
    scale: Scale,
    dir: &Path,
    jobs: Option<usize>,
    observer: &dyn Observer,
) -> Result<Results> {
    let t0 = Instant::now();
    check_mode(dir, Mode::Single)?;
    std::fs::create_dir_all(dir)
        .map_err(|e| ExperimentError::input(format!("--out {}: cannot create ({e})", dir.display())))?;
    write_json(&dir.join("config.json"), &serde_json::json!({ "scale": scale, "config": cfg }))?;
    let jobs = jobs.unwrap_or_else(rayon::current_num_threads).max(1);
    let threads = rayon::current_num_threads();
    let mut p = Pipeline { observer, jobs, threads, stages: Vec::new() };
    let ck = |name: &str| checkpoint_dir(dir, name);

    // Datasets.
    let data_dir = dir.join("data");
    let data_fp = p.generate(&cfg.data, &data_dir)?;
    let load =
        |split: &str, images: bool| EpisodeSet::load(&data_dir.join(format!("{split}.safetensors")), images);

    // Training: π_mp and the autoencoder, then the six variants and the two baselines (image BC
    // needs neither), as many at once as `jobs` allows.
    let demo = load("demo", true)?;
    let (mut jobs, inputs) = upstream_jobs(cfg, dir, &data_dir, &data_fp);
    let mut methods: Vec<(String, String)> = vec![("pi_mp".into(), inputs.policy.clone())];
    let on = OnDemos { demo: &demo, vis: &cfg.visuomotor, base: &cfg.baseline };
    for (name, variant) in demo_methods() {
        let job = method_job(&name, variant, on, dir, &inputs, ck(&name));
        methods.push((name, job.fp.clone()));
        jobs.push(job);
    }
    let daggers = dagger_methods(cfg);
    for stage in &daggers {
        let base = &stage.base;
        let base_job = jobs.iter().position(|j| j.name == format!("train {base}"));
        let base_fp = methods.iter().find(|(n, _)| n == base).map(|(_, fp)| fp.clone());
        let (Some(base_job), Some(base_fp)) = (base_job, base_fp) else {
            return Err(ExperimentError::Missing {
                what: format!("the method {base} that DAgger starts from"),
            });
        };
        let job = dagger_job(cfg, stage.clone(), on, dir, &data_dir, base_job, &base_fp, observer);
        // The method DAgger starts from is on the longest path: it goes before the other
        // methods, beside the autoencoder (which, listed earlier, wins the tie).
        jobs[base_job].priority = jobs[base_job].priority.max(jobs[AUTOENCODER].priority);
        methods.push((stage.name.clone(), job.fp.clone()));
        jobs.push(job);
    }
    p.run_graph(jobs)?;

    // Evaluation.
    let test = load("test", false)?;
    let mut summaries = Vec::new();
    for (name, fp) in &methods {
        let out = dir.join("eval").join(name);
        let mut found = p.evaluate(&format!("eval {name}"), &ck(name), &out, fp, &test, &cfg.eval)?;
        // A DAgger method's checkpoint is of its base method's kind: its name is the folder's.
        for m in &mut found {
            m.name = name.clone();
        }
        summaries.extend(found);
    }
    let dagger = daggers
        .iter()
        .map(|d| Ok(DaggerMethod { name: d.name.clone(), rounds: read_rounds(dir, &d.name)? }))
        .collect::<Result<Vec<_>>>()?;

    write_figures(dir, &methods.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(), D::CONTINUOUS)?;
    let best = write_gifs(dir, &summaries, &test, &cfg.eval)?;
    let results = Results {
        world: D::NAME,
        scale,
        methods: summaries,
        stages: p.stages.clone(),
        dagger,
        peak_memory_bytes: pgvl_data::peak_memory().and_then(|b| u64::try_from(b).ok()),
    };
    write_json(&dir.join("results.json"), &results)?;
    let path = dir.join("results.csv");
    write_atomic(&path, csv(&results.methods).as_bytes()).map_err(ExperimentError::io("writing", &path))?;
    let path = dir.join("report.md");
    let text = report(&results, cfg, t0.elapsed().as_secs_f64(), p.jobs, &best);
    write_atomic(&path, text.as_bytes()).map_err(ExperimentError::io("writing", &path))?;
    Ok(results)
}
