//! `pgvl train <stage>`: one training stage from datasets (and earlier checkpoints) to a
//! checkpoint folder.

use crate::stdout::{out, outln};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use indicatif::ProgressBar;
use pgvl_learn::{
    AutoencoderTrainConfig, BaselineTrainConfig, Checkpoint, CheckpointKind, EpisodeSet, EpochRecord,
    ImageSet, PolicyTrainConfig, StageDir, TrainProgress, Variant, VisuomotorTrainConfig,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::output::{FolderKind, OutKind, OutPath};
use crate::{BadInput, StageName, TrainArgs, config};

/// A progress bar over a stage's batches, with the last epoch's numbers as its message.
pub(crate) struct TrainBar(ProgressBar);

const TEMPLATE: &str = "{prefix:>16} [{bar:25}] {pos}/{len} batches {msg} eta {eta}";

impl TrainBar {
    pub(crate) fn new(quiet: bool) -> Self {
        Self(crate::progress::bar(quiet, TEMPLATE))
    }

    /// Prints `line` above the bar; false (nothing printed) where the bar is hidden.
    pub(crate) fn println(&self, line: &str) -> bool {
        if self.0.is_hidden() {
            return false;
        }
        self.0.println(line);
        true
    }

    /// A bar drawn among the others of `bars` (hidden with `quiet` or when `bars` is).
    pub(crate) fn in_multi(bars: &indicatif::MultiProgress, quiet: bool) -> Self {
        let bar = crate::progress::bar(quiet, TEMPLATE);
        if quiet || bars.is_hidden() { Self(bar) } else { Self(bars.add(bar)) }
    }
}

impl TrainProgress for TrainBar {
    fn stage(&self, stage: &str, epochs: usize, batches: usize) {
        self.0.set_prefix(stage.to_string());
        self.0.set_length((epochs * batches) as u64);
        self.0.set_position(0);
        self.0.set_message(String::new());
    }
    fn batch(&self, _epoch: usize, _loss: f64) {
        self.0.inc(1);
    }
    fn epoch(&self, r: &EpochRecord) {
        self.0.set_message(describe(r));
        if self.0.is_hidden() {
            return;
        }
        self.0.println(format!("{:>16} epoch {:>3}: {}", r.stage, r.epoch, describe(r)));
    }
}

impl Drop for TrainBar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}

fn describe(r: &EpochRecord) -> String {
    let mut s = format!("loss {:.4}", r.train_loss);
    if let Some(v) = r.val_loss {
        s += &format!(" val {v:.4}");
    }
    if let Some(a) = r.val_accuracy {
        s += &format!(" acc {:.2}%", a * 100.0);
    }
    s + &format!(" {:.0} samples/s", r.samples_per_s)
}

/// The split file a stage reads from `--data` (a dataset folder, or the file itself).
pub(crate) fn split_path(data: &Path, split: &str) -> Result<PathBuf, BadInput> {
    let path = if data.is_dir() { data.join(format!("{split}.safetensors")) } else { data.to_path_buf() };
    if !path.exists() {
        return Err(BadInput(format!(
            "--data {}: no {} (expected a folder made by `pgvl generate` or a .safetensors file)",
            data.display(),
            path.display()
        )));
    }
    Ok(path)
}

fn resolve<C: Serialize + DeserializeOwned + Default>(
    args: &TrainArgs,
    seed_keys: &[&str],
) -> anyhow::Result<C> {
    resolve_with(args, seed_keys, Vec::new())
}

/// As [`resolve`], with `defaults` (`key=value`) applied before the config file and `--set`s.
fn resolve_with<C: Serialize + DeserializeOwned + Default>(
    args: &TrainArgs,
    seed_keys: &[&str],
    defaults: Vec<String>,
) -> anyhow::Result<C> {
    if !defaults.is_empty() {
        // Defaults first, then the file and the --sets over them.
        let base: C = config::resolve(None, &defaults, None)?;
        let mut sets = args.layers.sets.clone();
        if let Some(seed) = args.seed {
            sets.extend(seed_keys.iter().map(|k| format!("{k}={seed}")));
        }
        return Ok(config::resolve_from(base, args.layers.config.as_deref(), &sets)?);
    }
    let mut sets = args.layers.sets.clone();
    if let Some(seed) = args.seed {
        sets.extend(seed_keys.iter().map(|k| format!("{k}={seed}")));
    }
    Ok(config::resolve(args.layers.config.as_deref(), &sets, None)?)
}

/// A world with continuous actions defaults to a regression head at `key`.
fn head_default(set: &EpisodeSet, key: &str) -> Vec<String> {
    if set.discrete_actions { Vec::new() } else { vec![format!("{key}=\"regression\"")] }
}

/// The `--init` checkpoint of `kind`, or an error saying which flag is missing.
fn init_of(inits: &[Checkpoint], kind: CheckpointKind, stage: &str) -> Result<Checkpoint, BadInput> {
    inits.iter().find(|c| c.config.kind() == kind).cloned().ok_or_else(|| {
        BadInput(format!("train {stage}: needs --init with a `{}` checkpoint folder", kind.name()))
    })
}

/// Runs `pgvl train`.
pub(crate) fn run(args: TrainArgs, quiet: bool) -> anyhow::Result<()> {
    let stage = args.stage;
    let bad = |e: pgvl_learn::LearnError| -> anyhow::Error {
        if e.is_bad_input() { BadInput(e.to_string()).into() } else { e.into() }
    };
    if args.variant.is_some() && stage != StageName::Visuomotor {
        return Err(BadInput("--variant: only `train visuomotor` takes a variant".into()).into());
    }
    let variant = match (&args.variant, stage) {
        (Some(v), _) => Some(Variant::parse(v).ok_or_else(|| {
            BadInput(format!(
                "--variant {v}: expected one of {}",
                Variant::ALL.iter().map(|v| v.name()).collect::<Vec<_>>().join(", ")
            ))
        })?),
        (None, StageName::Visuomotor) => {
            return Err(BadInput(
                "train visuomotor: --variant is required (e.g. --variant finetune/y)".into(),
            )
            .into());
        }
        (None, _) => None,
    };
    if args.print_config {
        let text = match stage {
            StageName::Policy => toml::to_string(&resolve::<PolicyTrainConfig>(&args, &["fit.seed"])?)?,
            StageName::Autoencoder => {
                toml::to_string(&resolve::<AutoencoderTrainConfig>(&args, &["fit.seed"])?)?
            }
            StageName::Visuomotor => {
                toml::to_string(&resolve::<VisuomotorTrainConfig>(&args, &["latent.seed", "e2e.seed"])?)?
            }
            StageName::ImageBc | StageName::EnvDecoder => {
                toml::to_string(&resolve::<BaselineTrainConfig>(&args, &["fit.seed"])?)?
            }
        };
        out!("{text}");
        return Ok(());
    }
    let inits: Vec<Checkpoint> = args
        .init
        .iter()
        .map(|d| Checkpoint::open(d).map_err(|e| BadInput(format!("--init {}: {e}", d.display()))))
        .collect::<Result<_, _>>()?;

    // Everything that can be checked before training is checked before touching --out.
    let mut inputs: Vec<(&str, &Path)> = vec![("--data", &args.data)];
    inputs.extend(args.init.iter().map(|d| ("--init", d.as_path())));
    inputs.extend(args.layers.config.as_deref().map(|c| ("--config", c)));
    let claim =
        OutPath::claim("--out", &args.out, OutKind::Folder(FolderKind::Checkpoint), &inputs, args.force)?;
    let out = claim.path();
    let work = crate::output::partial_dir(out);
    if work.exists() && !args.resume {
        std::fs::remove_dir_all(&work)
            .with_context(|| format!("removing the unfinished run {}", work.display()))?;
    }
    std::fs::create_dir_all(&work)
        .map_err(|e| BadInput(format!("--out {}: cannot write there ({e})", out.display())))?;

    let bar = TrainBar::new(quiet);
    let t0 = Instant::now();
    let name = match stage {
        StageName::Policy => "policy",
        StageName::Autoencoder => "autoencoder",
        StageName::Visuomotor => "visuomotor",
        StageName::ImageBc => "image-bc",
        StageName::EnvDecoder => "env-decoder",
    };
    let result = (|| -> anyhow::Result<Option<f64>> {
        match stage {
            StageName::Policy => {
                let plan = EpisodeSet::load(&split_path(&args.data, "plan")?, false).map_err(bad)?;
                let cfg: PolicyTrainConfig =
                    resolve_with(&args, &["fit.seed"], head_default(&plan, "policy.head"))?;
                pgvl_learn::train_policy(&plan, &cfg, StageDir::new(&work).resume(args.resume).progress(&bar))
                    .map_err(bad)?
            }
            StageName::Autoencoder => {
                let cfg: AutoencoderTrainConfig = resolve(&args, &["fit.seed"])?;
                let auto = ImageSet::load(&split_path(&args.data, "auto")?).map_err(bad)?;
                pgvl_learn::train_autoencoder(
                    &auto,
                    &cfg,
                    StageDir::new(&work).resume(args.resume).progress(&bar),
                )
                .map_err(bad)?
            }
            StageName::Visuomotor => {
                let cfg: VisuomotorTrainConfig = resolve(&args, &["latent.seed", "e2e.seed"])?;
                let policy = init_of(&inits, CheckpointKind::Policy, name)?;
                let ae = init_of(&inits, CheckpointKind::Autoencoder, name)?;
                let demo = EpisodeSet::load(&split_path(&args.data, "demo")?, true).map_err(bad)?;
                let v = variant.expect("checked above");
                pgvl_learn::train_visuomotor(
                    &demo,
                    &policy,
                    &ae,
                    v,
                    &cfg,
                    StageDir::new(&work).resume(args.resume).progress(&bar),
                )
                .map_err(bad)?
            }
            StageName::ImageBc => {
                let demo = EpisodeSet::load(&split_path(&args.data, "demo")?, true).map_err(bad)?;
                let cfg: BaselineTrainConfig =
                    resolve_with(&args, &["fit.seed"], head_default(&demo, "head"))?;
                pgvl_learn::train_image_bc(
                    &demo,
                    &cfg,
                    StageDir::new(&work).resume(args.resume).progress(&bar),
                )
                .map_err(bad)?
            }
            StageName::EnvDecoder => {
                let cfg: BaselineTrainConfig = resolve(&args, &["fit.seed"])?;
                let policy = init_of(&inits, CheckpointKind::Policy, name)?;
                let demo = EpisodeSet::load(&split_path(&args.data, "demo")?, true).map_err(bad)?;
                pgvl_learn::train_env_decoder(
                    &demo,
                    &policy,
                    &cfg,
                    StageDir::new(&work).resume(args.resume).progress(&bar),
                )
                .map_err(bad)?
            }
        };
        // Scored before the checkpoint replaces anything at --out: a bad test split fails here.
        test_accuracy(stage, &args.data, &work).context("scoring the test split")
    })();
    drop(bar);
    let test = match result {
        Ok(test) => test,
        Err(e) => {
            // Bad input found before any epoch: nothing worth resuming.
            let resumable = work
                .read_dir()
                .map(|d| d.flatten().any(|e| e.file_name().to_string_lossy().starts_with("state-")))
                .unwrap_or(false);
            if !resumable {
                let _ = std::fs::remove_dir_all(&work);
                return Err(e);
            }
            return Err(e.context(format!(
                "the unfinished run stays in {} (rerun with --resume to continue)",
                work.display()
            )));
        }
    };
    pgvl_learn::remove_scratch(&work).map_err(anyhow::Error::from)?;
    crate::output::write_marker(&work, FolderKind::Checkpoint)?;
    crate::output::move_into_place(&work, out)
        .with_context(|| format!("moving the checkpoint to {}", out.display()))?;

    let history = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap_or_default();
    let records: Vec<EpochRecord> = history.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let best = records.iter().rev().find(|r| r.best);
    let summary = match best {
        Some(r) => format!("best epoch {} ({}): {}", r.epoch, r.stage, describe(r)),
        None => "no epochs".into(),
    };
    let seconds = t0.elapsed().as_secs_f64();
    let test = test.map(|a| format!("; test-split step accuracy {:.2}%", a * 100.0)).unwrap_or_default();
    outln!("trained {name} in {seconds:.1} s into {}; {summary}{test}", out.display());
    Ok(())
}

/// The share of the dataset's `test` split steps on which the trained policy's action equals
/// the planner's in every component (worlds with discrete actions), written to
/// `test_metrics.json`. None for the autoencoder, continuous actions, or a `--data` without a
/// test split.
fn test_accuracy(stage: StageName, data: &Path, ckpt_dir: &Path) -> anyhow::Result<Option<f64>> {
    let path = data.join("test.safetensors");
    if stage == StageName::Autoencoder || !data.is_dir() || !path.exists() {
        return Ok(None);
    }
    let ckpt = Checkpoint::open(ckpt_dir)?;
    if !ckpt.discrete_actions {
        return Ok(None);
    }
    let test = EpisodeSet::load(&path, stage != StageName::Policy)?;
    let policy = pgvl_experiment::Trained::load(&ckpt)?;
    let (h, w) = (ckpt.config.dims.h, ckpt.config.dims.w);
    if stage != StageName::Policy && test.image_hw != (h, w) {
        return Ok(None);
    }
    let (dx, du, dy) = (test.dx, test.du, test.dy);
    let n = test.steps();
    let images = test.image.as_deref().unwrap_or_default();
    let mut predicted = Vec::with_capacity(n * du);
    let chunk = 2048;
    for s in (0..n).step_by(chunk) {
        let e = (s + chunk).min(n);
        let img = if images.is_empty() { &[][..] } else { &images[s * h * w..e * h * w] };
        predicted.extend(pgvl_eval::Policy::act(
            &policy,
            &test.x[s * dx..e * dx],
            &test.y[s * dy..e * dy],
            img,
        ));
    }
    // The moves a rollout takes: a regression or mixture head's values rounded to {-1, 0, 1}.
    pgvl_eval::sanitise(&mut predicted, true);
    let correct = predicted.chunks(du).zip(test.u.chunks(du)).filter(|(p, t)| p == t).count();
    let accuracy = correct as f64 / n.max(1) as f64;
    let report =
        serde_json::json!({ "split": path.display().to_string(), "steps": n, "step_accuracy": accuracy });
    crate::output::write_atomic(
        &ckpt_dir.join("test_metrics.json"),
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )?;
    Ok(Some(accuracy))
}
