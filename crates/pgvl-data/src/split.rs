//! The four dataset splits and their files.

/// The dataset splits, each written to `<name>.safetensors`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// `D_plan`: the expert's trajectories, for behavioural cloning of π_mp (Eq. 1).
    Plan,
    /// `D_demo`: demonstrations with images, for the visuomotor policy (Eq. 4).
    Demo,
    /// `D_auto`: unlabelled images for the autoencoder (Eq. 2).
    Auto,
    /// Held-out trajectories for evaluation rollouts.
    Test,
}

impl Split {
    /// All splits in the order they are generated.
    pub const ALL: [Split; 4] = [Split::Plan, Split::Demo, Split::Auto, Split::Test];

    /// The split's name (`plan`, `demo`, `auto`, `test`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Plan => "plan",
            Self::Demo => "demo",
            Self::Auto => "auto",
            Self::Test => "test",
        }
    }

    /// The seed stream of this split: fixed per split, so that resizing one split leaves
    /// every other split's bytes unchanged.
    pub(crate) fn stream(self) -> u64 {
        match self {
            Self::Plan => 1,
            Self::Demo => 2,
            Self::Auto => 3,
            Self::Test => 4,
        }
    }

    /// The file name of the split inside a dataset folder.
    pub fn file_name(self) -> String {
        format!("{}.safetensors", self.name())
    }
}
