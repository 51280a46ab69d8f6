//! Trained policies, loaded from checkpoint folders, acting on batches of states or images.

use burn::tensor::{Device, Tensor, TensorData};

use crate::nn::{Encoder, EnvDecoder, ImageBc, LatentMap, Mlp, PolicyNet, Visuomotor};
use crate::procedures::{Actions, load_encoder, load_policy};
use crate::weights::Named;
use crate::{Architecture, Checkpoint, CheckpointKind, LearnError, Normalization, Result};

fn norm_rows(v: &[f32], dim: usize, stats: &crate::Stats) -> Vec<f32> {
    v.iter().enumerate().map(|(i, &e)| stats.norm(i % dim, e)).collect()
}

fn bad(ckpt: &Checkpoint, reason: &str) -> LearnError {
    LearnError::BadCheckpoint { path: ckpt.dir.clone(), reason: reason.into() }
}

/// π_mp loaded for inference: u = π_mp(x, y).
pub struct MpPolicy {
    net: PolicyNet,
    actions: Actions,
    norm: Normalization,
    device: Device,
    dx: usize,
    dy: usize,
}

impl MpPolicy {
    /// Loads a `policy` checkpoint.
    pub fn load(ckpt: &Checkpoint) -> Result<Self> {
        ckpt.expect_kind(CheckpointKind::Policy, "checkpoint")?;
        let device = crate::device().inner();
        let net = load_policy(ckpt, "", &device)?;
        let d = ckpt.config.dims;
        let pcfg = ckpt.config.architecture.policy().ok_or_else(|| bad(ckpt, "no policy architecture"))?;
        let actions = Actions::new(pcfg, d.du, ckpt.normalization.u.clone(), ckpt.discrete_actions);
        Ok(Self { net, actions, norm: ckpt.normalization.clone(), device, dx: d.dx, dy: d.dy })
    }

    /// The head's raw outputs for `B` rows of x `[B * dx]` and y `[B * dy]`: `[B * outputs]`.
    pub fn outputs(&self, x: &[f32], y: &[f32]) -> Vec<f32> {
        self.forward(x, y).into_data().convert::<f32>().try_to_vec::<f32>().expect("f32")
    }

    /// The actions for `B` rows: `[B * du]` (for the classification head, values in {-1, 0, 1}).
    pub fn act(&self, x: &[f32], y: &[f32]) -> Vec<f32> {
        self.actions.decode(self.forward(x, y))
    }

    fn forward(&self, x: &[f32], y: &[f32]) -> Tensor<2> {
        let b = x.len() / self.dx;
        let (xn, yn) = (norm_rows(x, self.dx, &self.norm.x), norm_rows(y, self.dy, &self.norm.y));
        let mut v = Vec::with_capacity(b * (self.dx + self.dy));
        for i in 0..b {
            v.extend_from_slice(&xn[i * self.dx..(i + 1) * self.dx]);
            v.extend_from_slice(&yn[i * self.dy..(i + 1) * self.dy]);
        }
        self.net.forward(Tensor::from_data(TensorData::new(v, [b, self.dx + self.dy]), &self.device))
    }
}

enum ImageNet {
    Visuomotor(Visuomotor),
    ImageBc(ImageBc),
    EnvDecoder(EnvDecoder, PolicyNet),
}

/// Any image policy (a visuomotor variant or a baseline) loaded for inference: u = π(x, I).
pub struct ImagePolicyRunner {
    net: ImageNet,
    actions: Actions,
    norm: Normalization,
    device: Device,
    dx: usize,
    hw: (usize, usize),
}

impl ImagePolicyRunner {
    /// Loads a `visuomotor`, `image-bc` or `env-decoder` checkpoint.
    pub fn load(ckpt: &Checkpoint) -> Result<Self> {
        let device = crate::device().inner();
        let c = &ckpt.config;
        let d = c.dims;
        let mut rng = pgvl_world::SplitMix64::new(0);
        let (net, pcfg) = match &c.architecture {
            Architecture::Visuomotor { latent_hidden, xy, policy, .. } => {
                let (encoder, ecfg) = load_encoder(ckpt, "encoder", &device)?;
                let out = if *xy { d.dx + d.dy } else { d.dy };
                let mut latent = LatentMap::new(ecfg.latent, latent_hidden, out, &mut rng, &device);
                latent.mlp.import("latent", &ckpt.weights, &device)?;
                let policy_net = load_policy(ckpt, "policy", &device)?;
                (ImageNet::Visuomotor(Visuomotor { encoder, latent, policy: policy_net, xy: *xy }), policy)
            }
            Architecture::ImageBc { policy, .. } => {
                let (encoder, ecfg) = load_encoder(ckpt, "encoder", &device)?;
                let mut head = Mlp::new(&policy.sizes(ecfg.latent + d.dx, d.du), &mut rng, &device);
                head.import("head", &ckpt.weights, &device)?;
                (ImageNet::ImageBc(ImageBc { encoder, head }), policy)
            }
            Architecture::EnvDecoder { encoder: ecfg, latent_hidden, policy } => {
                let mut sizes = vec![ecfg.latent];
                sizes.extend(latent_hidden);
                sizes.push(d.dy);
                let mut m = EnvDecoder {
                    encoder: Encoder::new(ecfg, d.h, d.w, &mut rng, &device)?,
                    head: Mlp::new(&sizes, &mut rng, &device),
                };
                m.import("env_decoder", &ckpt.weights, &device)?;
                (ImageNet::EnvDecoder(m, load_policy(ckpt, "policy", &device)?), policy)
            }
            other => {
                return Err(bad(
                    ckpt,
                    &format!("holds a `{}` network, not an image policy", other.kind().name()),
                ));
            }
        };
        let actions = Actions::new(pcfg, d.du, ckpt.normalization.u.clone(), ckpt.discrete_actions);
        Ok(Self { net, actions, norm: ckpt.normalization.clone(), device, dx: d.dx, hw: (d.h, d.w) })
    }

    /// The image size the policy takes.
    pub fn image_hw(&self) -> (usize, usize) {
        self.hw
    }

    /// The actions for `B` rows of x `[B * dx]` and images `[B * H * W]`: `[B * du]`.
    pub fn act(&self, x: &[f32], images: &[u8]) -> Vec<f32> {
        let b = x.len() / self.dx;
        let (h, w) = self.hw;
        let xt = Tensor::<2>::from_data(
            TensorData::new(norm_rows(x, self.dx, &self.norm.x), [b, self.dx]),
            &self.device,
        );
        let img: Vec<f32> = images.iter().map(|&p| f32::from(p) / 255.0).collect();
        let it = Tensor::<4>::from_data(TensorData::new(img, [b, 1, h, w]), &self.device);
        let out = match &self.net {
            ImageNet::Visuomotor(m) => m.forward(xt, it),
            ImageNet::ImageBc(m) => m.forward(xt, it),
            ImageNet::EnvDecoder(m, pi) => pi.forward(Tensor::cat(vec![xt, m.forward(it)], 1)),
        };
        self.actions.decode(out)
    }
}
