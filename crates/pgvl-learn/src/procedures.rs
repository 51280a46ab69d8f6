//! The training procedures: Eq. 1 (π_mp on `D_plan`), Eq. 2 (the autoencoder on `D_auto`),
//! Eq. 4 (π_img on `D_demo` in the six variants of Fig. 2), the two baselines of Section III,
//! and Algorithm 1 as one function.

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor, TensorData};
use pgvl_world::{SplitMix64, derive_seed};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{Architecture, CheckpointConfig, Dims, write_json};
use crate::fit::{Part, Saver, Task, fit};
use crate::nn::{
    Autoencoder, Decoder, Encoder, EncoderConfig, EnvDecoder, Head, ImageBc, LatentMap, Mlp, PolicyConfig,
    PolicyNet, Visuomotor,
};
use crate::size::{Cost, check_fits};
use crate::weights::{Named, NamedTensor, WeightMap};
use crate::{
    Checkpoint, CheckpointKind, EpisodeSet, FitConfig, ImageSet, LearnError, Normalization, Result, Stats,
    TrainProgress,
};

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

/// Images of `rows` as `[B, 1, H, W]` floats in [0, 1].
fn images(src: &[u8], (h, w): (usize, usize), rows: &[usize], device: &Device) -> Tensor<4> {
    let hw = h * w;
    let mut v = Vec::with_capacity(rows.len() * hw);
    for &r in rows {
        v.extend(src[r * hw..(r + 1) * hw].iter().map(|&p| f32::from(p) / 255.0));
    }
    Tensor::from_data(TensorData::new(v, [rows.len(), 1, h, w]), device)
}

/// The action targets of a policy head and how to score them.
#[derive(Debug, Clone)]
pub(crate) struct Actions {
    pub(crate) head: Head,
    pub(crate) du: usize,
    pub(crate) stats: Stats,
    /// Whether actions are discrete (accuracy is then reported).
    pub(crate) discrete: bool,
}

impl Actions {
    /// Eq. 1/4's loss for head outputs `out` `[B, outputs]` against raw actions `u` `[B * du]`:
    /// squared error on normalised actions (regression) or the sum over action components of
    /// the 3-way cross-entropy (classification).
    pub(crate) fn loss(&self, out: Tensor<2>, u: &[f32], device: &Device) -> Tensor<1> {
        let b = u.len() / self.du;
        match self.head {
            Head::Regression => {
                let t: Vec<f32> =
                    u.iter().enumerate().map(|(i, &v)| self.stats.norm(i % self.du, v)).collect();
                let diff = out - tensor2(t, b, self.du, device);
                (diff.clone() * diff).sum_dim(1).mean()
            }
            Head::Classification => {
                let mut onehot = vec![0f32; b * self.du * 3];
                for (i, &v) in u.iter().enumerate() {
                    onehot[i * 3 + (v.round().clamp(-1.0, 1.0) as i64 + 1) as usize] = 1.0;
                }
                let t: Tensor<3> = Tensor::from_data(TensorData::new(onehot, [b, self.du, 3]), device);
                let logp = log_softmax(out.reshape([b, self.du, 3]), 2); // [B, du, 3]
                (logp * t).sum().neg().div_scalar(b as f32)
            }
        }
    }

    /// The actions the head outputs `out` `[B, outputs]` stand for: `[B * du]`, raw units.
    pub(crate) fn decode(&self, out: Tensor<2>) -> Vec<f32> {
        let b = out.dims()[0];
        match self.head {
            Head::Regression => {
                let v: Vec<f32> = out.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32");
                v.iter().enumerate().map(|(i, &x)| self.stats.denorm(i % self.du, x)).collect()
            }
            Head::Classification => {
                let idx = out.reshape([b, self.du, 3]).argmax(2); // [B, du, 1]
                let v: Vec<i64> = idx.into_data().convert::<i64>().try_to_vec::<i64>().expect("int");
                v.into_iter().map(|k| k as f32 - 1.0).collect()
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

fn check_head(head: Head, discrete_actions: bool, field: &str) -> Result<()> {
    if head == Head::Classification && !discrete_actions {
        return Err(invalid(
            field,
            "\"classification\"",
            "\"regression\": the classification head needs discrete actions",
        ));
    }
    Ok(())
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

/// Writes `config.json` and `normalization.json` before training starts. With `resume`, a
/// folder that already holds them must hold the same ones (the same data, config, pgvl version
/// and backend), or the run would continue one training with another's settings.
fn write_head(dir: &Path, config: &CheckpointConfig, norm: &Normalization, resume: bool) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(LearnError::io(dir))?;
    if resume {
        // Through the text, as the files hold it (f32 values in their shortest form).
        let reparse = |v: &dyn erased::Json| -> serde_json::Value {
            serde_json::from_str(&v.text()).expect("pgvl's own JSON")
        };
        for (file, new) in [("config.json", reparse(config)), ("normalization.json", reparse(norm))] {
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

mod erased {
    /// A value written as JSON text, for comparing it with a file through one code path.
    pub(super) trait Json {
        fn text(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn text(&self) -> String {
            serde_json::to_string(self).expect("serialisable")
        }
    }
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

// --- Eq. 1: π_mp ------------------------------------------------------------------------------------

/// Settings of Eq. 1's stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyTrainConfig {
    /// π_mp's architecture.
    pub policy: PolicyConfig,
    /// Optimisation.
    pub fit: FitConfig,
}

impl Default for PolicyTrainConfig {
    fn default() -> Self {
        Self {
            policy: PolicyConfig::default(),
            fit: FitConfig { epochs: 30, batch_size: 256, ..FitConfig::default() },
        }
    }
}

struct PolicyTask<'a> {
    set: &'a EpisodeSet,
    rows: [Vec<usize>; 2],
    norm: &'a Normalization,
    actions: Actions,
}

impl PolicyTask<'_> {
    fn batch(&self, part: Part, rows: &[usize], device: &Device) -> (Tensor<2>, Vec<f32>) {
        let ids: Vec<usize> = rows.iter().map(|&r| self.rows[part as usize][r]).collect();
        let (dx, dy, du) = (self.set.dx, self.set.dy, self.set.du);
        let x = gather(&self.set.x, dx, &ids, &self.norm.x);
        let y = gather(&self.set.y, dy, &ids, &self.norm.y);
        let mut xy = Vec::with_capacity(ids.len() * (dx + dy));
        for i in 0..ids.len() {
            xy.extend_from_slice(&x[i * dx..(i + 1) * dx]);
            xy.extend_from_slice(&y[i * dy..(i + 1) * dy]);
        }
        let u = ids.iter().flat_map(|&r| self.set.u[r * du..(r + 1) * du].iter().copied()).collect();
        (tensor2(xy, ids.len(), dx + dy, device), u)
    }
}

impl Task<PolicyNet> for PolicyTask<'_> {
    fn rows(&self, part: Part) -> usize {
        self.rows[part as usize].len()
    }
    fn loss(&self, model: &PolicyNet, part: Part, rows: &[usize], device: &Device) -> Tensor<1> {
        let (xy, u) = self.batch(part, rows, device);
        self.actions.loss(model.forward(xy), &u, device)
    }
    fn correct(&self, model: &PolicyNet, part: Part, rows: &[usize], device: &Device) -> Option<usize> {
        let (xy, u) = self.batch(part, rows, device);
        self.actions.correct(model.forward(xy), &u)
    }
}

/// Eq. 1: trains π_mp(x, y) → u on the planner dataset into the checkpoint folder `dir`.
pub fn train_policy(
    plan: &EpisodeSet,
    cfg: &PolicyTrainConfig,
    dir: &Path,
    resume: bool,
    progress: &dyn TrainProgress,
) -> Result<Checkpoint> {
    cfg.fit.validate("fit")?;
    check_head(cfg.policy.head, plan.discrete_actions, "policy.head")?;
    let cost = Cost::policy(&cfg.policy, plan.dx + plan.dy, plan.du);
    check_fits("π_mp", "policy.hidden, fit.batch_size", cost.train_bytes(cfg.fit.batch_size))?;
    let device = crate::device();
    let (train, val) = plan.split_by_episode(cfg.fit.val_fraction, cfg.fit.seed);
    let norm = Normalization {
        x: Stats::of(&plan.x, plan.dx, &train),
        y: Stats::of(&plan.y, plan.dy, &train),
        u: match cfg.policy.head {
            Head::Classification => Stats::identity(plan.du),
            Head::Regression => Stats::of(&plan.u, plan.du, &train),
        },
    };
    let config = CheckpointConfig::new(
        CheckpointKind::Policy,
        &plan.world,
        &plan.world_config,
        Dims { dx: plan.dx, du: plan.du, dy: plan.dy, h: 0, w: 0 },
        Architecture { policy: Some(cfg.policy.clone()), ..Architecture::default() },
        to_json(cfg),
        &plan.path,
    );
    write_head(dir, &config, &norm, resume)?;
    let mut rng = SplitMix64::new(derive_seed(cfg.fit.seed, 101));
    let model = PolicyNet::new(&cfg.policy, plan.dx, plan.dy, plan.du, &mut rng, &device);
    let task = PolicyTask {
        set: plan,
        rows: [train, val],
        norm: &norm,
        actions: Actions {
            head: cfg.policy.head,
            du: plan.du,
            stats: norm.u.clone(),
            discrete: plan.discrete_actions,
        },
    };
    let saver =
        NamedSaver { device: device.clone(), meta: weight_meta(CheckpointKind::Policy), refreeze: false };
    fit("policy", model, &task, &saver, &cfg.fit, &device, dir, resume, progress)?;
    Checkpoint::open(dir)
}

// --- Eq. 2: the autoencoder ------------------------------------------------------------------------------

/// Settings of Eq. 2's stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutoencoderTrainConfig {
    /// The encoder's (and mirrored decoder's) architecture.
    pub encoder: EncoderConfig,
    /// Optimisation.
    pub fit: FitConfig,
}

impl Default for AutoencoderTrainConfig {
    fn default() -> Self {
        Self {
            encoder: EncoderConfig::default(),
            fit: FitConfig { epochs: 30, batch_size: 128, lr: 3e-3, ..FitConfig::default() },
        }
    }
}

struct AutoTask<'a> {
    set: &'a ImageSet,
    rows: [Vec<usize>; 2],
}

impl Task<Autoencoder> for AutoTask<'_> {
    fn rows(&self, part: Part) -> usize {
        self.rows[part as usize].len()
    }
    fn loss(&self, model: &Autoencoder, part: Part, rows: &[usize], device: &Device) -> Tensor<1> {
        let ids: Vec<usize> = rows.iter().map(|&r| self.rows[part as usize][r]).collect();
        let img = images(&self.set.images, (self.set.h, self.set.w), &ids, device); // [B, 1, H, W]
        crate::cpu::mse(model.forward(img.clone()), img) // Eq. 2, per pixel
    }
}

/// Eq. 2: trains g_enc and g_dec on unlabelled images into `dir`.
pub fn train_autoencoder(
    auto: &ImageSet,
    cfg: &AutoencoderTrainConfig,
    dir: &Path,
    resume: bool,
    progress: &dyn TrainProgress,
) -> Result<Checkpoint> {
    cfg.fit.validate("fit")?;
    cfg.encoder.final_side(auto.h, auto.w)?;
    let cost = Cost::encoder(&cfg.encoder, auto.h, auto.w) + Cost::decoder(&cfg.encoder, auto.h, auto.w);
    check_fits(
        "the autoencoder",
        "encoder.channels, encoder.latent, fit.batch_size",
        cost.train_bytes(cfg.fit.batch_size),
    )?;
    let device = crate::device();
    let mut order: Vec<usize> = (0..auto.len()).collect();
    crate::data::shuffle(&mut order, derive_seed(cfg.fit.seed, 7));
    let n_val = ((auto.len() as f64) * cfg.fit.val_fraction).round() as usize;
    let (val, train) = order.split_at(n_val.min(auto.len().saturating_sub(1)));
    let norm = Normalization { x: Stats::identity(0), y: Stats::identity(0), u: Stats::identity(0) };
    let config = CheckpointConfig::new(
        CheckpointKind::Autoencoder,
        &auto.world,
        "",
        Dims { dx: 0, du: 0, dy: 0, h: auto.h, w: auto.w },
        Architecture { encoder: Some(cfg.encoder.clone()), ..Architecture::default() },
        to_json(cfg),
        &auto.path,
    );
    write_head(dir, &config, &norm, resume)?;
    let mut rng = SplitMix64::new(derive_seed(cfg.fit.seed, 102));
    let model = Autoencoder {
        encoder: Encoder::new(&cfg.encoder, auto.h, auto.w, &mut rng, &device)?,
        decoder: Decoder::new(&cfg.encoder, auto.h, auto.w, &mut rng, &device)?,
    };
    let task = AutoTask { set: auto, rows: [train.to_vec(), val.to_vec()] };
    let saver = NamedSaver {
        device: device.clone(),
        meta: weight_meta(CheckpointKind::Autoencoder),
        refreeze: false,
    };
    fit("autoencoder", model, &task, &saver, &cfg.fit, &device, dir, resume, progress)?;
    Checkpoint::open(dir)
}

// --- Eq. 3-4: the visuomotor policy ------------------------------------------------------------------------

/// The six training variants of Fig. 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Variant {
    /// Only f_latent trains (g_enc and π_mp frozen); f_latent predicts y.
    #[serde(rename = "latent/y")]
    LatentY,
    /// Everything trains; f_latent predicts y.
    #[serde(rename = "e2e/y")]
    E2eY,
    /// Latent epochs, then E2E epochs; f_latent predicts y.
    #[serde(rename = "finetune/y")]
    FinetuneY,
    /// As Latent/y, but f_latent predicts (x, y).
    #[serde(rename = "latent/xy")]
    LatentXy,
    /// As E2E/y, but f_latent predicts (x, y).
    #[serde(rename = "e2e/xy")]
    E2eXy,
    /// As Finetune/y, but f_latent predicts (x, y).
    #[serde(rename = "finetune/xy")]
    FinetuneXy,
}

impl Variant {
    /// All six, in the paper's order.
    pub const ALL: [Variant; 6] = [
        Variant::LatentY,
        Variant::E2eY,
        Variant::FinetuneY,
        Variant::LatentXy,
        Variant::E2eXy,
        Variant::FinetuneXy,
    ];

    /// The name used on the command line (`latent/y`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::LatentY => "latent/y",
            Self::E2eY => "e2e/y",
            Self::FinetuneY => "finetune/y",
            Self::LatentXy => "latent/xy",
            Self::E2eXy => "e2e/xy",
            Self::FinetuneXy => "finetune/xy",
        }
    }

    /// Parses a command-line name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == s)
    }

    /// Whether f_latent predicts (x, y).
    pub fn xy(self) -> bool {
        matches!(self, Self::LatentXy | Self::E2eXy | Self::FinetuneXy)
    }

    fn phases(self) -> (bool, bool) {
        match self {
            Self::LatentY | Self::LatentXy => (true, false),
            Self::E2eY | Self::E2eXy => (false, true),
            Self::FinetuneY | Self::FinetuneXy => (true, true),
        }
    }
}

/// Settings of Eq. 4's stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisuomotorTrainConfig {
    /// Hidden widths of f_latent.
    pub latent_hidden: Vec<usize>,
    /// The Latent phase (Latent variants, and the first phase of Finetune).
    pub latent: FitConfig,
    /// The E2E phase (E2E variants, and the second phase of Finetune).
    pub e2e: FitConfig,
    /// Use only the first this many demonstration trajectories (0: all).
    pub demo_episodes: usize,
}

impl Default for VisuomotorTrainConfig {
    fn default() -> Self {
        Self {
            latent_hidden: vec![256, 256],
            latent: FitConfig { epochs: 30, batch_size: 256, lr: 3e-3, ..FitConfig::default() },
            e2e: FitConfig { epochs: 20, batch_size: 128, lr: 3e-3, ..FitConfig::default() },
            demo_episodes: 0,
        }
    }
}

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

/// Latent rows: cached z through f_latent and the frozen π_mp.
struct LatentTask<'a>(DemoTask<'a>);

impl LatentTask<'_> {
    fn out(&self, model: &Visuomotor, part: Part, rows: &[usize], device: &Device) -> (Tensor<2>, Vec<f32>) {
        let ids = self.0.ids(part, rows);
        let (x, u) = self.0.x_u(&ids, device);
        let (z, dz) = self.0.latents.as_ref().expect("latent task has latents");
        let zb: Vec<f32> = ids.iter().flat_map(|&r| z[r * dz..(r + 1) * dz].iter().copied()).collect();
        (model.forward_latent(x, tensor2(zb, ids.len(), *dz, device)), u)
    }
}

impl Task<Visuomotor> for LatentTask<'_> {
    fn rows(&self, part: Part) -> usize {
        self.0.rows[part as usize].len()
    }
    fn loss(&self, model: &Visuomotor, part: Part, rows: &[usize], device: &Device) -> Tensor<1> {
        let (out, u) = self.out(model, part, rows, device);
        self.0.actions.loss(out, &u, device)
    }
    fn correct(&self, model: &Visuomotor, part: Part, rows: &[usize], device: &Device) -> Option<usize> {
        let (out, u) = self.out(model, part, rows, device);
        self.0.actions.correct(out, &u)
    }
}

/// z = g_enc(I) for every step of `set`, computed once without autodiff: `[N * latent]`.
fn encode_all(encoder: &Encoder, set: &EpisodeSet, device: &Device) -> Vec<f32> {
    let enc = encoder.valid();
    let inner = device.clone().inner();
    let all: Vec<usize> = (0..set.steps()).collect();
    let mut z = Vec::new();
    for chunk in all.chunks(1024) {
        let img = images(set.image.as_ref().expect("images"), set.image_hw, chunk, &inner);
        z.extend(enc.forward(img).into_data().convert::<f32>().try_to_vec::<f32>().expect("f32"));
    }
    z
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
    let cfg = ckpt.config.architecture.policy.clone().ok_or_else(|| LearnError::BadCheckpoint {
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
    let cfg = ckpt.config.architecture.encoder.clone().ok_or_else(|| LearnError::BadCheckpoint {
        path: ckpt.dir.clone(),
        reason: "config.json has no encoder architecture".into(),
    })?;
    let d = ckpt.config.dims;
    let mut e = Encoder::new(&cfg, d.h, d.w, &mut SplitMix64::new(0), device)?;
    e.import(prefix, &ckpt.weights, device)?;
    Ok((e, cfg))
}

#[allow(clippy::too_many_arguments)]
/// Eq. 4: builds π_img (Eq. 3) from the pre-trained π_mp and autoencoder checkpoints and trains
/// it on the demonstrations in `variant` into `dir`.
pub fn train_visuomotor(
    demo: &EpisodeSet,
    policy: &Checkpoint,
    autoencoder: &Checkpoint,
    variant: Variant,
    cfg: &VisuomotorTrainConfig,
    dir: &Path,
    resume: bool,
    progress: &dyn TrainProgress,
) -> Result<Checkpoint> {
    let (latent_phase, e2e_phase) = variant.phases();
    if latent_phase {
        cfg.latent.validate("latent")?;
    }
    if e2e_phase {
        cfg.e2e.validate("e2e")?;
    }
    autoencoder.expect_kind(CheckpointKind::Autoencoder, "--init")?;
    let ad = autoencoder.config.dims;
    check_demo(demo, policy, Some((ad.h, ad.w)))?;
    let mut demo = demo.clone();
    if cfg.demo_episodes > 0 {
        demo.truncate_episodes(cfg.demo_episodes);
    }
    let device = crate::device();
    let norm = policy.normalization.clone();
    let (encoder, enc_cfg) = load_encoder(autoencoder, "encoder", &device)?;
    let pi = load_policy(policy, "", &device)?;
    let pcfg = policy.config.architecture.policy.clone().expect("checked by load_policy");
    let d = policy.config.dims;
    let out = if variant.xy() { d.dx + d.dy } else { d.dy };
    let cost = Cost::encoder(&enc_cfg, ad.h, ad.w)
        + Cost::mlp(&crate::size::widths(enc_cfg.latent, &cfg.latent_hidden, out))
        + Cost::policy(&pcfg, d.dx + d.dy, d.du);
    let batch = cfg.latent.batch_size.max(cfg.e2e.batch_size);
    check_fits("π_img", "latent_hidden, latent.batch_size, e2e.batch_size", cost.train_bytes(batch))?;
    let mut rng = SplitMix64::new(derive_seed(cfg.e2e.seed, 103));
    let mut model = Visuomotor {
        encoder,
        latent: LatentMap::new(enc_cfg.latent, &cfg.latent_hidden, out, &mut rng, &device),
        policy: pi,
        xy: variant.xy(),
    };
    let config = CheckpointConfig {
        variant: Some(variant.name().into()),
        init: vec![policy.dir.display().to_string(), autoencoder.dir.display().to_string()],
        ..CheckpointConfig::new(
            CheckpointKind::Visuomotor,
            &demo.world,
            &demo.world_config,
            Dims { dx: d.dx, du: d.du, dy: d.dy, h: ad.h, w: ad.w },
            Architecture {
                policy: Some(pcfg.clone()),
                encoder: Some(enc_cfg),
                latent_hidden: Some(cfg.latent_hidden.clone()),
                xy: Some(variant.xy()),
            },
            to_json(cfg),
            &demo.path,
        )
    };
    write_head(dir, &config, &norm, resume)?;
    let seed = if latent_phase { cfg.latent.seed } else { cfg.e2e.seed };
    let val_fraction = if latent_phase { cfg.latent.val_fraction } else { cfg.e2e.val_fraction };
    let (train, val) = demo.split_by_episode(val_fraction, seed);
    let actions =
        Actions { head: pcfg.head, du: d.du, stats: norm.u.clone(), discrete: demo.discrete_actions };
    let task = |latents| DemoTask {
        set: &demo,
        rows: [train.clone(), val.clone()],
        x_stats: &norm.x,
        actions: actions.clone(),
        latents,
    };
    let meta = weight_meta(CheckpointKind::Visuomotor);
    let base = variant.name().split('/').next().unwrap_or("visuomotor");
    if latent_phase {
        model = freeze_latent(model);
        let z = encode_all(&model.encoder, &demo, &device);
        let saver = NamedSaver { device: device.clone(), meta: meta.clone(), refreeze: true };
        let stage = if e2e_phase { format!("{base}/latent") } else { base.to_string() };
        let t = LatentTask(task(Some((z, enc_latent(&model)))));
        model = fit(&stage, model, &t, &saver, &cfg.latent, &device, dir, resume, progress)?;
    }
    if e2e_phase {
        // Everything trainable: a freshly loaded (or never frozen) model has no frozen parameters.
        let saver = NamedSaver { device: device.clone(), meta, refreeze: false };
        let stage = if latent_phase { format!("{base}/e2e") } else { base.to_string() };
        let t = ImageTask(task(None));
        model = fit(&stage, model, &t, &saver, &cfg.e2e, &device, dir, resume, progress)?;
    }
    drop(model);
    Checkpoint::open(dir)
}

fn enc_latent(m: &Visuomotor) -> usize {
    m.encoder.fc.weight.val().dims()[1]
}

// --- baselines -------------------------------------------------------------------------------------------

/// Settings of the two baselines.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaselineTrainConfig {
    /// The image encoder (trained from scratch).
    pub encoder: EncoderConfig,
    /// Hidden widths of the head after the encoder.
    pub hidden: Vec<usize>,
    /// The head of the image-BC policy (the environment decoder regresses y).
    pub head: Head,
    /// Optimisation.
    pub fit: FitConfig,
    /// Use only the first this many demonstration trajectories (0: all).
    pub demo_episodes: usize,
}

impl Default for BaselineTrainConfig {
    fn default() -> Self {
        Self {
            encoder: EncoderConfig::default(),
            hidden: vec![128, 128],
            head: Head::Classification,
            fit: FitConfig { epochs: 10, batch_size: 128, lr: 3e-3, ..FitConfig::default() },
            demo_episodes: 0,
        }
    }
}

/// Behavioural cloning from images (baseline): a conv net from (x, I) straight to u, on the
/// demonstrations, into `dir`.
pub fn train_image_bc(
    demo: &EpisodeSet,
    cfg: &BaselineTrainConfig,
    dir: &Path,
    resume: bool,
    progress: &dyn TrainProgress,
) -> Result<Checkpoint> {
    cfg.fit.validate("fit")?;
    check_head(cfg.head, demo.discrete_actions, "head")?;
    if demo.image.is_none() {
        return Err(LearnError::DatasetMismatch {
            path: demo.path.clone(),
            reason: "no `image` tensor".into(),
        });
    }
    let mut demo = demo.clone();
    if cfg.demo_episodes > 0 {
        demo.truncate_episodes(cfg.demo_episodes);
    }
    let device = crate::device();
    let (h, w) = demo.image_hw;
    let (train, val) = demo.split_by_episode(cfg.fit.val_fraction, cfg.fit.seed);
    let norm = Normalization {
        x: Stats::of(&demo.x, demo.dx, &train),
        y: Stats::identity(demo.dy),
        u: match cfg.head {
            Head::Classification => Stats::identity(demo.du),
            Head::Regression => Stats::of(&demo.u, demo.du, &train),
        },
    };
    let pcfg = PolicyConfig { hidden: cfg.hidden.clone(), head: cfg.head };
    let config = CheckpointConfig::new(
        CheckpointKind::ImageBc,
        &demo.world,
        &demo.world_config,
        Dims { dx: demo.dx, du: demo.du, dy: demo.dy, h, w },
        Architecture {
            policy: Some(pcfg.clone()),
            encoder: Some(cfg.encoder.clone()),
            ..Architecture::default()
        },
        to_json(cfg),
        &demo.path,
    );
    write_head(dir, &config, &norm, resume)?;
    let cost = Cost::encoder(&cfg.encoder, h, w) + Cost::policy(&pcfg, cfg.encoder.latent + demo.dx, demo.du);
    check_fits(
        "image BC",
        "encoder.channels, encoder.latent, hidden, fit.batch_size",
        cost.train_bytes(cfg.fit.batch_size),
    )?;
    let mut rng = SplitMix64::new(derive_seed(cfg.fit.seed, 104));
    let encoder = Encoder::new(&cfg.encoder, h, w, &mut rng, &device)?;
    let head = Mlp::new(&pcfg.sizes(cfg.encoder.latent + demo.dx, demo.du), &mut rng, &device);
    let model = ImageBc { encoder, head };
    let actions =
        Actions { head: cfg.head, du: demo.du, stats: norm.u.clone(), discrete: demo.discrete_actions };
    let task =
        ImageTask(DemoTask { set: &demo, rows: [train, val], x_stats: &norm.x, actions, latents: None });
    let saver =
        NamedSaver { device: device.clone(), meta: weight_meta(CheckpointKind::ImageBc), refreeze: false };
    fit("image-bc", model, &task, &saver, &cfg.fit, &device, dir, resume, progress)?;
    Checkpoint::open(dir)
}

struct EnvTask<'a> {
    demo: DemoTask<'a>,
    y_stats: &'a Stats,
    /// The frozen π_mp (without autodiff), to score the composed policy.
    policy: PolicyNet,
}

impl EnvTask<'_> {
    fn y_hat(
        &self,
        model: &EnvDecoder,
        part: Part,
        rows: &[usize],
        device: &Device,
    ) -> (Vec<usize>, Tensor<2>) {
        let ids = self.demo.ids(part, rows);
        let y = model.forward(self.demo.image_batch(&ids, device)); // [B, dy]
        (ids, y)
    }
}

impl Task<EnvDecoder> for EnvTask<'_> {
    fn rows(&self, part: Part) -> usize {
        self.demo.rows[part as usize].len()
    }
    fn loss(&self, model: &EnvDecoder, part: Part, rows: &[usize], device: &Device) -> Tensor<1> {
        let (ids, y_hat) = self.y_hat(model, part, rows, device);
        let dy = self.demo.set.dy;
        let y = tensor2(gather(&self.demo.set.y, dy, &ids, self.y_stats), ids.len(), dy, device);
        let diff = y_hat - y;
        (diff.clone() * diff).sum_dim(1).mean() // L_demo: ‖g_dec(I) − y‖²
    }
    fn correct(&self, model: &EnvDecoder, part: Part, rows: &[usize], device: &Device) -> Option<usize> {
        let (ids, y_hat) = self.y_hat(model, part, rows, device);
        let (x, u) = self.demo.x_u(&ids, device);
        self.demo.actions.correct(self.policy.forward(Tensor::cat(vec![x, y_hat], 1)), &u)
    }
}

/// The environment decoder (baseline): I → y trained on the demonstrations' labelled (I, y),
/// to be composed with the frozen π_mp of `policy`; writes both into `dir` (π_mp's weights
/// under `policy.`), so the checkpoint is a complete image policy.
pub fn train_env_decoder(
    demo: &EpisodeSet,
    policy: &Checkpoint,
    cfg: &BaselineTrainConfig,
    dir: &Path,
    resume: bool,
    progress: &dyn TrainProgress,
) -> Result<Checkpoint> {
    cfg.fit.validate("fit")?;
    check_demo(demo, policy, None)?;
    let mut demo = demo.clone();
    if cfg.demo_episodes > 0 {
        demo.truncate_episodes(cfg.demo_episodes);
    }
    let device = crate::device();
    let (h, w) = demo.image_hw;
    let norm = policy.normalization.clone();
    let pcfg = policy.config.architecture.policy.clone().ok_or_else(|| LearnError::BadCheckpoint {
        path: policy.dir.clone(),
        reason: "config.json has no policy architecture".into(),
    })?;
    let d = policy.config.dims;
    let config = CheckpointConfig {
        init: vec![policy.dir.display().to_string()],
        ..CheckpointConfig::new(
            CheckpointKind::EnvDecoder,
            &demo.world,
            &demo.world_config,
            Dims { dx: d.dx, du: d.du, dy: d.dy, h, w },
            Architecture {
                policy: Some(pcfg.clone()),
                encoder: Some(cfg.encoder.clone()),
                latent_hidden: Some(cfg.hidden.clone()),
                ..Architecture::default()
            },
            to_json(cfg),
            &demo.path,
        )
    };
    write_head(dir, &config, &norm, resume)?;
    let cost = Cost::encoder(&cfg.encoder, h, w)
        + Cost::mlp(&crate::size::widths(cfg.encoder.latent, &cfg.hidden, d.dy))
        + Cost::policy(&pcfg, d.dx + d.dy, d.du);
    check_fits(
        "the environment decoder",
        "encoder.channels, encoder.latent, hidden, fit.batch_size",
        cost.train_bytes(cfg.fit.batch_size),
    )?;
    let (train, val) = demo.split_by_episode(cfg.fit.val_fraction, cfg.fit.seed);
    let mut rng = SplitMix64::new(derive_seed(cfg.fit.seed, 105));
    let encoder = Encoder::new(&cfg.encoder, h, w, &mut rng, &device)?;
    let mut sizes = vec![cfg.encoder.latent];
    sizes.extend(&cfg.hidden);
    sizes.push(d.dy);
    let model = EnvDecoder { encoder, head: Mlp::new(&sizes, &mut rng, &device) };
    let pi = load_policy(policy, "", &device.clone().inner())?;
    let policy_tensors = export_prefixed(&pi, "policy");
    let actions =
        Actions { head: pcfg.head, du: d.du, stats: norm.u.clone(), discrete: demo.discrete_actions };
    let task = EnvTask {
        demo: DemoTask { set: &demo, rows: [train, val], x_stats: &norm.x, actions, latents: None },
        y_stats: &norm.y,
        policy: pi,
    };
    let saver = EnvSaver {
        inner: NamedSaver {
            device: device.clone(),
            meta: weight_meta(CheckpointKind::EnvDecoder),
            refreeze: false,
        },
        policy: policy_tensors,
    };
    fit("env-decoder", model, &task, &saver, &cfg.fit, &device, dir, resume, progress)?;
    Checkpoint::open(dir)
}

fn export_prefixed<M: Named>(m: &M, prefix: &str) -> Vec<NamedTensor> {
    let mut out = Vec::new();
    m.export(prefix, &mut out);
    out
}

/// Saves the environment decoder under `env_decoder.` together with π_mp under `policy.`.
struct EnvSaver {
    inner: NamedSaver,
    policy: Vec<NamedTensor>,
}

impl Saver<EnvDecoder> for EnvSaver {
    fn export(&self, model: &EnvDecoder) -> Vec<NamedTensor> {
        let mut tensors = export_prefixed(model, "env_decoder");
        tensors.extend(self.policy.iter().cloned());
        tensors
    }
    fn import(&self, mut model: EnvDecoder, weights: &WeightMap) -> Result<EnvDecoder> {
        model.import("env_decoder", weights, &self.inner.device)?;
        Ok(model)
    }
    fn meta(&self) -> &BTreeMap<String, String> {
        &self.inner.meta
    }
}

// --- Algorithm 1 -------------------------------------------------------------------------------------------

/// Algorithm 1 (Planner Guided Visual Learning), line by line, into `dir/policy`,
/// `dir/autoencoder` and `dir/visuomotor`. Returns the visual policy π_img's checkpoint.
#[allow(clippy::too_many_arguments)]
pub fn pgvl_algorithm_1(
    d_plan: &EpisodeSet,
    d_demo: &EpisodeSet,
    d_auto: &ImageSet,
    policy_cfg: &PolicyTrainConfig,
    auto_cfg: &AutoencoderTrainConfig,
    visuomotor_cfg: &VisuomotorTrainConfig,
    variant: Variant,
    dir: &Path,
    progress: &dyn TrainProgress,
) -> Result<Checkpoint> {
    // Train π_mp with D_plan on L_mp(θ) (Equation 1)
    let pi_mp = train_policy(d_plan, policy_cfg, &dir.join("policy"), false, progress)?;
    // Train autoencoder models g_enc and g_dec with D_auto on L_auto(ρ, φ) (Equation 2)
    let autoencoder = train_autoencoder(d_auto, auto_cfg, &dir.join("autoencoder"), false, progress)?;
    // Initialize π_img with g_enc and π_mp (Equation 3); fine-tune π_img with D_demo on L_img (Equation 4)
    train_visuomotor(
        d_demo,
        &pi_mp,
        &autoencoder,
        variant,
        visuomotor_cfg,
        &dir.join("visuomotor"),
        false,
        progress,
    )
}

// --- constructors for the benchmark -------------------------------------------------------------------------

/// π_mp's task on given training rows (benchmark).
pub(crate) fn bench_policy_task<'a>(
    set: &'a EpisodeSet,
    rows: Vec<usize>,
    norm: &'a Normalization,
    actions: Actions,
) -> impl Task<PolicyNet> + 'a {
    PolicyTask { set, rows: [rows, vec![]], norm, actions }
}

/// The autoencoder's task on given training rows (benchmark).
pub(crate) fn bench_auto_task(set: &ImageSet, rows: Vec<usize>) -> impl Task<Autoencoder> + '_ {
    AutoTask { set, rows: [rows, vec![]] }
}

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
                &PolicyConfig { hidden: vec![4], head: Head::Regression },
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
