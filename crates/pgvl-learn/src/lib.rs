//! pgvl's networks and training procedures (paper Section II-B to II-D, Eq. 1-4, Fig. 2,
//! Algorithm 1). The only crate that depends on the deep-learning framework (burn).
//!
//! - [`PolicyNet`]: π_mp(x, y) → u, trained on `D_plan` with Eq. 1 ([`train_policy`]);
//! - [`Encoder`] / [`Decoder`]: g_enc / g_dec, trained on `D_auto` with Eq. 2 ([`train_autoencoder`]);
//! - [`LatentMap`]: f_latent(z) → y or (x, y);
//! - [`Visuomotor`]: π_img(x, I) = π_mp(x, f_latent(g_enc(I))) (Eq. 3), trained on `D_demo` with
//!   Eq. 4 in the six [`Variant`]s ([`train_visuomotor`]);
//! - the baselines [`ImageBc`] ([`train_image_bc`]) and [`EnvDecoder`] ([`train_env_decoder`]);
//! - [`pgvl_algorithm_1`]: the whole of Algorithm 1 in one function.
//!
//! Every stage writes a checkpoint folder ([`Checkpoint`]): weights in safetensors with
//! PyTorch-style names, the normalisation statistics, the resolved config, per-epoch metrics.

mod architecture;
mod backend;
mod bench;
mod checkpoint;
mod cpu;
mod data;
mod error;
mod fit;
mod inference;
mod nn;
mod procedures;
mod size;
mod weights;

pub use backend::{backend_name, device, flush_denormals};
/// pgvl's convolution kernels on plain slices, for the layer benchmark
/// (`cargo bench -p pgvl-learn --bench conv_layers`); the networks reach them through burn.
#[cfg(feature = "flex")]
#[doc(hidden)]
pub mod kernels {
    pub use crate::cpu::conv::{Geometry, Grads, Layer, backward, forward};
}
pub use architecture::{Architecture, CheckpointKind, Dims};
pub use bench::{BenchLine, BenchNet, TrainFlops, bench_train, nominal_peak_gflops};
pub use checkpoint::{Checkpoint, CheckpointConfig, Normalization, Weights};
pub use data::{EpisodeSet, ImageSet, Stats};
pub use error::{LearnError, Result};
pub use fit::{EpochRecord, FitConfig, Schedule, StageDir, TrainProgress, remove_scratch};
pub use inference::{ImagePolicyRunner, MpPolicy};
pub use nn::{
    Decoder, Encoder, EncoderConfig, EnvDecoder, Head, ImageBc, LatentMap, Mlp, PolicyConfig, PolicyNet,
    SetConfig, SetEncoder, SlotLayout, Visuomotor,
};
pub use procedures::{
    Algorithm1Config, AutoencoderTrainConfig, BaselineTrainConfig, PolicyTrainConfig, Variant,
    VisuomotorTrainConfig, pgvl_algorithm_1, train_autoencoder, train_env_decoder, train_image_bc,
    train_policy, train_visuomotor,
};
pub use size::{Cost, check_fits};
