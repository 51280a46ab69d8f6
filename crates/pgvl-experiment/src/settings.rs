//! The plain config data of the pipelines, apart from the pipelines that run them, so that the
//! worlds' presets (`worlds/`), DAgger (`dagger.rs`), `reproduce` and the config reader all
//! depend on it and it on none of them: `reproduce`'s [`Scale`] and [`ReproduceConfig`], and
//! DAgger's [`DaggerConfig`], [`ImageDaggerConfig`] and [`DaggerRunConfig`].

use pgvl_eval::RolloutConfig;
use pgvl_learn::{
    AutoencoderTrainConfig, BaselineTrainConfig, PolicyTrainConfig, Variant, VisuomotorTrainConfig,
};
use serde::{Deserialize, Serialize};

use crate::{ExperimentError, Result};

/// The size presets of `pgvl reproduce --scale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// The paper's dataset sizes and our default epochs.
    Paper,
    /// The same pipeline on small data, in a few minutes.
    Quick,
}

impl Scale {
    /// Every scale.
    pub const ALL: [Scale; 2] = [Scale::Paper, Scale::Quick];

    /// The name on the command line and in a saved `config.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Quick => "quick",
        }
    }

    /// One line for `--help`.
    pub fn about(self) -> &'static str {
        match self {
            Self::Paper => "The paper's dataset sizes and our default epochs",
            Self::Quick => "The same pipeline on small data, in a few minutes",
        }
    }
}

/// A table of the paper that a world's `reproduce` report holds its figures against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PaperTable {
    /// Table II, the grid (Section III-A).
    II,
    /// Table III, the reacher (Section III-B).
    III,
}

/// The full config of `pgvl reproduce <world>`, saved as `DIR/config.json`; `D` is the world's
/// `generate` config.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReproduceConfig<D> {
    /// The datasets.
    pub data: D,
    /// π_mp (Eq. 1).
    pub policy: PolicyTrainConfig,
    /// The autoencoder (Eq. 2).
    pub autoencoder: AutoencoderTrainConfig,
    /// The six variants (Eq. 4).
    pub visuomotor: VisuomotorTrainConfig,
    /// Both baselines.
    pub baseline: BaselineTrainConfig,
    /// Rollouts.
    pub eval: RolloutConfig,
    /// DAgger with the planner as the expert for one PGVL variant and for BC from images
    /// (`rounds = 0`: neither).
    pub dagger: ImageDaggerConfig,
}

/// DAgger's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerConfig {
    /// Rounds of rollouts, relabelling and retraining after the first π_mp (0: cloning alone).
    pub rounds: usize,
    /// β: in round r (1, 2, ...) each step of a rollout takes the expert's action with
    /// probability β^r and the policy's otherwise (0: the policy alone).
    pub beta: f64,
    /// Rollouts per round, from the starts and layouts of this many planner trajectories,
    /// drawn anew each round.
    pub episodes: usize,
    /// Steps a rollout runs beyond the length of the planner trajectory it starts from.
    pub slack: usize,
    /// Seed of the draws: the trajectories and which steps follow the expert.
    pub seed: u64,
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self { rounds: 3, beta: 0.5, episodes: 1000, slack: 10, seed: 0 }
    }
}

/// The most rounds one run takes.
pub const MAX_ROUNDS: usize = 100;
/// The longest slack, in steps.
pub const MAX_SLACK: usize = 10_000;

impl DaggerConfig {
    /// Checks the fields (under `prefix`, e.g. `dagger.`), naming the first bad one.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let bad = |field: &str, value: String, expected: &str| {
            Err(ExperimentError::input(format!("{prefix}{field} = {value}: expected {expected}")))
        };
        if self.rounds > MAX_ROUNDS {
            return bad("rounds", self.rounds.to_string(), &format!("at most {MAX_ROUNDS}"));
        }
        if !(0.0..=1.0).contains(&self.beta) {
            return bad("beta", self.beta.to_string(), "a number from 0 to 1");
        }
        if self.rounds > 0 && self.episodes == 0 {
            return bad("episodes", "0".into(), "at least 1 rollout per round");
        }
        if self.slack > MAX_SLACK {
            return bad("slack", self.slack.to_string(), &format!("at most {MAX_SLACK} steps"));
        }
        Ok(())
    }
}

/// Everything `pgvl dagger` runs: π_mp's training stage and DAgger's settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerRunConfig {
    /// π_mp's architecture and optimisation, the same in every round.
    pub policy: PolicyTrainConfig,
    /// The rounds.
    pub dagger: DaggerConfig,
}

/// DAgger for the image policies of `pgvl reproduce` (its `dagger.*` keys): the chosen PGVL
/// variant and BC from images, each given the same rounds of rollouts and relabelling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImageDaggerConfig {
    /// Rounds after the method trained on the demonstrations (0: no DAgger methods).
    pub rounds: usize,
    /// β, as in [`DaggerConfig::beta`].
    pub beta: f64,
    /// Rollouts per round, from the starts and layouts of this many planner trajectories
    /// (the `plan` split), drawn anew each round.
    pub episodes: usize,
    /// Steps a rollout runs beyond the length of the planner trajectory it starts from.
    pub slack: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// The PGVL variant trained by DAgger beside BC from images.
    pub variant: Variant,
}

impl Default for ImageDaggerConfig {
    fn default() -> Self {
        let d = DaggerConfig::default();
        Self {
            rounds: 0,
            beta: d.beta,
            episodes: d.episodes,
            slack: d.slack,
            seed: d.seed,
            variant: Variant::E2eY,
        }
    }
}

impl ImageDaggerConfig {
    /// The rounds' schedule as [`DaggerConfig`].
    pub fn schedule(&self) -> DaggerConfig {
        DaggerConfig {
            rounds: self.rounds,
            beta: self.beta,
            episodes: self.episodes,
            slack: self.slack,
            seed: self.seed,
        }
    }

    /// Checks the fields (under `prefix`, e.g. `dagger.`), naming the first bad one.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        self.schedule().validate(prefix)
    }
}
