//! Eq. 2: the autoencoder g_enc / g_dec on unlabelled images.

use super::*;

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

/// Eq. 2: trains g_enc and g_dec on unlabelled images into `out.dir`.
pub fn train_autoencoder(
    auto: &ImageSet,
    cfg: &AutoencoderTrainConfig,
    out: StageDir<'_>,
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
        &auto.world,
        "",
        Dims { dx: 0, du: 0, dy: 0, h: auto.h, w: auto.w, slots: SlotLayout::default() },
        Architecture::Autoencoder { encoder: cfg.encoder.clone() },
        to_json(cfg),
        &auto.path,
    );
    let stage = Stage::begin(out, &config, &norm)?;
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
    stage.fit("autoencoder", model, &task, &saver, &cfg.fit, &device)?;
    stage.finish()
}

/// The autoencoder's task on given training rows (benchmark).
pub(crate) fn bench_auto_task(set: &ImageSet, rows: Vec<usize>) -> impl Task<Autoencoder> + '_ {
    AutoTask { set, rows: [rows, vec![]] }
}
