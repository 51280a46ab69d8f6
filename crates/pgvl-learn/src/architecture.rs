//! What a checkpoint's network is: its kind ([`CheckpointKind`]), the dataset's dimensions it
//! was built for ([`Dims`]) and every part of its architecture ([`Architecture`]), as
//! `config.json` stores them. Plain data: the checkpoint folders (`checkpoint.rs`) and the
//! parameter counts (`size.rs`) both read it.

use serde::{Deserialize, Serialize};

use crate::nn::{EncoderConfig, PolicyConfig, SlotLayout};

/// Which network a checkpoint holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CheckpointKind {
    /// π_mp.
    Policy,
    /// g_enc and g_dec.
    Autoencoder,
    /// π_img (one of the six variants).
    Visuomotor,
    /// The behavioural-cloning-from-images baseline.
    ImageBc,
    /// The environment-decoder baseline (with the frozen π_mp inside).
    EnvDecoder,
}

impl CheckpointKind {
    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Policy => "policy",
            Self::Autoencoder => "autoencoder",
            Self::Visuomotor => "visuomotor",
            Self::ImageBc => "image-bc",
            Self::EnvDecoder => "env-decoder",
        }
    }

    /// The `architecture` entries a checkpoint of this kind needs.
    pub fn parts(self) -> &'static str {
        match self {
            Self::Policy => "policy",
            Self::Autoencoder => "encoder",
            Self::Visuomotor => "encoder, latent_hidden, xy, policy",
            Self::ImageBc => "encoder, policy",
            Self::EnvDecoder => "encoder, latent_hidden, policy",
        }
    }
}

/// The dataset dimensions a network was built for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dims {
    /// Length of x.
    pub dx: usize,
    /// Length of u.
    pub du: usize,
    /// Length of y.
    pub dy: usize,
    /// Image height (0 for networks without images).
    pub h: usize,
    /// Image width.
    pub w: usize,
    /// Where y's obstacle slots lie, recorded for a π_mp that reads them as a set (absent, all
    /// zero, otherwise).
    #[serde(default, skip_serializing_if = "SlotLayout::is_none")]
    pub slots: SlotLayout,
}

/// The architecture of a checkpoint's network: one variant per [`CheckpointKind`], each with
/// every part that kind needs, so a `config.json` that lacks one fails when it is read.
///
/// In `config.json` it is the object `architecture` beside `kind`, with every part named and
/// `null` where the kind has none: `{"policy": ..., "encoder": ..., "latent_hidden": ...,
/// "xy": ...}`.
#[derive(Debug, Clone, PartialEq)]
pub enum Architecture {
    /// π_mp.
    Policy {
        /// Its MLP and head.
        policy: PolicyConfig,
    },
    /// g_enc and g_dec (the decoder mirrors the encoder).
    Autoencoder {
        /// The encoder.
        encoder: EncoderConfig,
    },
    /// π_img: g_enc, f_latent and the π_mp inside.
    Visuomotor {
        /// The encoder.
        encoder: EncoderConfig,
        /// f_latent's hidden widths.
        latent_hidden: Vec<usize>,
        /// Whether f_latent predicts (x, y) (the /xy variants).
        xy: bool,
        /// π_mp's architecture.
        policy: PolicyConfig,
    },
    /// Behavioural cloning from images: an encoder and a policy head on (latent, x).
    ImageBc {
        /// The encoder.
        encoder: EncoderConfig,
        /// The head's MLP.
        policy: PolicyConfig,
    },
    /// The environment decoder: an encoder and a head predicting y, and the frozen π_mp.
    EnvDecoder {
        /// The encoder.
        encoder: EncoderConfig,
        /// The head's hidden widths.
        latent_hidden: Vec<usize>,
        /// π_mp's architecture.
        policy: PolicyConfig,
    },
}

impl Architecture {
    /// The kind of network this is.
    pub fn kind(&self) -> CheckpointKind {
        match self {
            Self::Policy { .. } => CheckpointKind::Policy,
            Self::Autoencoder { .. } => CheckpointKind::Autoencoder,
            Self::Visuomotor { .. } => CheckpointKind::Visuomotor,
            Self::ImageBc { .. } => CheckpointKind::ImageBc,
            Self::EnvDecoder { .. } => CheckpointKind::EnvDecoder,
        }
    }

    /// π_mp's (or the image-BC head's) architecture; every kind but the autoencoder has one.
    pub fn policy(&self) -> Option<&PolicyConfig> {
        match self {
            Self::Policy { policy }
            | Self::Visuomotor { policy, .. }
            | Self::ImageBc { policy, .. }
            | Self::EnvDecoder { policy, .. } => Some(policy),
            Self::Autoencoder { .. } => None,
        }
    }

    /// The image encoder's architecture; every kind but π_mp has one.
    pub fn encoder(&self) -> Option<&EncoderConfig> {
        match self {
            Self::Policy { .. } => None,
            Self::Autoencoder { encoder }
            | Self::Visuomotor { encoder, .. }
            | Self::ImageBc { encoder, .. }
            | Self::EnvDecoder { encoder, .. } => Some(encoder),
        }
    }

    /// Hidden widths of f_latent or of the environment decoder's head.
    pub fn latent_hidden(&self) -> Option<&[usize]> {
        match self {
            Self::Visuomotor { latent_hidden, .. } | Self::EnvDecoder { latent_hidden, .. } => {
                Some(latent_hidden)
            }
            _ => None,
        }
    }

    /// The parts as `config.json` writes them.
    pub(crate) fn to_file(&self) -> ArchitectureFile {
        ArchitectureFile {
            policy: self.policy().cloned(),
            encoder: self.encoder().cloned(),
            latent_hidden: self.latent_hidden().map(<[usize]>::to_vec),
            xy: match self {
                Self::Visuomotor { xy, .. } => Some(*xy),
                _ => None,
            },
        }
    }

    /// The architecture of a `kind` network from `config.json`'s parts, or the parts it lacks.
    pub(crate) fn from_file(kind: CheckpointKind, f: ArchitectureFile) -> std::result::Result<Self, String> {
        let lacks =
            || format!("`architecture` lacks a part a `{}` network needs ({})", kind.name(), kind.parts());
        let ArchitectureFile { policy, encoder, latent_hidden, xy } = f;
        Ok(match kind {
            CheckpointKind::Policy => Self::Policy { policy: policy.ok_or_else(lacks)? },
            CheckpointKind::Autoencoder => Self::Autoencoder { encoder: encoder.ok_or_else(lacks)? },
            CheckpointKind::Visuomotor => Self::Visuomotor {
                encoder: encoder.ok_or_else(lacks)?,
                latent_hidden: latent_hidden.ok_or_else(lacks)?,
                xy: xy.ok_or_else(lacks)?,
                policy: policy.ok_or_else(lacks)?,
            },
            CheckpointKind::ImageBc => {
                Self::ImageBc { encoder: encoder.ok_or_else(lacks)?, policy: policy.ok_or_else(lacks)? }
            }
            CheckpointKind::EnvDecoder => Self::EnvDecoder {
                encoder: encoder.ok_or_else(lacks)?,
                latent_hidden: latent_hidden.ok_or_else(lacks)?,
                policy: policy.ok_or_else(lacks)?,
            },
        })
    }
}

/// `config.json`'s `architecture` object: every part, `null` where the kind has none.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct ArchitectureFile {
    policy: Option<PolicyConfig>,
    encoder: Option<EncoderConfig>,
    latent_hidden: Option<Vec<usize>>,
    xy: Option<bool>,
}
