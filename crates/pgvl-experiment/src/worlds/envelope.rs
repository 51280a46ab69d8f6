//! What every world's `generate` config has: the [`Envelope`] of its own parameters, declared
//! once by [`generate_config!`](crate::generate_config).

use pgvl_data::{DatasetConfig, SplitsConfig};

/// The keys every world's `generate` config has around the world's own: `world` (its name),
/// `seed`, `stay_steps` and `splits`. [`generate_config!`](crate::generate_config) declares a
/// config with them and implements this trait.
pub trait Envelope {
    /// The `world` key: the name the config says it configures.
    fn world_key(&self) -> &str;
    /// The master seed, to read or change it.
    fn seed_mut(&mut self) -> &mut u64;
    /// The split sizes, to change them.
    fn splits_mut(&mut self) -> &mut SplitsConfig;
    /// The dataset part of the config: seed, stay steps, splits.
    fn dataset(&self) -> DatasetConfig;
}

/// Declares a world's `generate` config: a struct with the [`Envelope`]'s keys (`world`,
/// `seed`, `stay_steps`, then the world's own fields, then `splits`), serialised in that order
/// with every key checked (`deny_unknown_fields`) and missing keys taken from the struct's
/// `Default` (which the world writes, with `world` set to its name).
///
/// ```
/// # use serde::{Deserialize, Serialize};
/// # #[derive(Debug, Clone, Default, Serialize, Deserialize)] pub struct LineConfig { cells: usize }
/// pgvl_experiment::generate_config! {
///     /// `pgvl generate line`'s config.
///     pub struct LineData {
///         /// The line's parameters.
///         pub line: LineConfig,
///     }
/// }
/// # impl Default for LineData {
/// #     fn default() -> Self {
/// #         Self { world: "line".into(), seed: 0, stay_steps: 0, line: LineConfig::default(), splits: Default::default() }
/// #     }
/// # }
/// use pgvl_experiment::Envelope;
/// assert_eq!(LineData::default().world_key(), "line");
/// ```
///
/// A config generic over a [`Preset`](crate::worlds::Preset) (`struct GridData<P: Preset>`)
/// gets a private `preset: PhantomData<P>` field besides.
#[macro_export]
macro_rules! generate_config {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident < $p:ident : $bound:path > {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, $crate::__private::serde::Serialize, $crate::__private::serde::Deserialize)]
        #[serde(crate = "pgvl_experiment::__private::serde", default, deny_unknown_fields, bound = "")]
        $vis struct $name<$p: $bound> {
            /// Always the config's world name, so that a saved `config.json` says what it
            /// configures.
            pub world: String,
            /// The master seed.
            pub seed: u64,
            /// "Stay" steps appended at the goal to every trajectory (see
            /// `DatasetConfig::stay_steps`).
            pub stay_steps: usize,
            $( $(#[$fmeta])* pub $field: $ty, )*
            /// The split sizes.
            pub splits: $crate::__private::SplitsConfig,
            #[serde(skip)]
            preset: ::std::marker::PhantomData<$p>,
        }
        $crate::generate_config!(@envelope $name<$p: $bound>);
    };
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, $crate::__private::serde::Serialize, $crate::__private::serde::Deserialize)]
        #[serde(crate = "pgvl_experiment::__private::serde", default, deny_unknown_fields)]
        $vis struct $name {
            /// Always the config's world name, so that a saved `config.json` says what it
            /// configures.
            pub world: String,
            /// The master seed.
            pub seed: u64,
            /// "Stay" steps appended at the goal to every trajectory (see
            /// `DatasetConfig::stay_steps`).
            pub stay_steps: usize,
            $( $(#[$fmeta])* pub $field: $ty, )*
            /// The split sizes.
            pub splits: $crate::__private::SplitsConfig,
        }
        $crate::generate_config!(@envelope $name<>);
    };
    (@envelope $name:ident < $($p:ident : $bound:path)? >) => {
        impl<$($p: $bound)?> $crate::Envelope for $name<$($p)?> {
            fn world_key(&self) -> &str {
                &self.world
            }
            fn seed_mut(&mut self) -> &mut u64 {
                &mut self.seed
            }
            fn splits_mut(&mut self) -> &mut $crate::__private::SplitsConfig {
                &mut self.splits
            }
            fn dataset(&self) -> $crate::__private::DatasetConfig {
                $crate::__private::DatasetConfig {
                    seed: self.seed,
                    stay_steps: self.stay_steps,
                    splits: self.splits.clone(),
                }
            }
        }
    };
}
