//! The training loop shared by every stage: shuffled mini-batches, Adam, a validation pass per
//! epoch, best and last checkpoints, JSON-lines metrics, early stopping and resuming.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use pgvl_world::derive_seed;
use serde::{Deserialize, Serialize};

use std::collections::BTreeMap;

use crate::checkpoint::{read_json, write_json};
use crate::data::shuffle;
use crate::weights::{NamedTensor, WeightMap, write_weights};
use crate::{LearnError, Result};

/// Optimisation settings of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitConfig {
    /// Passes over the training rows.
    pub epochs: usize,
    /// Rows per optimiser step.
    pub batch_size: usize,
    /// Adam's learning rate (β = 0.9, 0.999; ε = 1e-8, PyTorch's defaults).
    pub lr: f64,
    /// Share of trajectories held out for validation (split by trajectory, never by step).
    pub val_fraction: f64,
    /// Stop after this many epochs without a lower validation loss (0: never stop early).
    pub patience: usize,
    /// Seed of the validation split and the batch order.
    pub seed: u64,
    /// How the learning rate moves over the run's optimiser steps.
    pub schedule: Schedule,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            epochs: 10,
            batch_size: 256,
            lr: 1e-3,
            val_fraction: 0.1,
            patience: 0,
            seed: 0,
            schedule: Schedule::Cosine,
        }
    }
}

/// A learning-rate schedule over the `epochs × batches` optimiser steps of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// `lr` at every step.
    Constant,
    /// Cosine annealing from `lr` at the first step to 0 after the last (no restarts, no
    /// warm-up), as PyTorch's `CosineAnnealingLR(T_max = steps)`. Regression targets that must
    /// be hit to a fraction of a cell (image → y) need the small steps at the end.
    Cosine,
}

impl Schedule {
    /// The learning rate of step `step` (0-based) of `total`.
    pub fn lr(self, base: f64, step: usize, total: usize) -> f64 {
        match self {
            Schedule::Constant => base,
            Schedule::Cosine => {
                let t = step as f64 / total.max(1) as f64;
                base * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

impl FitConfig {
    /// Checks the values, naming keys under `prefix` (e.g. `policy.fit`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let bad = |field: &str, value: String, expected: &str| {
            Err(LearnError::InvalidConfig {
                field: format!("{prefix}.{field}"),
                value,
                expected: expected.into(),
            })
        };
        if self.epochs == 0 {
            return bad("epochs", "0".into(), "at least 1");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "0".into(), "at least 1");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", self.lr.to_string(), "a positive number");
        }
        if !(0.0..0.9).contains(&self.val_fraction) {
            return bad("val_fraction", self.val_fraction.to_string(), "a number in [0, 0.9)");
        }
        Ok(())
    }
}

/// One epoch's numbers, written as a line of `metrics.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// The stage (`policy`, `autoencoder`, `finetune/latent`, ...).
    pub stage: String,
    /// Epoch, 1-based.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches.
    pub train_loss: f64,
    /// Mean validation loss (None without a validation split).
    pub val_loss: Option<f64>,
    /// Share of validation steps whose action is right in every component (discrete actions).
    pub val_accuracy: Option<f64>,
    /// Training rows per second.
    pub samples_per_s: f64,
    /// Wall time of the epoch.
    pub seconds: f64,
    /// Whether this epoch is the best so far (its weights are in `weights.safetensors`).
    pub best: bool,
}

/// Receives training progress; the CLI shows it as a progress bar.
pub trait TrainProgress {
    /// A stage starts.
    fn stage(&self, stage: &str, epochs: usize, batches_per_epoch: usize);
    /// One batch is done.
    fn batch(&self, epoch: usize, loss: f64);
    /// One epoch is done.
    fn epoch(&self, record: &EpochRecord);
}

impl TrainProgress for () {
    fn stage(&self, _: &str, _: usize, _: usize) {}
    fn batch(&self, _: usize, _: f64) {}
    fn epoch(&self, _: &EpochRecord) {}
}

/// Where a training stage writes and how: its checkpoint folder, whether it continues an
/// unfinished run found there (`--resume`), and where its progress goes.
///
/// `StageDir::new(dir)` starts afresh and reports nothing; `.resume(true)` and
/// `.progress(&bar)` change that.
#[derive(Clone, Copy)]
pub struct StageDir<'a> {
    /// The checkpoint folder (created if missing).
    pub dir: &'a Path,
    /// Continue after the last completed epoch of an unfinished run in `dir`.
    pub resume: bool,
    /// Receives the stage's progress.
    pub progress: &'a dyn TrainProgress,
}

impl<'a> StageDir<'a> {
    /// A fresh run into `dir`, reporting nothing.
    pub fn new(dir: &'a Path) -> Self {
        Self { dir, resume: false, progress: &() }
    }

    /// Whether to continue an unfinished run in the folder.
    pub fn resume(self, resume: bool) -> Self {
        Self { resume, ..self }
    }

    /// Where the progress goes.
    pub fn progress(self, progress: &'a dyn TrainProgress) -> Self {
        Self { progress, ..self }
    }
}

impl std::fmt::Debug for StageDir<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StageDir")
            .field("dir", &self.dir)
            .field("resume", &self.resume)
            .finish_non_exhaustive()
    }
}

/// Train or validation rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Part {
    Train,
    Val,
}

/// What a stage trains on: its rows and its loss.
pub(crate) trait Task<M> {
    /// Number of rows of `part`.
    fn rows(&self, part: Part) -> usize;
    /// The mean loss of `rows` (indices into `part`), with tensors made on `device`.
    fn loss(&self, model: &M, part: Part, rows: &[usize], device: &Device) -> Tensor<1>;
    /// How many of `rows` the model gets entirely right, for tasks with discrete actions.
    fn correct(&self, _model: &M, _part: Part, _rows: &[usize], _device: &Device) -> Option<usize> {
        None
    }
}

/// How a stage saves and loads its network.
pub(crate) trait Saver<M> {
    /// The model's parameters as named tensors.
    fn export(&self, model: &M) -> Vec<NamedTensor>;
    /// Replaces the model's parameters with `weights`.
    fn import(&self, model: M, weights: &WeightMap) -> Result<M>;
    /// Metadata written into weight files.
    fn meta(&self) -> &BTreeMap<String, String>;

    /// Writes the model's weights to `path`.
    fn save(&self, model: &M, path: &Path) -> Result<()> {
        write_weights(path, &self.export(model), self.meta())
    }
    /// Reads weights from `path` into `model`.
    fn load(&self, model: M, path: &Path) -> Result<M> {
        self.import(model, &WeightMap::read(path)?)
    }
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct StageState {
    epochs_done: usize,
    best_val: Option<f64>,
    epochs_since_best: usize,
    finished: bool,
    history: Vec<EpochRecord>,
    /// Files of the last epoch written under scratch names, `(scratch, final)` in the folder,
    /// still to be renamed: the state file is the commit point of an epoch, so a run killed
    /// after writing it finishes the renames when resumed, and one killed before it resumes
    /// from the previous epoch with the previous files.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pending: Vec<(String, String)>,
}

/// Adam's state as a burnpack file with its tensors in name order: burn writes them in the order
/// of a hash map, which differs from run to run, so the same training would give other bytes.
fn optimizer_bytes(optim: &ModuleOptimizer) -> std::result::Result<Vec<u8>, String> {
    let bytes = optim.into_bytes().map_err(|e| e.to_string())?;
    let reader = burn_pack::Reader::from_bytes(bytes).map_err(|e| e.to_string())?;
    let (scalars, metadata) = (reader.scalars().clone(), reader.metadata().clone());
    let mut tensors = reader.into_tensors().map_err(|e| e.to_string())?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut writer = burn_pack::Writer::new(tensors);
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    for (k, v) in scalars {
        writer = writer.with_scalar(&k, v);
    }
    Ok(writer.into_bytes().map_err(|e| e.to_string())?.to_vec())
}

/// The scratch name under which `path`'s file for `epoch` is written before its epoch commits.
fn scratch(path: &Path, epoch: usize) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.epoch-{epoch}.tmp"))
}

/// Whether a file name is a scratch file of pgvl's writers or of burn's (`*.tmp`, `*.tmp-PID`).
pub(crate) fn is_scratch(name: &str) -> bool {
    name.ends_with(".tmp") || (name.starts_with('.') && name.contains(".tmp-"))
}

/// Renames the committed epoch's scratch files into place (those not renamed yet) and forgets
/// them. The names must be plain file names in `dir`, a scratch name to a stage file's name;
/// a file that is neither at its scratch name nor in place is an error (the epoch's files are
/// gone).
fn apply_pending(dir: &Path, state_path: &Path, state: &mut StageState) -> Result<()> {
    let bad = |reason: String| LearnError::BadCheckpoint { path: state_path.to_path_buf(), reason };
    let plain = |n: &str| !n.is_empty() && !n.contains(['/', '\\']) && n != "." && n != "..";
    for (from, to) in state.pending.drain(..) {
        let stage_file = to == "weights.safetensors"
            || (to.starts_with("last-") && to.ends_with(".safetensors"))
            || (to.starts_with("optimizer-") && to.ends_with(".bin"));
        if !(plain(&from) && plain(&to) && is_scratch(&from) && stage_file) {
            return Err(bad(format!(
                "`pending` names {from:?} -> {to:?}, expected a scratch file and a stage file"
            )));
        }
        let (from, to) = (dir.join(from), dir.join(to));
        if from.exists() {
            std::fs::rename(&from, &to).map_err(LearnError::io(&from))?;
        } else if !to.exists() {
            return Err(bad(format!("the committed epoch's {} is missing", to.display())));
        }
    }
    Ok(())
}

/// Brings a folder back to its last committed state after a kill: finishes the renames that
/// every stage's state file (`state-*.json`) lists as pending, then deletes every other
/// scratch file, and rewrites `metrics.jsonl` from the states.
fn recover(dir: &Path) -> Result<()> {
    for entry in std::fs::read_dir(dir).map_err(LearnError::io(dir))? {
        let path = entry.map_err(LearnError::io(dir))?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name.starts_with("state-") && name.ends_with(".json") {
            let mut state: StageState = read_json(&path)?;
            if !state.pending.is_empty() {
                apply_pending(dir, &path, &mut state)?;
                write_json(&path, &state)?;
            }
        }
    }
    remove_scratch(dir)?;
    write_metrics(dir)
}

/// Deletes the scratch files in `dir` (`*.tmp`, `.*.tmp-PID`): what a killed write left, and
/// the files of an epoch that never committed.
pub fn remove_scratch(dir: &Path) -> Result<()> {
    for entry in std::fs::read_dir(dir).map_err(LearnError::io(dir))? {
        let entry = entry.map_err(LearnError::io(dir))?;
        if entry.file_name().to_str().is_some_and(is_scratch) {
            std::fs::remove_file(entry.path()).map_err(LearnError::io(entry.path()))?;
        }
    }
    Ok(())
}

fn file_stem(stage: &str) -> String {
    stage.replace('/', "-")
}

/// Trains `model` on `task` and returns the best epoch's model (lowest validation loss, or the
/// last epoch without validation rows). Writes into `dir`: `weights.safetensors` (best),
/// `last-<stage>.safetensors`, `state-<stage>.json` and `metrics.jsonl`. With `resume`, a
/// stage that `dir` shows unfinished continues after its last completed epoch, and a finished
/// one is loaded instead of retrained.
pub(crate) fn fit<M: Module>(
    stage: &str,
    mut model: M,
    task: &dyn Task<M>,
    saver: &dyn Saver<M>,
    cfg: &FitConfig,
    device: &Device,
    out: StageDir<'_>,
) -> Result<M> {
    let StageDir { dir, resume, progress } = out;
    let state_path = dir.join(format!("state-{}.json", file_stem(stage)));
    let last_path = dir.join(format!("last-{}.safetensors", file_stem(stage)));
    let best_path = dir.join("weights.safetensors");
    let optim_path = dir.join(format!("optimizer-{}.bin", file_stem(stage)));
    // Re-create every parameter with its name-derived id, so saved optimiser state matches.
    let weights = WeightMap::from_tensors(saver.export(&model));
    model = saver.import(model, &weights)?;
    let mut optim: ModuleOptimizer = crate::cpu::adam();
    let mut state = StageState::default();
    if resume && state_path.exists() {
        recover(dir)?;
        state = read_json(&state_path)?;
        model = saver.load(model, &last_path)?;
        if state.finished {
            return if best_path.exists() && state.best_val.is_some() {
                saver.load(model, &best_path)
            } else {
                Ok(model)
            };
        }
        if !optim_path.exists() {
            return Err(LearnError::BadCheckpoint {
                path: optim_path,
                reason: format!(
                    "missing, though {} epochs are done (resume needs Adam's state)",
                    state.epochs_done
                ),
            });
        }
        optim = optim
            .load(&optim_path)
            .map_err(|e| LearnError::BadCheckpoint { path: optim_path.clone(), reason: e.to_string() })?;
    }

    let (n_train, n_val) = (task.rows(Part::Train), task.rows(Part::Val));
    let batches = n_train.div_ceil(cfg.batch_size);
    progress.stage(stage, cfg.epochs, batches);
    let inner = device.clone().inner();
    for epoch in state.epochs_done + 1..=cfg.epochs {
        let t0 = Instant::now();
        let mut order: Vec<usize> = (0..n_train).collect();
        shuffle(&mut order, derive_seed(cfg.seed, epoch as u64));
        let mut total = 0.0;
        for (b, rows) in order.chunks(cfg.batch_size).enumerate() {
            let loss = task.loss(&model, Part::Train, rows, device);
            let value = loss.clone().into_scalar::<f32>();
            if !value.is_finite() {
                return Err(LearnError::NonFiniteLoss { stage: stage.into(), epoch, batch: b, value });
            }
            total += f64::from(value) * rows.len() as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            let lr = cfg.schedule.lr(cfg.lr, (epoch - 1) * batches + b, cfg.epochs * batches);
            model = optim.step(lr, model, grads);
            progress.batch(epoch, f64::from(value));
        }
        let train_seconds = t0.elapsed().as_secs_f64();

        let (val_loss, val_accuracy) = if n_val > 0 {
            let eval = model.valid();
            let (mut sum, mut correct, mut has_correct) = (0.0, 0usize, false);
            let rows: Vec<usize> = (0..n_val).collect();
            for chunk in rows.chunks(cfg.batch_size.max(512)) {
                sum += f64::from(task.loss(&eval, Part::Val, chunk, &inner).into_scalar::<f32>())
                    * chunk.len() as f64;
                if let Some(c) = task.correct(&eval, Part::Val, chunk, &inner) {
                    correct += c;
                    has_correct = true;
                }
            }
            (Some(sum / n_val as f64), has_correct.then(|| correct as f64 / n_val as f64))
        } else {
            (None, None)
        };

        let best = match (val_loss, state.best_val) {
            (Some(v), Some(b)) => v < b,
            (Some(_), None) => true,
            (None, _) => true,
        };
        let mut pending = Vec::new();
        let mut stage_file = |path: &Path| -> PathBuf {
            let tmp = scratch(path, epoch);
            let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            pending.push((name(&tmp), name(path)));
            tmp
        };
        if best {
            state.best_val = val_loss;
            state.epochs_since_best = 0;
            saver.save(&model, &stage_file(&best_path))?;
        } else {
            state.epochs_since_best += 1;
        }
        let record = EpochRecord {
            stage: stage.into(),
            epoch,
            train_loss: total / n_train.max(1) as f64,
            val_loss,
            val_accuracy,
            samples_per_s: n_train as f64 / train_seconds.max(1e-9),
            seconds: t0.elapsed().as_secs_f64(),
            best,
        };
        progress.epoch(&record);
        state.history.push(record);
        state.epochs_done = epoch;
        let stop = cfg.patience > 0 && state.epochs_since_best >= cfg.patience;
        state.finished = epoch == cfg.epochs || stop;

        saver.save(&model, &stage_file(&last_path))?;
        let optim_bytes = optimizer_bytes(&optim)
            .map_err(|e| LearnError::Io { path: optim_path.clone(), source: std::io::Error::other(e) })?;
        let tmp = stage_file(&optim_path);
        std::fs::write(&tmp, optim_bytes).map_err(LearnError::io(&tmp))?;
        state.pending = pending;
        // The commit point: the epoch's files exist under their scratch names.
        write_json(&state_path, &state)?;
        apply_pending(dir, &state_path, &mut state)?;
        write_json(&state_path, &state)?;
        write_metrics(dir)?;
        if stop {
            break;
        }
    }
    if state.best_val.is_some() { saver.load(model, &best_path) } else { Ok(model) }
}

/// Rewrites `metrics.jsonl` from every stage's state file, in stage order of first epoch.
fn write_metrics(dir: &Path) -> Result<()> {
    let mut states: Vec<(String, StageState)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(LearnError::io(dir))? {
        let path = entry.map_err(LearnError::io(dir))?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name.starts_with("state-") && name.ends_with(".json") {
            states.push((name, read_json(&path)?));
        }
    }
    states.sort_by(|a, b| a.0.cmp(&b.0));
    let mut records: Vec<&EpochRecord> = states.iter().flat_map(|(_, s)| &s.history).collect();
    records.sort_by(|a, b| (stage_rank(&a.stage), a.epoch).cmp(&(stage_rank(&b.stage), b.epoch)));
    let text: String = records.iter().map(|r| serde_json::to_string(r).expect("json") + "\n").collect();
    let path = dir.join("metrics.jsonl");
    let tmp = dir.join(".metrics.jsonl.tmp");
    std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, &path)).map_err(LearnError::io(path))
}

/// Orders the two phases of Finetune: the latent phase first.
fn stage_rank(stage: &str) -> (u8, &str) {
    (u8::from(stage.ends_with("/e2e")), stage)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folder killed after stage `b` committed an epoch but before its renames, beside a
    /// finished stage `a`: recovery (which any stage's resume runs first) finishes `b`'s renames
    /// instead of deleting its files, and deletes stray scratch files.
    #[test]
    fn recovery_finishes_every_stage_s_pending_renames() {
        let dir = std::env::temp_dir().join(format!("pgvl-recover-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let a = StageState { epochs_done: 2, finished: true, ..StageState::default() };
        write_json(&dir.join("state-a.json"), &a).unwrap();
        let scratch_name = ".last-b.safetensors.epoch-3.tmp";
        std::fs::write(dir.join(scratch_name), b"epoch 3").unwrap();
        std::fs::write(dir.join("last-b.safetensors"), b"epoch 2").unwrap();
        std::fs::write(dir.join(".stray.json.tmp"), b"x").unwrap();
        let b = StageState {
            epochs_done: 3,
            pending: vec![(scratch_name.into(), "last-b.safetensors".into())],
            ..StageState::default()
        };
        write_json(&dir.join("state-b.json"), &b).unwrap();
        recover(&dir).unwrap();
        assert_eq!(std::fs::read(dir.join("last-b.safetensors")).unwrap(), b"epoch 3");
        assert!(!dir.join(scratch_name).exists() && !dir.join(".stray.json.tmp").exists());
        let b: StageState = read_json(&dir.join("state-b.json")).unwrap();
        assert!(b.pending.is_empty());

        // A state file naming paths outside the folder, or files that are gone, is refused.
        for pending in [
            vec![("../x.tmp".to_string(), "last-b.safetensors".to_string())],
            vec![(".gone.epoch-4.tmp".to_string(), "optimizer-c.bin".to_string())],
        ] {
            let c = StageState { epochs_done: 4, pending, ..StageState::default() };
            write_json(&dir.join("state-c.json"), &c).unwrap();
            assert!(matches!(recover(&dir), Err(LearnError::BadCheckpoint { .. })));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn cosine_schedule_falls_from_lr_to_zero() {
        let lr = |step| Schedule::Cosine.lr(1e-3, step, 100);
        assert_eq!(lr(0), 1e-3);
        assert!((lr(50) - 0.5e-3).abs() < 1e-12, "{}", lr(50));
        assert!(lr(99) > 0.0 && lr(99) < 1e-6, "{}", lr(99));
        assert!((1..100).all(|s| lr(s) < lr(s - 1)), "strictly decreasing");
        assert_eq!(Schedule::Constant.lr(1e-3, 99, 100), 1e-3);
    }
}
