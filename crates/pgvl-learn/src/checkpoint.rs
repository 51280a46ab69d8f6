//! Checkpoint folders: what a training stage hands the next one and evaluation.
//!
//! ```text
//! DIR/config.json          everything needed to rebuild the network and rerun the stage
//! DIR/normalization.json   the input/target statistics (x, y, u)
//! DIR/weights.safetensors  the best epoch's weights (lowest validation loss), PyTorch names
//! DIR/metrics.jsonl        one JSON line per epoch
//! DIR/last-<stage>.safetensors, optimizer-<stage>.bin, state-<stage>.json
//!                          the last epoch's weights, Adam's state and progress, for --resume
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::architecture::{Architecture, ArchitectureFile, CheckpointKind, Dims};
use crate::weights::WeightMap;
use crate::{LearnError, Result, Stats};

/// Writes `value` as pretty JSON through a temporary file and a rename.
pub(crate) fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).expect("serialisable") + "\n";
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, path)).map_err(LearnError::io(path))
}

/// Reads a JSON file of a checkpoint folder.
pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = pgvl_data::read_text(path)
        .map_err(|e| LearnError::BadCheckpoint { path: path.to_path_buf(), reason: e.to_string() })?;
    serde_json::from_str(&text)
        .map_err(|e| LearnError::BadCheckpoint { path: path.to_path_buf(), reason: e.to_string() })
}

/// Normalisation statistics saved beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Of the robot state x.
    pub x: Stats,
    /// Of the environment state y.
    pub y: Stats,
    /// Of the action u (identity for the classification head).
    pub u: Stats,
}

/// `config.json` of a checkpoint folder. Its `kind` is the architecture's
/// ([`CheckpointConfig::kind`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "ConfigFile", into = "ConfigFile")]
pub struct CheckpointConfig {
    /// The pgvl version that wrote it.
    pub pgvl_version: String,
    /// The world's name.
    pub world: String,
    /// The world's parameters (JSON text from the dataset's metadata).
    pub world_config: String,
    /// Dataset dimensions.
    pub dims: Dims,
    /// Which network, and its architecture.
    pub architecture: Architecture,
    /// The visuomotor variant (`latent/y`, ...), where applicable.
    pub variant: Option<String>,
    /// The stage's full training config.
    pub train: serde_json::Value,
    /// The dataset folder or file trained on.
    pub data: String,
    /// Checkpoints this stage started from (`--init`).
    pub init: Vec<String>,
    /// The backend that trained it.
    pub backend: String,
}

/// `config.json` as written: `kind` first, the architecture's parts as optional fields.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct ConfigFile {
    kind: CheckpointKind,
    pgvl_version: String,
    world: String,
    world_config: String,
    dims: Dims,
    architecture: ArchitectureFile,
    variant: Option<String>,
    train: serde_json::Value,
    data: String,
    init: Vec<String>,
    backend: String,
}

impl TryFrom<ConfigFile> for CheckpointConfig {
    type Error = String;
    fn try_from(f: ConfigFile) -> std::result::Result<Self, String> {
        Ok(Self {
            architecture: Architecture::from_file(f.kind, f.architecture)?,
            pgvl_version: f.pgvl_version,
            world: f.world,
            world_config: f.world_config,
            dims: f.dims,
            variant: f.variant,
            train: f.train,
            data: f.data,
            init: f.init,
            backend: f.backend,
        })
    }
}

impl From<CheckpointConfig> for ConfigFile {
    fn from(c: CheckpointConfig) -> Self {
        Self {
            kind: c.kind(),
            architecture: c.architecture.to_file(),
            pgvl_version: c.pgvl_version,
            world: c.world,
            world_config: c.world_config,
            dims: c.dims,
            variant: c.variant,
            train: c.train,
            data: c.data,
            init: c.init,
            backend: c.backend,
        }
    }
}

impl CheckpointConfig {
    /// Which network this is.
    pub fn kind(&self) -> CheckpointKind {
        self.architecture.kind()
    }

    /// The config of an `architecture` network trained on `data` (a file of `world`) with
    /// `train` settings, by this build's pgvl and backend; no variant and no `--init` checkpoints.
    pub(crate) fn new(
        world: &str,
        world_config: &str,
        dims: Dims,
        architecture: Architecture,
        train: serde_json::Value,
        data: &Path,
    ) -> Self {
        Self {
            pgvl_version: env!("CARGO_PKG_VERSION").into(),
            world: world.into(),
            world_config: world_config.into(),
            dims,
            architecture,
            variant: None,
            train,
            data: data.display().to_string(),
            init: vec![],
            backend: crate::backend_name().into(),
        }
    }
}

/// A checkpoint folder, read.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The folder.
    pub dir: PathBuf,
    /// Its `config.json`.
    pub config: CheckpointConfig,
    /// Its `normalization.json`.
    pub normalization: Normalization,
    /// Its best weights.
    pub weights: Weights,
    /// Whether its world's actions are discrete (from the world `config.json` names; false for
    /// an autoencoder).
    pub discrete_actions: bool,
}

/// The weights of a checkpoint.
pub type Weights = WeightMap;

impl Checkpoint {
    /// Reads the checkpoint folder `dir`.
    pub fn open(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(LearnError::BadCheckpoint {
                path: dir.to_path_buf(),
                reason: "not a checkpoint folder".into(),
            });
        }
        let config: CheckpointConfig = read_json(&dir.join("config.json"))?;
        let normalization: Normalization = read_json(&dir.join("normalization.json"))?;
        let wpath = dir.join("weights.safetensors");
        if !wpath.exists() {
            return Err(LearnError::BadCheckpoint { path: wpath, reason: "missing".into() });
        }
        let weights = WeightMap::read(&wpath)?;
        let mut ckpt =
            Self { dir: dir.to_path_buf(), config, normalization, weights, discrete_actions: false };
        ckpt.discrete_actions = ckpt.validate()?;
        Ok(ckpt)
    }

    /// Checks that the parts of the folder agree: the world of `config.json` exists and has the
    /// checkpoint's dimensions, the normalisation has one finite entry per column, and the
    /// architecture has every part its kind needs and no more parameters than the weights hold
    /// (so that nothing downstream builds a network the file cannot fill). Returns whether the
    /// world's actions are discrete.
    fn validate(&self) -> Result<bool> {
        let c = &self.config;
        let d = c.dims;
        let bad = |reason: String| LearnError::BadCheckpoint { path: self.dir.clone(), reason };
        // An autoencoder knows its world by name only (its images carry no world parameters).
        let mut discrete = false;
        if c.kind() != CheckpointKind::Autoencoder {
            use pgvl_world::World;
            let spec = pgvl_world::AnyWorld::from_meta(&c.world, &c.world_config)
                .map_err(|e| bad(format!("config.json `world`/`world_config`: {e}")))?
                .spec();
            discrete = spec.discrete_actions;
            for (name, found, expected) in
                [("dx", d.dx, spec.state_dim), ("du", d.du, spec.action_dim), ("dy", d.dy, spec.env_dim)]
            {
                if found != expected {
                    return Err(bad(format!(
                        "config.json `dims.{name}` = {found}, but its `{}` world has {expected}",
                        c.world
                    )));
                }
            }
            if c.kind() != CheckpointKind::Policy && (d.h, d.w) != (spec.image_height, spec.image_width) {
                return Err(bad(format!(
                    "config.json `dims` has {}×{} images, but its `{}` world renders {}×{}",
                    d.h, d.w, c.world, spec.image_height, spec.image_width
                )));
            }
        }
        let n = &self.normalization;
        for (name, stats, dim) in [("x", &n.x, d.dx), ("y", &n.y, d.dy), ("u", &n.u, d.du)] {
            if stats.mean.len() != dim || stats.std.len() != dim {
                return Err(bad(format!(
                    "normalization.json `{name}` has {} means and {} stds, expected {dim} each",
                    stats.mean.len(),
                    stats.std.len()
                )));
            }
            if stats.mean.iter().any(|v| !v.is_finite())
                || stats.std.iter().any(|v| !(v.is_finite() && *v > 0.0))
            {
                return Err(bad(format!(
                    "normalization.json `{name}`: expected finite means and finite stds > 0"
                )));
            }
        }
        let cost = crate::size::Cost::of_architecture(&c.architecture, &d);
        if let Some(e) = c.architecture.encoder()
            && let Err(err) = e.final_side(d.h, d.w)
        {
            return Err(bad(format!("config.json `architecture`: {err}")));
        }
        let held = self.weights.total_values();
        if cost.params > held {
            return Err(bad(format!(
                "config.json `architecture` describes {} parameters, weights.safetensors holds {held} values",
                cost.params
            )));
        }
        Ok(discrete)
    }

    /// Errors unless this checkpoint holds a network of `kind`.
    pub fn expect_kind(&self, kind: CheckpointKind, flag: &str) -> Result<()> {
        if self.config.kind() == kind {
            Ok(())
        } else {
            Err(LearnError::BadCheckpoint {
                path: self.dir.clone(),
                reason: format!(
                    "{flag}: holds a `{}` network, expected `{}`",
                    self.config.kind().name(),
                    kind.name()
                ),
            })
        }
    }
}
