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
use crate::fit::{Part, Saver, StageDir, Task, fit};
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
    use rayon::prelude::*;
    let hw = h * w;
    let mut v = vec![0.0f32; rows.len() * hw];
    v.par_chunks_mut(hw.max(1)).zip(rows.par_iter()).for_each(|(out, &r)| {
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
