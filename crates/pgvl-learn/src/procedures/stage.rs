//! Saving networks under a prefix and the skeleton every training procedure shares (`Stage`): the
//! checkpoint's head files written or, resuming, compared, one `fit` per phase, the checkpoint
//! read back.

use super::*;

/// Saves and loads any [`Named`] network under `prefix`, with `meta` in the file.
pub(super) struct NamedSaver {
    pub(super) device: Device,
    pub(super) meta: BTreeMap<String, String>,
    /// Parameters to freeze again after loading (Latent phase).
    pub(super) refreeze: bool,
}

pub(super) fn weight_meta(kind: CheckpointKind) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("format".to_string(), "pgvl-weights".to_string()),
        ("kind".into(), kind.name().into()),
        ("generator".into(), format!("pgvl {}", env!("CARGO_PKG_VERSION"))),
    ])
}

pub(super) fn export_prefixed<M: Named>(m: &M, prefix: &str) -> Vec<NamedTensor> {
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
pub(super) fn freeze_latent(mut m: Visuomotor) -> Visuomotor {
    m.encoder = m.encoder.no_grad();
    m.policy = m.policy.no_grad();
    m
}

/// The skeleton every training procedure shares, after it has built its checkpoint config, its
/// normalisation and its network: `begin` writes `config.json` and `normalization.json` (or,
/// resuming, refuses a folder whose files differ), `fit` trains one phase, `finish` reads the
/// checkpoint back.
pub(crate) struct Stage<'a> {
    pub(super) out: StageDir<'a>,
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
pub(super) fn write_head(
    dir: &Path,
    config: &CheckpointConfig,
    norm: &Normalization,
    resume: bool,
) -> Result<()> {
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
pub(super) fn as_written(v: &impl Serialize) -> serde_json::Value {
    serde_json::from_str(&serde_json::to_string(v).expect("serialisable")).expect("pgvl's own JSON")
}

/// The first key (dotted) whose value differs between two JSON documents, with both values.
pub(super) fn first_difference(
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

pub(super) fn to_json(v: &impl Serialize) -> serde_json::Value {
    serde_json::to_value(v).expect("serialisable")
}
