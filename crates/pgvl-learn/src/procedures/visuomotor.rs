//! Eq. 3-4: the visuomotor policy π_img in the paper's six variants, from π_mp and the
//! autoencoder, trained on the demonstrations.

use super::*;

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

impl VisuomotorTrainConfig {
    /// Checks f_latent's layer widths and both phases' optimisation, naming keys under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        self.latent.validate(&format!("{prefix}latent"))?;
        self.e2e.validate(&format!("{prefix}e2e"))?;
        check_widths(&format!("{prefix}latent_hidden"), &self.latent_hidden)
    }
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

/// Eq. 4: builds π_img (Eq. 3) from the pre-trained π_mp and autoencoder checkpoints and trains
/// it on the demonstrations in `variant` into `out.dir`.
pub fn train_visuomotor(
    demo: &EpisodeSet,
    policy: &Checkpoint,
    autoencoder: &Checkpoint,
    variant: Variant,
    cfg: &VisuomotorTrainConfig,
    out: StageDir<'_>,
) -> Result<Checkpoint> {
    let (latent_phase, e2e_phase) = variant.phases();
    check_widths("latent_hidden", &cfg.latent_hidden)?;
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
    let pcfg = policy.config.architecture.policy().cloned().ok_or_else(|| LearnError::BadCheckpoint {
        path: policy.dir.clone(),
        reason: "config.json has no policy architecture".into(),
    })?;
    let d = policy.config.dims;
    let f_out = if variant.xy() { d.dx + d.dy } else { d.dy };
    let cost = Cost::encoder(&enc_cfg, ad.h, ad.w)
        + Cost::mlp(&crate::size::widths(enc_cfg.latent, &cfg.latent_hidden, f_out))
        + Cost::policy(&pcfg, d.dx + d.dy, d.du);
    let batch = cfg.latent.batch_size.max(cfg.e2e.batch_size);
    check_fits("π_img", "latent_hidden, latent.batch_size, e2e.batch_size", cost.train_bytes(batch))?;
    let mut rng = SplitMix64::new(derive_seed(cfg.e2e.seed, 103));
    let mut model = Visuomotor {
        encoder,
        latent: LatentMap::new(enc_cfg.latent, &cfg.latent_hidden, f_out, &mut rng, &device),
        policy: pi,
        xy: variant.xy(),
    };
    let config = CheckpointConfig {
        variant: Some(variant.name().into()),
        init: vec![policy.dir.display().to_string(), autoencoder.dir.display().to_string()],
        ..CheckpointConfig::new(
            &demo.world,
            &demo.world_config,
            Dims { h: ad.h, w: ad.w, ..d },
            Architecture::Visuomotor {
                encoder: enc_cfg,
                latent_hidden: cfg.latent_hidden.clone(),
                xy: variant.xy(),
                policy: pcfg.clone(),
            },
            to_json(cfg),
            &demo.path,
        )
    };
    let stage = Stage::begin(out, &config, &norm)?;
    let seed = if latent_phase { cfg.latent.seed } else { cfg.e2e.seed };
    let val_fraction = if latent_phase { cfg.latent.val_fraction } else { cfg.e2e.val_fraction };
    let (train, val) = demo.split_by_episode(val_fraction, seed);
    let actions = Actions::new(&pcfg, d.du, norm.u.clone(), demo.discrete_actions);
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
        let phase = if e2e_phase { format!("{base}/latent") } else { base.to_string() };
        let t = LatentTask(task(Some((z, enc_latent(&model)))));
        model = stage.fit(&phase, model, &t, &saver, &cfg.latent, &device)?;
    }
    if e2e_phase {
        // Everything trainable: a freshly loaded (or never frozen) model has no frozen parameters.
        let saver = NamedSaver { device: device.clone(), meta, refreeze: false };
        let phase = if latent_phase { format!("{base}/e2e") } else { base.to_string() };
        let t = ImageTask(task(None));
        model = stage.fit(&phase, model, &t, &saver, &cfg.e2e, &device)?;
    }
    drop(model);
    stage.finish()
}

fn enc_latent(m: &Visuomotor) -> usize {
    m.encoder.fc.weight.val().dims()[1]
}
