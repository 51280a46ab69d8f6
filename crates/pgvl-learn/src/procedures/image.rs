//! What the image stages share: the image policies behind one trait, their demonstration rows
//! (from images, or from cached latents), the checks of a demonstration set against π_mp, and
//! the networks rebuilt from checkpoints.

use super::*;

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
pub(super) struct DemoTask<'a> {
    pub(super) set: &'a EpisodeSet,
    pub(super) rows: [Vec<usize>; 2],
    pub(super) x_stats: &'a Stats,
    pub(super) actions: Actions,
    /// z of every demo step, `[N, latent]`, when the encoder is frozen.
    pub(super) latents: Option<(Vec<f32>, usize)>,
}

impl DemoTask<'_> {
    pub(super) fn ids(&self, part: Part, rows: &[usize]) -> Vec<usize> {
        rows.iter().map(|&r| self.rows[part as usize][r]).collect()
    }
    pub(super) fn x_u(&self, ids: &[usize], device: &Device) -> (Tensor<2>, Vec<f32>) {
        let (dx, du) = (self.set.dx, self.set.du);
        let x = tensor2(gather(&self.set.x, dx, ids, self.x_stats), ids.len(), dx, device);
        (x, ids.iter().flat_map(|&r| self.set.u[r * du..(r + 1) * du].iter().copied()).collect())
    }
    pub(super) fn image_batch(&self, ids: &[usize], device: &Device) -> Tensor<4> {
        images(self.set.image.as_ref().expect("checked: demo has images"), self.set.image_hw, ids, device)
    }
    pub(super) fn out<M: ImagePolicy>(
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
pub(super) struct ImageTask<'a>(pub(super) DemoTask<'a>);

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

pub(super) fn check_demo(
    demo: &EpisodeSet,
    policy: &Checkpoint,
    image_hw: Option<(usize, usize)>,
) -> Result<()> {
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
    let mut p =
        PolicyNet::new(&cfg, d.dx, d.dy, d.du, d.slots, &mut SplitMix64::new(0), device).map_err(|e| {
            LearnError::BadCheckpoint { path: ckpt.dir.clone(), reason: format!("config.json: {e}") }
        })?;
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
