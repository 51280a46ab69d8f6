//! The training procedures: Eq. 1 (π_mp on `D_plan`), Eq. 2 (the autoencoder on `D_auto`),
//! Eq. 4 (π_img on `D_demo` in the six variants of Fig. 2), the two baselines of Section III,
//! and Algorithm 1 as one function.

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::tensor::activation::{log_softmax, softplus};
use burn::tensor::{Device, Tensor, TensorData};
use pgvl_world::{SplitMix64, derive_seed};
use serde::{Deserialize, Serialize};

use crate::architecture::{Architecture, Dims};
use crate::checkpoint::{CheckpointConfig, write_json};
use crate::fit::{Part, Saver, StageDir, Task, fit};
use crate::nn::{
    Autoencoder, Decoder, Encoder, EncoderConfig, EnvDecoder, Head, ImageBc, LatentMap, MAX_JOINT_COMPONENTS,
    MAX_MODES, MIN_STD, Mlp, PolicyConfig, PolicyNet, Visuomotor,
};
use crate::size::{Cost, check_fits};
use crate::weights::{Named, NamedTensor, WeightMap};
use crate::{
    Checkpoint, CheckpointKind, EpisodeSet, FitConfig, ImageSet, LearnError, Normalization, Result, Stats,
    TrainProgress,
};

mod autoencoder;
mod baselines;
mod policy;
mod visuomotor;

pub(crate) use autoencoder::bench_auto_task;
pub use autoencoder::{AutoencoderTrainConfig, train_autoencoder};
pub use baselines::{BaselineTrainConfig, train_env_decoder, train_image_bc};
pub(crate) use policy::bench_policy_task;
pub use policy::{PolicyTrainConfig, train_policy};
pub use visuomotor::{Variant, VisuomotorTrainConfig, train_visuomotor};

// --- batches -----------------------------------------------------------------------------------

/// Rows of a `[N, dim]` matrix, normalised by `stats`: `[B * dim]`.
fn gather(src: &[f32], dim: usize, rows: &[usize], stats: &Stats) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * dim);
    for &r in rows {
        for d in 0..dim {
            out.push(stats.norm(d, src[r * dim + d]));
        }
    }
    out
}

fn tensor2(v: Vec<f32>, b: usize, d: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [b, d]), device)
}

/// Images of `rows` as `[B, 1, H, W]` floats in [0, 1], converted in parallel over the rows.
fn images(src: &[u8], (h, w): (usize, usize), rows: &[usize], device: &Device) -> Tensor<4> {
    let hw = h * w;
    let mut v = Vec::new();
    crate::cpu::par_filled(&mut v, rows.len() * hw, hw, |k, out| {
        let r = rows[k];
        for (o, &p) in out.iter_mut().zip(&src[r * hw..(r + 1) * hw]) {
            *o = f32::from(p) / 255.0;
        }
    });
    Tensor::from_data(TensorData::new(v, [rows.len(), 1, h, w]), device)
}

/// The action targets of a policy head and how to score them.
#[derive(Debug, Clone)]
pub(crate) struct Actions {
    pub(crate) head: Head,
    /// Components of a `mixture` head.
    pub(crate) modes: usize,
    pub(crate) du: usize,
    pub(crate) stats: Stats,
    /// Whether actions are discrete (accuracy is then reported).
    pub(crate) discrete: bool,
}

/// The index of a discrete action (components in {-1, 0, 1}, the first most significant) among
/// the `3^du` outputs of a `joint` head.
fn joint_index(u: &[f32]) -> usize {
    u.iter().fold(0, |i, &v| i * 3 + class_of(v))
}

/// The class (0, 1, 2) of a discrete action component -1, 0 or 1.
fn class_of(v: f32) -> usize {
    (v.round().clamp(-1.0, 1.0) as i64 + 1) as usize
}

/// The first index of the largest value (NaN never wins).
fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] || v[best].is_nan() {
            best = i;
        }
    }
    best
}

impl Actions {
    /// The targets of policy head `p` for `du` action components normalised by `stats`.
    pub(crate) fn new(p: &PolicyConfig, du: usize, stats: Stats, discrete: bool) -> Self {
        Self { head: p.head, modes: p.modes, du, stats, discrete }
    }

    /// Normalised targets `[B * du]`.
    fn normalised(&self, u: &[f32]) -> Vec<f32> {
        u.iter().enumerate().map(|(i, &v)| self.stats.norm(i % self.du, v)).collect()
    }

    /// Eq. 1/4's loss for head outputs `out` `[B, outputs]` against raw actions `u` `[B * du]`:
    /// squared error on normalised actions (regression), the sum over action components of the
    /// 3-way cross-entropy (classification), the cross-entropy of the whole move (joint), or the
    /// mixture's negative log-likelihood of the normalised action (mixture).
    pub(crate) fn loss(&self, out: Tensor<2>, u: &[f32], device: &Device) -> Tensor<1> {
        let (b, du) = (u.len() / self.du, self.du);
        match self.head {
            Head::Regression => {
                let diff = out - tensor2(self.normalised(u), b, du, device);
                (diff.clone() * diff).sum_dim(1).mean()
            }
            Head::Classification => {
                let mut onehot = vec![0f32; b * du * 3];
                for (i, &v) in u.iter().enumerate() {
                    onehot[i * 3 + class_of(v)] = 1.0;
                }
                let t: Tensor<3> = Tensor::from_data(TensorData::new(onehot, [b, du, 3]), device);
                let logp = log_softmax(out.reshape([b, du, 3]), 2); // [B, du, 3]
                (logp * t).sum().neg().div_scalar(b as f32)
            }
            Head::Joint => {
                let n = Head::Joint.outputs(du, 0);
                let mut onehot = vec![0f32; b * n];
                for (r, row) in u.chunks(du).enumerate() {
                    onehot[r * n + joint_index(row)] = 1.0;
                }
                let logp = log_softmax(out, 1); // [B, 3^du]
                (logp * tensor2(onehot, b, n, device)).sum().neg().div_scalar(b as f32)
            }
            Head::Mixture => {
                let k = self.modes;
                let t: Tensor<3> = Tensor::from_data(TensorData::new(self.normalised(u), [b, 1, du]), device);
                let logits = out.clone().slice([0..b, 0..k]); // [B, K]
                let mean = out.clone().slice([0..b, k..k + k * du]).reshape([b, k, du]); // [B, K, du]
                let raw = out.slice([0..b, k + k * du..k * (1 + 2 * du)]).reshape([b, k, du]);
                let std = softplus(raw, 1.0).add_scalar(MIN_STD); // [B, K, du]
                let z = (t.repeat_dim(1, k) - mean) / std.clone(); // [B, K, du]
                // −log N(u; mean, std) of each component, less its constant du·ln(2π)/2: [B, K].
                let nll = ((z.clone() * z).mul_scalar(0.5) + std.log()).sum_dim(2).reshape([b, k]);
                let a = log_softmax(logits, 1) - nll; // log π_k + log N_k (+ const): [B, K]
                let top = a.clone().max_dim(1).detach(); // [B, 1]
                let lse = (a - top.clone()).exp().sum_dim(1).log() + top; // log p(u) (+ const): [B, 1]
                let half_log_2pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
                lse.mean().neg().add_scalar(du as f32 * half_log_2pi)
            }
        }
    }

    /// The actions the head outputs `out` `[B, outputs]` stand for: `[B * du]`, raw units (the
    /// mixture: the mean of each row's most likely component).
    pub(crate) fn decode(&self, out: Tensor<2>) -> Vec<f32> {
        let [b, width] = out.dims();
        let du = self.du;
        if self.head == Head::Classification {
            let idx = out.reshape([b, du, 3]).argmax(2); // [B, du, 1]
            let v: Vec<i64> = idx.into_data().convert::<i64>().try_to_vec::<i64>().expect("int");
            return v.into_iter().map(|k| k as f32 - 1.0).collect();
        }
        let v: Vec<f32> = out.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32");
        let denorm = |i: usize, x: f32| self.stats.denorm(i % du, x);
        match self.head {
            Head::Regression => v.iter().enumerate().map(|(i, &x)| denorm(i, x)).collect(),
            Head::Classification => unreachable!("decoded above"),
            Head::Joint => {
                let mut u = Vec::with_capacity(b * du);
                for row in v.chunks(width.max(1)) {
                    let i = argmax(row);
                    u.extend((0..du).map(|d| ((i / 3usize.pow((du - 1 - d) as u32)) % 3) as f32 - 1.0));
                }
                u
            }
            Head::Mixture => {
                let k = self.modes;
                let mut u = Vec::with_capacity(b * du);
                for row in v.chunks(width.max(1)) {
                    let best = argmax(&row[..k]);
                    u.extend((0..du).map(|d| denorm(d, row[k + best * du + d])));
                }
                u
            }
        }
    }

    /// How many of the `B` rows have every component right (discrete actions only).
    pub(crate) fn correct(&self, out: Tensor<2>, u: &[f32]) -> Option<usize> {
        if !self.discrete {
            return None;
        }
        let pred = self.decode(out);
        Some(
            pred.chunks(self.du)
                .zip(u.chunks(self.du))
                .filter(|(p, t)| p.iter().zip(*t).all(|(a, b)| a.round() == b.round()))
                .count(),
        )
    }
}

fn invalid(field: &str, value: impl ToString, expected: &str) -> LearnError {
    LearnError::InvalidConfig { field: field.into(), value: value.to_string(), expected: expected.into() }
}

/// Checks policy head `p` (at config key `field`, e.g. `policy.head`) against the actions.
fn check_head(p: &PolicyConfig, du: usize, discrete_actions: bool, field: &str) -> Result<()> {
    let hidden = field.rsplit_once('.').map_or("hidden".to_string(), |(pre, _)| format!("{pre}.hidden"));
    check_widths(&hidden, &p.hidden)?;
    let discrete_only = match p.head {
        Head::Classification => Some("classification"),
        Head::Joint => Some("joint"),
        Head::Regression | Head::Mixture => None,
    };
    if let Some(name) = discrete_only
        && !discrete_actions
    {
        return Err(invalid(
            field,
            format!("\"{name}\""),
            &format!("\"regression\" or \"mixture\": the {name} head needs discrete actions"),
        ));
    }
    if p.head == Head::Joint && du > MAX_JOINT_COMPONENTS {
        return Err(invalid(
            field,
            "\"joint\"",
            &format!("a head with at most {MAX_JOINT_COMPONENTS} action components (the actions have {du})"),
        ));
    }
    if p.head == Head::Mixture && !(1..=MAX_MODES).contains(&p.modes) {
        let modes = field.rsplit_once('.').map_or("modes".to_string(), |(pre, _)| format!("{pre}.modes"));
        return Err(invalid(&modes, p.modes, &format!("1 to {MAX_MODES} mixture components")));
    }
    Ok(())
}

/// Refuses a hidden layer of no units (`field`, e.g. `policy.hidden`): it could not train.
fn check_widths(field: &str, widths: &[usize]) -> Result<()> {
    if widths.contains(&0) {
        return Err(invalid(field, format!("{widths:?}"), "hidden layer widths of at least 1"));
    }
    Ok(())
}

/// The action statistics a policy head trains against: the training rows' for a head that
/// normalises actions, the identity for one that reads {-1, 0, 1}.
fn action_stats(head: Head, u: &[f32], du: usize, rows: &[usize]) -> Stats {
    if head.normalises_actions() { Stats::of(u, du, rows) } else { Stats::identity(du) }
}

// --- saving ---------------------------------------------------------------------------------------

/// Saves and loads any [`Named`] network under `prefix`, with `meta` in the file.
struct NamedSaver {
    device: Device,
    meta: BTreeMap<String, String>,
    /// Parameters to freeze again after loading (Latent phase).
    refreeze: bool,
}

fn weight_meta(kind: CheckpointKind) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("format".to_string(), "pgvl-weights".to_string()),
        ("kind".into(), kind.name().into()),
        ("generator".into(), format!("pgvl {}", env!("CARGO_PKG_VERSION"))),
    ])
}

fn export_prefixed<M: Named>(m: &M, prefix: &str) -> Vec<NamedTensor> {
    let mut out = Vec::new();
    m.export(prefix, &mut out);
    out
}

macro_rules! named_saver {
    ($t:ty, $refreeze:expr) => {
        impl Saver<$t> for NamedSaver {
            fn export(&self, model: &$t) -> Vec<NamedTensor> {
                export_prefixed(model, "")
            }
            fn import(&self, mut model: $t, weights: &WeightMap) -> Result<$t> {
                model.import("", weights, &self.device)?;
                let f: fn($t, bool) -> $t = $refreeze;
                Ok(f(model, self.refreeze))
            }
            fn meta(&self) -> &BTreeMap<String, String> {
                &self.meta
            }
        }
    };
}

named_saver!(PolicyNet, |m, _| m);
named_saver!(Autoencoder, |m, _| m);
named_saver!(ImageBc, |m, _| m);
named_saver!(EnvDecoder, |m, _| m);
named_saver!(Visuomotor, |m, freeze| if freeze { freeze_latent(m) } else { m });

/// The Latent variant's freezing: g_enc and π_mp fixed, only f_latent trains (Fig. 2).
fn freeze_latent(mut m: Visuomotor) -> Visuomotor {
    m.encoder = m.encoder.no_grad();
    m.policy = m.policy.no_grad();
    m
}

/// The skeleton every training procedure shares, after it has built its checkpoint config, its
/// normalisation and its network: `begin` writes `config.json` and `normalization.json` (or,
/// resuming, refuses a folder whose files differ), `fit` trains one phase, `finish` reads the
/// checkpoint back.
pub(crate) struct Stage<'a> {
    out: StageDir<'a>,
}

impl<'a> Stage<'a> {
    /// Starts the stage in `out.dir`.
    pub(crate) fn begin(out: StageDir<'a>, config: &CheckpointConfig, norm: &Normalization) -> Result<Self> {
        write_head(out.dir, config, norm, out.resume)?;
        Ok(Self { out })
    }

    /// Trains `model` on `task` as phase `phase` (`policy`, `finetune/latent`, ...) and returns
    /// the best epoch's model.
    pub(crate) fn fit<M: Module>(
        &self,
        phase: &str,
        model: M,
        task: &dyn Task<M>,
        saver: &dyn Saver<M>,
        cfg: &FitConfig,
        device: &Device,
    ) -> Result<M> {
        fit(phase, model, task, saver, cfg, device, self.out)
    }

    /// The finished checkpoint, read back.
    pub(crate) fn finish(self) -> Result<Checkpoint> {
        Checkpoint::open(self.out.dir)
    }
}

/// Writes `config.json` and `normalization.json` before training starts. With `resume`, a
/// folder that already holds them must hold the same ones (the same data, config, pgvl version
/// and backend), or the run would continue one training with another's settings.
fn write_head(dir: &Path, config: &CheckpointConfig, norm: &Normalization, resume: bool) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(LearnError::io(dir))?;
    if resume {
        for (file, new) in [("config.json", as_written(config)), ("normalization.json", as_written(norm))] {
            let path = dir.join(file);
            if !path.exists() {
                continue;
            }
            let old: serde_json::Value = crate::checkpoint::read_json(&path)?;
            if let Some((key, was, now)) = first_difference(&old, &new, "") {
                return Err(LearnError::ResumeMismatch { path, key, was, now });
            }
        }
    }
    write_json(&dir.join("config.json"), config)?;
    write_json(&dir.join("normalization.json"), norm)
}

/// `v` as its JSON file holds it: through the text, so that f32 values compare in their
/// shortest form, as they were written.
fn as_written(v: &impl Serialize) -> serde_json::Value {
    serde_json::from_str(&serde_json::to_string(v).expect("serialisable")).expect("pgvl's own JSON")
}

/// The first key (dotted) whose value differs between two JSON documents, with both values.
fn first_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    at: &str,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    let short = |v: Option<&Value>| {
        v.map_or("(absent)".to_string(), |v| {
            let text = v.to_string();
            if text.chars().count() > 60 {
                format!("{}…", text.chars().take(60).collect::<String>())
            } else {
                text
            }
        })
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let key = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, &key),
                    (p, q) => Some((key, short(p), short(q))),
                }
            })
        }
        _ if a == b => None,
        _ => Some((
            if at.is_empty() { "(whole file)".into() } else { at.to_string() },
            short(Some(a)),
            short(Some(b)),
        )),
    }
}

fn to_json(v: &impl Serialize) -> serde_json::Value {
    serde_json::to_value(v).expect("serialisable")
}

// --- shared by the image stages ---------------------------------------------------------------

/// A network that maps (normalised x, image) to policy-head outputs.
pub(crate) trait ImagePolicy {
    fn act(&self, x: Tensor<2>, image: Tensor<4>) -> Tensor<2>;
}

impl ImagePolicy for Visuomotor {
    fn act(&self, x: Tensor<2>, image: Tensor<4>) -> Tensor<2> {
        self.forward(x, image)
    }
}

impl ImagePolicy for ImageBc {
    fn act(&self, x: Tensor<2>, image: Tensor<4>) -> Tensor<2> {
        self.forward(x, image)
    }
}

/// Demonstration rows for Eq. 4: from images, or from cached latents (frozen encoder).
struct DemoTask<'a> {
    set: &'a EpisodeSet,
    rows: [Vec<usize>; 2],
    x_stats: &'a Stats,
    actions: Actions,
    /// z of every demo step, `[N, latent]`, when the encoder is frozen.
    latents: Option<(Vec<f32>, usize)>,
}

impl DemoTask<'_> {
    fn ids(&self, part: Part, rows: &[usize]) -> Vec<usize> {
        rows.iter().map(|&r| self.rows[part as usize][r]).collect()
    }
    fn x_u(&self, ids: &[usize], device: &Device) -> (Tensor<2>, Vec<f32>) {
        let (dx, du) = (self.set.dx, self.set.du);
        let x = tensor2(gather(&self.set.x, dx, ids, self.x_stats), ids.len(), dx, device);
        (x, ids.iter().flat_map(|&r| self.set.u[r * du..(r + 1) * du].iter().copied()).collect())
    }
    fn image_batch(&self, ids: &[usize], device: &Device) -> Tensor<4> {
        images(self.set.image.as_ref().expect("checked: demo has images"), self.set.image_hw, ids, device)
    }
    fn out<M: ImagePolicy>(
        &self,
        model: &M,
        part: Part,
        rows: &[usize],
        device: &Device,
    ) -> (Tensor<2>, Vec<f32>) {
        let ids = self.ids(part, rows);
        let (x, u) = self.x_u(&ids, device);
        (model.act(x, self.image_batch(&ids, device)), u)
    }
}

/// E2E rows: images through the whole network.
struct ImageTask<'a>(DemoTask<'a>);

impl<M: ImagePolicy> Task<M> for ImageTask<'_> {
    fn rows(&self, part: Part) -> usize {
        self.0.rows[part as usize].len()
    }
    fn loss(&self, model: &M, part: Part, rows: &[usize], device: &Device) -> Tensor<1> {
        let (out, u) = self.0.out(model, part, rows, device);
        self.0.actions.loss(out, &u, device)
    }
    fn correct(&self, model: &M, part: Part, rows: &[usize], device: &Device) -> Option<usize> {
        let (out, u) = self.0.out(model, part, rows, device);
        self.0.actions.correct(out, &u)
    }
}

fn check_demo(demo: &EpisodeSet, policy: &Checkpoint, image_hw: Option<(usize, usize)>) -> Result<()> {
    policy.expect_kind(CheckpointKind::Policy, "--init")?;
    demo.expect_world(&policy.config.world, image_hw)?;
    let d = policy.config.dims;
    if (demo.dx, demo.du, demo.dy) != (d.dx, d.du, d.dy) {
        return Err(LearnError::DatasetMismatch {
            path: demo.path.clone(),
            reason: format!(
                "x, u, y have {}, {}, {} columns; the π_mp checkpoint {} was trained on {}, {}, {}",
                demo.dx,
                demo.du,
                demo.dy,
                policy.dir.display(),
                d.dx,
                d.du,
                d.dy
            ),
        });
    }
    if demo.image.is_none() {
        return Err(LearnError::DatasetMismatch {
            path: demo.path.clone(),
            reason: "no `image` tensor".into(),
        });
    }
    Ok(())
}

/// Rebuilds a checkpoint's π_mp.
pub(crate) fn load_policy(ckpt: &Checkpoint, prefix: &str, device: &Device) -> Result<PolicyNet> {
    let cfg = ckpt.config.architecture.policy().cloned().ok_or_else(|| LearnError::BadCheckpoint {
        path: ckpt.dir.clone(),
        reason: "config.json has no policy architecture".into(),
    })?;
    let d = ckpt.config.dims;
    let mut p = PolicyNet::new(&cfg, d.dx, d.dy, d.du, &mut SplitMix64::new(0), device);
    p.import(prefix, &ckpt.weights, device)?;
    Ok(p)
}

/// Rebuilds a checkpoint's encoder.
pub(crate) fn load_encoder(
    ckpt: &Checkpoint,
    prefix: &str,
    device: &Device,
) -> Result<(Encoder, EncoderConfig)> {
    let cfg = ckpt.config.architecture.encoder().cloned().ok_or_else(|| LearnError::BadCheckpoint {
        path: ckpt.dir.clone(),
        reason: "config.json has no encoder architecture".into(),
    })?;
    let d = ckpt.config.dims;
    let mut e = Encoder::new(&cfg, d.h, d.w, &mut SplitMix64::new(0), device)?;
    e.import(prefix, &ckpt.weights, device)?;
    Ok((e, cfg))
}

// --- Algorithm 1 -------------------------------------------------------------------------------------------

/// The settings of [`pgvl_algorithm_1`]: each stage's training config and the variant.
#[derive(Debug, Clone)]
pub struct Algorithm1Config {
    /// π_mp (Eq. 1).
    pub policy: PolicyTrainConfig,
    /// The autoencoder (Eq. 2).
    pub autoencoder: AutoencoderTrainConfig,
    /// π_img (Eq. 4).
    pub visuomotor: VisuomotorTrainConfig,
    /// Which of the six variants π_img is.
    pub variant: Variant,
}

/// Algorithm 1 (Planner Guided Visual Learning), line by line, into `dir/policy`,
/// `dir/autoencoder` and `dir/visuomotor`. Returns the visual policy π_img's checkpoint.
pub fn pgvl_algorithm_1(
    d_plan: &EpisodeSet,
    d_demo: &EpisodeSet,
    d_auto: &ImageSet,
    cfg: &Algorithm1Config,
    dir: &Path,
    progress: &dyn TrainProgress,
) -> Result<Checkpoint> {
    let at = |name: &str| dir.join(name);
    // Train π_mp with D_plan on L_mp(θ) (Equation 1)
    let pi_mp = train_policy(d_plan, &cfg.policy, StageDir::new(&at("policy")).progress(progress))?;
    // Train autoencoder models g_enc and g_dec with D_auto on L_auto(ρ, φ) (Equation 2)
    let autoencoder =
        train_autoencoder(d_auto, &cfg.autoencoder, StageDir::new(&at("autoencoder")).progress(progress))?;
    // Initialize π_img with g_enc and π_mp (Equation 3); fine-tune π_img with D_demo on L_img (Equation 4)
    let out = at("visuomotor");
    train_visuomotor(
        d_demo,
        &pi_mp,
        &autoencoder,
        cfg.variant,
        &cfg.visuomotor,
        StageDir::new(&out).progress(progress),
    )
}

// --- constructors for the benchmark -------------------------------------------------------------------------

/// The E2E visuomotor task on given training rows (benchmark).
pub(crate) fn bench_demo_task<'a>(
    set: &'a EpisodeSet,
    rows: Vec<usize>,
    x_stats: &'a Stats,
    actions: Actions,
) -> impl Task<Visuomotor> + 'a {
    ImageTask(DemoTask { set, rows: [rows, vec![]], x_stats, actions, latents: None })
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::optim::GradientsParams;

    fn net(device: &Device) -> Visuomotor {
        let mut rng = SplitMix64::new(1);
        let ecfg = EncoderConfig { channels: vec![2, 2], latent: 4 };
        Visuomotor {
            encoder: Encoder::new(&ecfg, 8, 8, &mut rng, device).unwrap(),
            latent: LatentMap::new(4, &[4], 2, &mut rng, device),
            policy: PolicyNet::new(
                &PolicyConfig { hidden: vec![4], head: Head::Regression, ..PolicyConfig::default() },
                2,
                2,
                2,
                &mut rng,
                device,
            ),
            xy: false,
        }
    }

    fn grads_of(m: &Visuomotor, device: &Device) -> (bool, bool) {
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.5f32; 4], [2, 2]), device);
        let img = Tensor::<4>::from_data(TensorData::new(vec![0.5f32; 128], [2, 1, 8, 8]), device);
        let mut g = GradientsParams::from_grads(m.forward(x, img).sum().backward(), m);
        let enc = g.remove::<4>(m.encoder.convs[0].weight.id).is_some();
        let lat = g.remove::<2>(m.latent.mlp.layers[0].weight.id).is_some();
        (enc, lat)
    }

    #[test]
    fn the_chained_forward_pass_is_the_encoder_then_forward_latent_bit_for_bit() {
        let device = crate::device();
        let mut rng = SplitMix64::new(8);
        let values =
            |n: usize, rng: &mut SplitMix64| (0..n).map(|_| rng.uniform() as f32).collect::<Vec<_>>();
        let x = Tensor::<2>::from_data(TensorData::new(values(6, &mut rng), [3, 2]), &device);
        let img = Tensor::<4>::from_data(TensorData::new(values(192, &mut rng), [3, 1, 8, 8]), &device);
        for xy in [false, true] {
            let mut m = net(&device);
            if xy {
                m.xy = true;
                m.latent = LatentMap::new(4, &[4], 4, &mut rng, &device);
            }
            let run = |chained: bool| {
                let out = if chained {
                    m.forward(x.clone(), img.clone())
                } else {
                    m.forward_latent(x.clone(), m.encoder.forward(img.clone()))
                };
                let mut g = GradientsParams::from_grads((out.clone() * out.clone()).sum().backward(), &m);
                let mut grads = vec![out.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()];
                for l in m.latent.mlp.layers.iter().chain(m.policy.mlp.layers.iter()).chain([&m.encoder.fc]) {
                    grads.push(
                        g.remove::<2>(l.weight.id)
                            .unwrap()
                            .into_data()
                            .convert::<f32>()
                            .try_to_vec::<f32>()
                            .unwrap(),
                    );
                }
                grads.push(
                    g.remove::<4>(m.encoder.convs[0].weight.id)
                        .unwrap()
                        .into_data()
                        .convert::<f32>()
                        .try_to_vec::<f32>()
                        .unwrap(),
                );
                grads
            };
            assert_eq!(run(true), run(false), "xy {xy}");
        }
    }

    /// `head` (`modes` components) trained full-batch on inputs `x` `[N, 1]` and actions `u`
    /// `[N * du]`; the decoded actions on `probe` `[M, 1]` and the head outputs there.
    fn fit_head(
        head: Head,
        modes: usize,
        du: usize,
        x: &[f32],
        u: &[f32],
        probe: &[f32],
    ) -> (Vec<f32>, Vec<f32>) {
        let device = crate::device();
        let p = PolicyConfig { hidden: vec![32, 32], head, modes };
        let actions = Actions::new(&p, du, Stats::identity(du), true);
        let mut mlp = Mlp::new(&p.sizes(1, du), &mut SplitMix64::new(5), &device);
        let mut optim = crate::cpu::adam();
        let xs = tensor2(x.to_vec(), x.len(), 1, &device);
        for _ in 0..400 {
            let loss = actions.loss(mlp.forward(xs.clone()), u, &device);
            let grads = GradientsParams::from_grads(loss.backward(), &mlp);
            mlp = optim.step(1e-2, mlp, grads);
        }
        let out = mlp.forward(tensor2(probe.to_vec(), probe.len(), 1, &device));
        let raw = out.clone().into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
        (actions.decode(out), raw)
    }

    #[test]
    fn mixture_head_recovers_both_modes_where_squared_error_predicts_their_mean() {
        // Whatever x is, half the actions are +1 and half −1 (every other row).
        let mut rng = SplitMix64::new(3);
        let x: Vec<f32> = (0..400).map(|_| rng.uniform() as f32 * 2.0 - 1.0).collect();
        let u: Vec<f32> = (0..400).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let probe = [-0.9f32, -0.3, 0.0, 0.4, 0.8];
        let (mse, _) = fit_head(Head::Regression, 1, 1, &x, &u, &probe);
        for a in &mse {
            assert!(a.abs() < 0.2, "squared error predicts the modes' mean 0, not {a}");
        }
        let (mix, raw) = fit_head(Head::Mixture, 2, 1, &x, &u, &probe);
        for (a, row) in mix.iter().zip(raw.chunks(6)) {
            assert!((a.abs() - 1.0).abs() < 0.1, "the mixture acts on a mode (±1), not {a}");
            let (l0, l1) = (row[0], row[1]);
            let w0 = 1.0 / (1.0 + (l1 - l0).exp());
            assert!((0.3..0.7).contains(&w0), "both modes weigh about a half, not {w0} and {}", 1.0 - w0);
            let mut means = [row[2], row[3]];
            means.sort_by(f32::total_cmp);
            assert!((means[0] + 1.0).abs() < 0.1 && (means[1] - 1.0).abs() < 0.1, "means {means:?}");
            let std = |r: f32| (1.0 + r.exp()).ln() + MIN_STD;
            assert!(std(row[4]) < 0.2 && std(row[5]) < 0.2, "each mode is narrow: {row:?}");
        }
    }

    #[test]
    fn joint_head_acts_on_the_likeliest_move_where_per_component_heads_combine_two() {
        // Moves (1, −1) 40 %, (−1, 1) 35 %, (−1, −1) 25 %: each component on its own is −1 more
        // often, so the per-component head picks (−1, −1), the rarest move; the joint one the
        // likeliest, (1, −1).
        let pattern: [[f32; 2]; 20] = std::array::from_fn(|i| match i {
            0..8 => [1.0, -1.0],
            8..15 => [-1.0, 1.0],
            _ => [-1.0, -1.0],
        });
        // Whole blocks of the pattern at each of three inputs, so that those are its
        // frequencies at every input the heads are asked about.
        let probe = [-0.7f32, 0.1, 0.6];
        let x: Vec<f32> = (0..600).map(|i| probe[(i / 20) % 3]).collect();
        let u: Vec<f32> = (0..600).flat_map(|i| pattern[i % 20]).collect();
        let (joint, _) = fit_head(Head::Joint, 0, 2, &x, &u, &probe);
        let (each, _) = fit_head(Head::Classification, 0, 2, &x, &u, &probe);
        for i in 0..probe.len() {
            assert_eq!(&joint[2 * i..2 * i + 2], &[1.0, -1.0], "joint at {}", probe[i]);
            assert_eq!(&each[2 * i..2 * i + 2], &[-1.0, -1.0], "per component at {}", probe[i]);
        }
    }

    #[test]
    fn head_losses_are_their_hand_computed_values() {
        let device = crate::device();
        let loss = |p: &PolicyConfig, du: usize, out: Vec<f32>, u: &[f32]| {
            let a = Actions::new(p, du, Stats::identity(du), true);
            let n = out.len();
            a.loss(tensor2(out, 1, n, &device), u, &device).into_scalar::<f32>()
        };
        // Nine equal logits: ln 9, whatever the move.
        let joint = PolicyConfig { head: Head::Joint, ..PolicyConfig::default() };
        assert!((loss(&joint, 2, vec![0.0; 9], &[1.0, 0.0]) - 9f32.ln()).abs() < 1e-5);
        // One logit of 3 at index 5 = (0, 1) (1·3 + 2): −log softmax at 5.
        let mut out = vec![0.0f32; 9];
        out[5] = 3.0;
        let want = (8.0 + 3f32.exp()).ln() - 3.0;
        assert!((loss(&joint, 2, out.clone(), &[0.0, 1.0]) - want).abs() < 1e-5);
        let a = Actions::new(&joint, 2, Stats::identity(2), true);
        assert_eq!(a.decode(tensor2(out, 1, 9, &device)), vec![0.0, 1.0]);
        // One component of mean 0 and softplus(r) + MIN_STD = 1: the standard normal's
        // −log density at 0.5, ln(2π)/2 + 0.125; two equal components give the same.
        let r = ((1.0 - MIN_STD).exp() - 1.0).ln();
        let one = PolicyConfig { head: Head::Mixture, modes: 1, ..PolicyConfig::default() };
        let want = 0.5 * (2.0 * std::f32::consts::PI).ln() + 0.125;
        assert!((loss(&one, 1, vec![0.0, 0.0, r], &[0.5]) - want).abs() < 1e-5);
        let two = PolicyConfig { modes: 2, ..one };
        assert!((loss(&two, 1, vec![0.7, 0.7, 0.0, 0.0, r, r], &[0.5]) - want).abs() < 1e-5);
        // The most likely component's mean, in raw units.
        let a = Actions::new(&two, 1, Stats { mean: vec![10.0], std: vec![2.0] }, false);
        assert_eq!(a.decode(tensor2(vec![0.1, 0.9, -1.0, 1.5, r, r], 1, 6, &device)), vec![13.0]);
    }

    #[test]
    fn heads_that_cannot_fit_the_actions_are_refused() {
        let head = |head, modes| PolicyConfig { head, modes, ..PolicyConfig::default() };
        let err = check_head(&head(Head::Joint, 5), 3, false, "policy.head").unwrap_err().to_string();
        assert!(err.contains("policy.head") && err.contains("discrete"), "{err}");
        let err = check_head(&head(Head::Joint, 5), 7, true, "policy.head").unwrap_err().to_string();
        assert!(err.contains("at most 6"), "{err}");
        let err = check_head(&head(Head::Mixture, 0), 2, false, "policy.head").unwrap_err().to_string();
        assert!(err.contains("policy.modes") && err.contains("1 to 64"), "{err}");
        assert!(check_head(&head(Head::Mixture, 3), 2, false, "policy.head").is_ok());
        assert!(check_head(&head(Head::Joint, 5), 2, true, "head").is_ok());
    }

    #[test]
    fn freezing_is_undone_by_reimporting() {
        let device = crate::device();
        let m = freeze_latent(net(&device));
        assert_eq!(grads_of(&m, &device), (false, true), "Latent: only f_latent gets gradients");
        let saver = NamedSaver { device: device.clone(), meta: BTreeMap::new(), refreeze: false };
        let w = WeightMap::from_tensors(Saver::<Visuomotor>::export(&saver, &m));
        let m = Saver::<Visuomotor>::import(&saver, m, &w).unwrap();
        assert_eq!(grads_of(&m, &device), (true, true), "E2E after Latent: everything gets gradients");
    }
}
