//! The pipeline's stages as jobs for the scheduler: π_mp and the autoencoder, the methods trained
//! on the demonstrations, the DAgger methods, each with its fingerprint and its inputs.

use super::*;

/// The work of a stage: fills the given folder, reporting training progress.
pub(super) type Work<'a> = Box<dyn FnOnce(&Path, &dyn TrainProgress) -> Result<()> + Send + 'a>;

/// A training stage for [`Pipeline::run_graph`].
pub(super) struct Job<'a> {
    pub(super) name: String,
    pub(super) out: PathBuf,
    pub(super) fp: String,
    /// Indices (into the same job list) of the stages whose outputs this one reads.
    pub(super) after: Vec<usize>,
    /// Among the jobs ready to start, the highest goes first: longest first, so that the last
    /// stage to start is a short one.
    pub(super) priority: u32,
    pub(super) work: Work<'a>,
}

pub(super) struct Pipeline<'o> {
    pub(super) observer: &'o dyn Observer,
    /// Training stages run at once.
    pub(super) jobs: usize,
    /// Threads of the global pool.
    pub(super) threads: usize,
    pub(super) stages: Vec<StageTime>,
}

/// Wraps a stage's error with its name.
pub(super) fn in_stage(name: &str) -> impl FnOnce(ExperimentError) -> ExperimentError + '_ {
    move |e| ExperimentError::Stage { stage: name.to_string(), source: Box::new(e) }
}

impl Pipeline<'_> {
    /// Runs `work` into `out` unless `out/stage.json` holds `fp`; returns the fingerprint.
    pub(super) fn stage(
        &mut self,
        name: &str,
        out: &Path,
        fp: String,
        work: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<String> {
        if let Some(seconds) = reused(out, &fp) {
            self.stages.push(StageTime { name: name.into(), seconds, reused: true });
            return Ok(fp);
        }
        self.observer.log(&format!("[{}] {name}", self.stages.len() + 1));
        let seconds = execute(out, &fp, work).map_err(in_stage(name))?;
        self.stages.push(StageTime { name: name.into(), seconds, reused: false });
        Ok(fp)
    }

    /// Generates the datasets of `data` into `out` (the stage `generate`); returns its fingerprint.
    pub(super) fn generate<D: WorldEntry>(&mut self, data: &D, out: &Path) -> Result<String> {
        let observer = self.observer;
        self.stage("generate", out, fingerprint(&[&json(data)]), |w| {
            data.generate(w, &*observer.generation())?;
            write_json(&w.join("config.json"), data)
        })
    }

    /// Evaluates the checkpoint in `checkpoint` on `test` as stage `label` into `out` (reused when
    /// `out/stage.json` holds the fingerprint of `fp` and `eval`); returns its summaries.
    pub(super) fn evaluate(
        &mut self,
        label: &str,
        checkpoint: &Path,
        out: &Path,
        fp: &str,
        test: &EpisodeSet,
        eval: &RolloutConfig,
    ) -> Result<Vec<MethodSummary>> {
        self.stage(label, out, fingerprint(&[fp, &json(eval)]), |w| {
            let report = crate::evaluate::evaluate(&Checkpoint::open(checkpoint)?, test, eval)?;
            write_json(&w.join("results.json"), &report)
        })?;
        let path = out.join("results.json");
        let text = pgvl_data::read_text(&path).map_err(ExperimentError::io("reading", &path))?;
        let what = || path.display().to_string();
        let report: serde_json::Value = serde_json::from_str(&text).map_err(ExperimentError::json(what()))?;
        report["methods"]
            .as_array()
            .cloned()
            .unwrap_or_default()
            .into_iter()
            .map(|m| serde_json::from_value::<MethodSummary>(m).map_err(ExperimentError::json(what())))
            .collect()
    }

    /// Runs the jobs that are not already done, up to `self.jobs` at once, with
    /// [`schedule::run`]'s dependency, priority and thread rules. A stage's bytes do not depend
    /// on its threads: pgvl's kernels give the same bits on any thread count, and burn-flex's
    /// own ops run on the calling thread. Records the stages in list order; after a failure the
    /// running stages finish (and stay reusable) and the first error by list order is returned.
    pub(super) fn run_graph(&mut self, jobs: Vec<Job<'_>>) -> Result<()> {
        let names: Vec<String> = jobs.iter().map(|j| j.name.clone()).collect();
        let mut times: Vec<Option<(f64, bool)>> = vec![None; jobs.len()];
        let started = std::sync::atomic::AtomicUsize::new(self.stages.len());
        let observer = self.observer;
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
                        observer.log(&format!("[{k}] {} ({threads} thread{plural})", job.name));
                        let bar = observer.training();
                        execute(&job.out, &job.fp, |w| (job.work)(w, &*bar)).map_err(in_stage(&job.name))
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
            let (seconds, reused) =
                t.ok_or_else(|| ExperimentError::Missing { what: format!("stage {name} was left unrun") })?;
            self.stages.push(StageTime { name, seconds, reused });
        }
        Ok(())
    }
}

/// The fingerprints that the stages trained on demonstrations depend on.
pub(super) struct Upstream {
    pub(super) data: String,
    pub(super) policy: String,
    pub(super) autoencoder: String,
}

/// Indices of π_mp's and the autoencoder's jobs in [`upstream_jobs`]'s list, for the others'
/// `after`.
pub(super) const PI_MP: usize = 0;
pub(super) const AUTOENCODER: usize = 1;

/// The jobs that depend on no demonstrations: π_mp on the planner data and the autoencoder on
/// the unlabelled images, into `dir/checkpoints/{pi_mp,autoencoder}`.
pub(super) fn upstream_jobs<'a, D: WorldEntry>(
    cfg: &'a ReproduceConfig<D>,
    dir: &Path,
    data_dir: &'a Path,
    data_fp: &str,
) -> (Vec<Job<'a>>, Upstream) {
    let up = Upstream {
        data: data_fp.to_string(),
        policy: fingerprint(&[data_fp, &json(&cfg.policy)]),
        autoencoder: fingerprint(&[data_fp, &json(&cfg.autoencoder)]),
    };
    let jobs = vec![
        Job {
            name: "train pi_mp".into(),
            out: checkpoint_dir(dir, "pi_mp"),
            fp: up.policy.clone(),
            after: vec![],
            priority: 6, // short, and every stage but image BC waits for it
            work: Box::new(move |w, bar| {
                let plan = EpisodeSet::load(&data_dir.join("plan.safetensors"), false)?;
                pgvl_learn::train_policy(&plan, &cfg.policy, StageDir::new(w).progress(bar))?;
                Ok(())
            }),
        },
        Job {
            name: "train autoencoder".into(),
            out: checkpoint_dir(dir, "autoencoder"),
            fp: up.autoencoder.clone(),
            after: vec![],
            priority: 5,
            work: Box::new(move |w, bar| {
                let auto = ImageSet::load(&data_dir.join("auto.safetensors"))?;
                pgvl_learn::train_autoencoder(&auto, &cfg.autoencoder, StageDir::new(w).progress(bar))?;
                Ok(())
            }),
        },
    ];
    (jobs, up)
}

/// The methods trained on the demonstrations, in report order: the environment decoder, the six
/// variants (by checkpoint name, `finetune_y`, ...), image BC.
pub(super) fn demo_methods() -> Vec<(String, Option<Variant>)> {
    let mut m = vec![("env_decoder".to_string(), None)];
    m.extend(Variant::ALL.map(|v| (v.name().replace('/', "_"), Some(v))));
    m.push(("image_bc".into(), None));
    m
}

/// What the methods trained on demonstrations read: the demonstrations and the two configs.
#[derive(Clone, Copy)]
pub(super) struct OnDemos<'a> {
    pub(super) demo: &'a EpisodeSet,
    pub(super) vis: &'a VisuomotorTrainConfig,
    pub(super) base: &'a BaselineTrainConfig,
}

/// The training job of `name` (a variant, `env_decoder` or `image_bc`) on `demo` into `out`,
/// reading π_mp and the autoencoder from `root`'s checkpoints; its fingerprint covers the configs
/// it reads (the demonstration count and epochs among them) and its inputs' fingerprints.
pub(super) fn method_job<'a>(
    name: &str,
    variant: Option<Variant>,
    on: OnDemos<'a>,
    root: &'a Path,
    up: &Upstream,
    out: PathBuf,
) -> Job<'a> {
    let OnDemos { demo, vis, base } = on;
    let open = move |name: &str| Checkpoint::open(&checkpoint_dir(root, name));
    // Rough relative cost: the Finetune variants train twice, the Latent ones on cached latents.
    let priority = match variant {
        Some(Variant::FinetuneY | Variant::FinetuneXy) => 4,
        Some(Variant::E2eY | Variant::E2eXy) => 3,
        Some(Variant::LatentY | Variant::LatentXy) => 1,
        None => 2,
    };
    let (fp, after, work): (String, Vec<usize>, Work<'_>) = match (name, variant) {
        (_, Some(v)) => (
            fingerprint(&[&up.data, &up.policy, &up.autoencoder, v.name(), &json(vis)]),
            vec![PI_MP, AUTOENCODER],
            Box::new(move |w, bar| {
                let (policy, ae) = (open("pi_mp")?, open("autoencoder")?);
                pgvl_learn::train_visuomotor(demo, &policy, &ae, v, vis, StageDir::new(w).progress(bar))?;
                Ok(())
            }),
        ),
        ("env_decoder", None) => (
            fingerprint(&[&up.data, &up.policy, &json(base)]),
            vec![PI_MP],
            Box::new(move |w, bar| {
                pgvl_learn::train_env_decoder(demo, &open("pi_mp")?, base, StageDir::new(w).progress(bar))?;
                Ok(())
            }),
        ),
        ("image_bc", None) => (
            fingerprint(&[&up.data, &json(base)]),
            vec![],
            Box::new(move |w, bar| {
                pgvl_learn::train_image_bc(demo, base, StageDir::new(w).progress(bar))?;
                Ok(())
            }),
        ),
        (other, None) => unreachable!("demo_methods names no method `{other}`"),
    };
    Job { name: format!("train {name}"), out, fp, after, priority, work }
}

/// A method's training on a set a DAgger round hands it, into a folder.
pub(super) type Retrain<'a> = Box<dyn FnMut(&EpisodeSet, &Path) -> Result<Checkpoint> + 'a>;

/// One DAgger method of `reproduce`.
#[derive(Debug, Clone)]
pub(super) struct DaggerStage {
    /// The method (`e2e_y_dagger`, `image_bc_dagger`).
    pub(super) name: String,
    /// The method whose checkpoint is its round 0 (`e2e_y`, `image_bc`).
    pub(super) base: String,
    /// The PGVL variant it trains; `None` for BC from images.
    pub(super) variant: Option<Variant>,
}

/// The DAgger methods of `cfg`, none when `dagger.rounds` is 0.
pub(super) fn dagger_methods<D>(cfg: &ReproduceConfig<D>) -> Vec<DaggerStage> {
    if cfg.dagger.rounds == 0 {
        return Vec::new();
    }
    let v = cfg.dagger.variant;
    let base = v.name().replace('/', "_");
    vec![
        DaggerStage { name: format!("{base}_dagger"), base, variant: Some(v) },
        DaggerStage { name: "image_bc_dagger".into(), base: "image_bc".into(), variant: None },
    ]
}

/// DAgger's job for `stage`, starting from its base method's checkpoint (job `base_job`,
/// fingerprint `base_fp`): rollouts from the planner split's starts, relabelled by the world's
/// expert, the images rendered by the world, the base method's training retrained each round;
/// the last round's checkpoint in `out`, every round's in `out/round-R`, the rounds' scores in
/// `out/dagger.json`.
#[allow(clippy::too_many_arguments)]
pub(super) fn dagger_job<'a, D: WorldEntry>(
    cfg: &'a ReproduceConfig<D>,
    stage: DaggerStage,
    on: OnDemos<'a>,
    root: &'a Path,
    data_dir: &'a Path,
    base_job: usize,
    base_fp: &str,
    observer: &'a dyn Observer,
) -> Job<'a> {
    let DaggerStage { name, base, variant } = stage;
    // BC from images does not depend on which variant DAgger trains beside it.
    let settings = match variant {
        Some(_) => json(&cfg.dagger),
        None => json(&cfg.dagger.schedule()),
    };
    let fp = fingerprint(&[base_fp, &settings, &json(&cfg.eval)]);
    let out = checkpoint_dir(root, &name);
    let after = match variant {
        Some(_) => vec![base_job, PI_MP, AUTOENCODER],
        None => vec![base_job],
    };
    let job_name = format!("train {name}");
    let work: Work<'a> = Box::new(move |w, bar| {
        let load = |split: &str| EpisodeSet::load(&data_dir.join(format!("{split}.safetensors")), false);
        let (plan, test) = (load("plan")?, load("test")?);
        let starts = crate::evaluate::test_trajectories(&plan);
        drop(plan);
        let first = Checkpoint::open(&checkpoint_dir(root, &base))?;
        let mut demo = on.demo.clone();
        let expert = cfg.data.expert();
        let schedule = cfg.dagger.schedule();
        let mut on_round = |r: &crate::dagger::DaggerRound| {
            let horizon = r.methods.iter().find(|m| m.rollout == RolloutKind::Horizon);
            let (success, collisions) =
                horizon.map(|m| (m.success_rate * 100.0, m.collision_rate * 100.0)).unwrap_or_default();
            observer.log(&format!(
                "{name} round {}: {} rows ({} added), test success {success:.1} %, collisions {collisions:.1} % (horizon), {:.0} s",
                r.round, r.rows, r.added, r.seconds
            ));
        };
        // The base method's own training, on whatever set a round hands it; its demonstration
        // count applies to the first set only.
        let (keep, mut train): (usize, Retrain<'_>) = match variant {
            Some(v) => {
                let vis = VisuomotorTrainConfig { demo_episodes: 0, ..on.vis.clone() };
                let open = |n: &str| Checkpoint::open(&checkpoint_dir(root, n));
                let (policy, ae) = (open("pi_mp")?, open("autoencoder")?);
                let train = move |set: &EpisodeSet, dir: &Path| -> Result<Checkpoint> {
                    let stage = StageDir::new(dir).progress(bar);
                    Ok(pgvl_learn::train_visuomotor(set, &policy, &ae, v, &vis, stage)?)
                };
                (on.vis.demo_episodes, Box::new(train))
            }
            None => {
                let base_cfg = BaselineTrainConfig { demo_episodes: 0, ..on.base.clone() };
                let train = move |set: &EpisodeSet, dir: &Path| -> Result<Checkpoint> {
                    Ok(pgvl_learn::train_image_bc(set, &base_cfg, StageDir::new(dir).progress(bar))?)
                };
                (on.base.demo_episodes, Box::new(train))
            }
        };
        if keep > 0 {
            demo.truncate_episodes(keep);
        }
        let (rounds, last) = crate::dagger::dagger_images(
            &name,
            demo,
            &first,
            &starts,
            &test,
            &expert,
            &schedule,
            &cfg.eval,
            w,
            &mut *train,
            &mut on_round,
        )?;
        crate::dagger::copy_checkpoint(&last, w)?;
        write_json(&w.join("dagger.json"), &rounds)
    });
    // DAgger trains several times over the base method's data and more: it goes first.
    Job { name: job_name, out, fp, after, priority: 7, work }
}

/// The rounds of a DAgger method, from its `dagger.json`.
pub(super) fn read_rounds(dir: &Path, name: &str) -> Result<Vec<crate::dagger::DaggerRound>> {
    let path = checkpoint_dir(dir, name).join("dagger.json");
    let text = pgvl_data::read_text(&path).map_err(ExperimentError::io("reading", &path))?;
    serde_json::from_str(&text).map_err(ExperimentError::json(path.display().to_string()))
}
