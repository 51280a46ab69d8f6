//! Algorithm 1 (Planner Guided Visual Learning) as one function.

use super::*;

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
