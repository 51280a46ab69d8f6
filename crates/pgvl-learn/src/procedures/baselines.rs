//! The baselines: behavioural cloning from images and the environment decoder (an image → y
//! map in front of the frozen π_mp).

use super::*;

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
    /// Components of a `mixture` head.
    pub modes: usize,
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
            modes: PolicyConfig::default().modes,
            fit: FitConfig { epochs: 10, batch_size: 128, lr: 3e-3, ..FitConfig::default() },
            demo_episodes: 0,
        }
    }
}

impl BaselineTrainConfig {
    /// Checks the head's layer widths and the optimisation, naming keys under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        self.fit.validate(&format!("{prefix}fit"))?;
        check_widths(&format!("{prefix}hidden"), &self.hidden)
    }
}

/// Behavioural cloning from images (baseline): a conv net from (x, I) straight to u, on the
/// demonstrations, into `out.dir`.
pub fn train_image_bc(demo: &EpisodeSet, cfg: &BaselineTrainConfig, out: StageDir<'_>) -> Result<Checkpoint> {
    cfg.fit.validate("fit")?;
    let pcfg = PolicyConfig {
        hidden: cfg.hidden.clone(),
        head: cfg.head,
        modes: cfg.modes,
        obstacles: SetConfig::default(),
    };
    check_head(&pcfg, demo.du, demo.discrete_actions, "head")?;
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
        u: action_stats(cfg.head, &demo.u, demo.du, &train),
    };
    let config = CheckpointConfig::new(
        &demo.world,
        &demo.world_config,
        Dims { dx: demo.dx, du: demo.du, dy: demo.dy, h, w, slots: SlotLayout::default() },
        Architecture::ImageBc { encoder: cfg.encoder.clone(), policy: pcfg.clone() },
        to_json(cfg),
        &demo.path,
    );
    let stage = Stage::begin(out, &config, &norm)?;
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
    let actions = Actions::new(&pcfg, demo.du, norm.u.clone(), demo.discrete_actions);
    let task =
        ImageTask(DemoTask { set: &demo, rows: [train, val], x_stats: &norm.x, actions, latents: None });
    let saver =
        NamedSaver { device: device.clone(), meta: weight_meta(CheckpointKind::ImageBc), refreeze: false };
    stage.fit("image-bc", model, &task, &saver, &cfg.fit, &device)?;
    stage.finish()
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
/// to be composed with the frozen π_mp of `policy`; writes both into `out.dir` (π_mp's weights
/// under `policy.`), so the checkpoint is a complete image policy.
pub fn train_env_decoder(
    demo: &EpisodeSet,
    policy: &Checkpoint,
    cfg: &BaselineTrainConfig,
    out: StageDir<'_>,
) -> Result<Checkpoint> {
    cfg.fit.validate("fit")?;
    check_widths("hidden", &cfg.hidden)?;
    check_demo(demo, policy, None)?;
    let mut demo = demo.clone();
    if cfg.demo_episodes > 0 {
        demo.truncate_episodes(cfg.demo_episodes);
    }
    let device = crate::device();
    let (h, w) = demo.image_hw;
    let norm = policy.normalization.clone();
    let pcfg = policy.config.architecture.policy().cloned().ok_or_else(|| LearnError::BadCheckpoint {
        path: policy.dir.clone(),
        reason: "config.json has no policy architecture".into(),
    })?;
    let d = policy.config.dims;
    let config = CheckpointConfig {
        init: vec![policy.dir.display().to_string()],
        ..CheckpointConfig::new(
            &demo.world,
            &demo.world_config,
            Dims { h, w, ..d },
            Architecture::EnvDecoder {
                encoder: cfg.encoder.clone(),
                latent_hidden: cfg.hidden.clone(),
                policy: pcfg.clone(),
            },
            to_json(cfg),
            &demo.path,
        )
    };
    let stage = Stage::begin(out, &config, &norm)?;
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
    let actions = Actions::new(&pcfg, d.du, norm.u.clone(), demo.discrete_actions);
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
    stage.fit("env-decoder", model, &task, &saver, &cfg.fit, &device)?;
    stage.finish()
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
