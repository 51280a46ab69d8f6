//! The one list of worlds: every built-in [`WorldEntry`] and every one a program adds with
//! [`register`], each behind a [`WorldPlugin`], so that code that knows a world only by its name
//! (the command line, the Python package, a dataset's `config.json`) runs it.

use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::RwLock;

use pgvl_data::{DatasetConfig, GenerateReport, Progress, Shard};
use pgvl_learn::PolicyTrainConfig;
use pgvl_world::{AnyWorld, DynWorld, World};

use crate::dagger::DatasetSource;
use crate::reproduce::{DemoResults, Observer, Results, SeedResults};
use crate::settings::{ReproduceConfig, Scale};
use crate::worlds::{
    ArmObstaclesGenerateConfig, GridGenerateConfig, GridObstaclesGenerateConfig, PandaData,
    ReacherGenerateConfig, WorldEntry, WorldExpert,
};
use crate::{ExperimentError, Result};

/// The built-in worlds, in `--help` order: one line per world.
static BUILT_IN: [&dyn WorldPlugin; 5] = [
    &Plugin::<GridGenerateConfig>(PhantomData),
    &Plugin::<ReacherGenerateConfig>(PhantomData),
    &Plugin::<GridObstaclesGenerateConfig>(PhantomData),
    &Plugin::<ArmObstaclesGenerateConfig>(PhantomData),
    &Plugin::<PandaData>(PhantomData),
];

/// Makes [`AnyWorld::from_meta`] build the built-in worlds that `pgvl-world` does not know
/// itself (the Panda), once per process; every function of this module that lists worlds calls
/// it, and so does `pgvl::main`.
pub fn register_built_in() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for p in BUILT_IN {
            // A built-in default that cannot build is a bug the registry's tests catch.
            let _ = p.register_world();
        }
    });
}

/// The worlds added with [`register`], in the order they were added.
static REGISTERED: RwLock<Vec<&'static dyn WorldPlugin>> = RwLock::new(Vec::new());

/// What a world says about itself without its type: names, help, report shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorldInfo {
    /// The name on the command line and in configs (`grid`).
    pub name: &'static str,
    /// One line for `--help`.
    pub about: &'static str,
    /// The Gymnasium environment id (`pgvl/Grid-v0`).
    pub env_id: String,
    /// Steps before an environment episode is truncated.
    pub episode_steps: usize,
    /// Whether actions and goal deviations are continuous.
    pub continuous: bool,
    /// Whether the world has obstacles.
    pub obstacles: bool,
    /// The config key that `--sim` sets, for worlds with a choice of simulator.
    pub sim_key: Option<&'static str>,
}

/// Adds world `W` to the list, so that the command line (`pgvl generate`, `reproduce`, `bench`,
/// `worlds`), the Python package and every reader of datasets and checkpoints know it by
/// [`WorldEntry::NAME`]. Call it once at the start of a program, before the command line
/// parses its arguments:
///
/// ```ignore
/// pgvl_experiment::register::<LineConfig>()?;
/// ```
///
/// Registering a name again replaces it. A built-in name is refused, and so is a world that
/// cannot be built from its default config.
pub fn register<W: WorldEntry>() -> Result<()> {
    if BUILT_IN.iter().any(|p| p.name() == W::NAME) {
        return Err(ExperimentError::input(format!(
            "register::<{}>(): `{}` is a built-in world",
            std::any::type_name::<W>(),
            W::NAME
        )));
    }
    register_built_in();
    let plugin: &'static dyn WorldPlugin = &Plugin::<W>(PhantomData);
    plugin.register_world()?;
    let mut list = REGISTERED.write().unwrap_or_else(std::sync::PoisonError::into_inner);
    list.retain(|p| p.name() != W::NAME);
    list.push(plugin);
    Ok(())
}

/// The world of `W`'s config whose own parameters ([`WorldEntry::PARAMS`]) are `params` (a
/// dataset's `world_config`), as [`pgvl_world::register_world`] takes it.
fn build_world<W: WorldEntry>(params: &str) -> std::result::Result<Box<dyn DynWorld>, String> {
    let mut cfg = serde_json::to_value(W::default()).map_err(|e| e.to_string())?;
    cfg[W::PARAMS] = serde_json::from_str(params).map_err(|e| e.to_string())?;
    let cfg: W = serde_json::from_value(cfg).map_err(|e| e.to_string())?;
    cfg.validate_world().map_err(|e| e.to_string())?;
    Ok(match cfg.world().map_err(|e| e.to_string())? {
        AnyWorld::Other(w) => w,
        built_in => Box::new(built_in),
    })
}

/// Every world: the built-in ones, then the registered ones.
pub fn plugins() -> Vec<&'static dyn WorldPlugin> {
    register_built_in();
    let registered = REGISTERED.read().unwrap_or_else(std::sync::PoisonError::into_inner);
    BUILT_IN.iter().copied().chain(registered.iter().copied()).collect()
}

/// Every world's [`WorldInfo`], in `--help` order.
pub fn worlds() -> Vec<WorldInfo> {
    plugins().iter().map(|p| p.info()).collect()
}

/// The world named `name`, or bad input naming every world.
pub fn plugin(name: &str) -> Result<&'static dyn WorldPlugin> {
    let all = plugins();
    all.iter().find(|p| p.name() == name).copied().ok_or_else(|| {
        let names: Vec<&str> = all.iter().map(|p| p.name()).collect();
        ExperimentError::input(format!("world `{name}`: expected one of {}", names.join(", ")))
    })
}

/// A world as code that knows it by name sees it: its configs as values behind [`WorldConfig`]
/// and [`ReproduceRun`]. Every [`WorldEntry`] is one, through [`register`].
pub trait WorldPlugin: Send + Sync {
    /// The world's name ([`WorldEntry::NAME`]).
    fn name(&self) -> &'static str;
    /// Names, help and report shape.
    fn info(&self) -> WorldInfo;
    /// Registers the world's own type with [`pgvl_world::register_world`] under the name its
    /// datasets record, for readers of metadata (nothing for `pgvl-world`'s own worlds).
    fn register_world(&self) -> Result<()>;
    /// The `generate` config's defaults.
    fn default_config(&self) -> Box<dyn WorldConfig>;
    /// The `generate` config from its layers (see [`WorldEntry::resolve`]), checked.
    fn resolve(
        &self,
        file: Option<&Path>,
        sets: &[String],
        seed: Option<u64>,
    ) -> Result<Box<dyn WorldConfig>>;
    /// The `generate` config from a program's keywords (see [`WorldEntry::resolve_keywords`]).
    fn resolve_keywords(&self, keywords: toml::Table, origin: &str) -> Result<Box<dyn WorldConfig>>;
    /// A saved `generate` config (a dataset's `config.json`), its world checked.
    fn read_saved(&self, json: serde_json::Value) -> std::result::Result<Box<dyn WorldConfig>, String>;
    /// `--sim`'s override (see [`WorldEntry::sim_set`]).
    fn sim_set(&self, sim: &str, prefix: &str) -> Result<String>;
    /// π_mp's settings in `reproduce` at paper scale: the defaults of `pgvl dagger`.
    fn paper_policy(&self) -> PolicyTrainConfig;
    /// The `reproduce` config at `scale` from its layers (see [`ReproduceConfig::resolve`]).
    fn reproduce(&self, scale: Scale, file: Option<&Path>, sets: &[String]) -> Result<Box<dyn ReproduceRun>>;
}

/// A world's `generate` config, whichever world it is.
pub trait WorldConfig: Send + Sync + std::fmt::Debug {
    /// The world's names, help and report shape.
    fn info(&self) -> WorldInfo;
    /// The config as JSON: as `config.json` saves it (`pretty`: indented, a final newline), or on
    /// one line.
    fn to_json(&self, pretty: bool) -> Result<String>;
    /// The config as TOML, as `--print-config` shows it.
    fn to_toml(&self) -> Result<String>;
    /// The dataset part (seed, stay steps, splits).
    fn dataset(&self) -> DatasetConfig;
    /// The split sizes, to change them.
    fn splits_mut(&mut self) -> &mut pgvl_data::SplitsConfig;
    /// The side of the world's square images.
    fn image_side(&self) -> usize;
    /// The world.
    fn world(&self) -> Result<AnyWorld>;
    /// Its expert.
    fn expert(&self) -> WorldExpert;
    /// The world's own parameters as JSON (the datasets' `world_config`).
    fn world_config_json(&self) -> Result<String>;
    /// Images `pgvl bench generate` renders.
    fn bench_images(&self) -> usize;
    /// Generates shard `shard` of every split into `dir` (see [`WorldEntry::generate_shard`]).
    fn generate_shard(&self, dir: &Path, shard: Shard, progress: &dyn Progress) -> Result<GenerateReport>;
}

/// A world's `reproduce` config, whichever world it is, and the runs it starts.
pub trait ReproduceRun: Send + Sync {
    /// The world's names, help and report shape.
    fn info(&self) -> WorldInfo;
    /// The config as TOML, as `--print-config` shows it.
    fn to_toml(&self) -> Result<String>;
    /// Checks `--demos` counts against the demonstration split, before anything is written.
    fn check_demos(&self, counts: &[usize]) -> Result<Vec<usize>>;
    /// Runs `study` into `dir` at `scale`, at most `jobs` training stages at once.
    fn run(
        &self,
        study: Study<'_>,
        scale: Scale,
        dir: &Path,
        jobs: Option<usize>,
        observer: &dyn Observer,
    ) -> Result<Studied>;
}

/// What a `reproduce` run runs ([`ReproduceRun::run`]).
#[derive(Debug, Clone, Copy)]
pub enum Study<'a> {
    /// The pipeline once ([`crate::reproduce::run`]).
    One,
    /// The pipeline over this many seeds ([`crate::reproduce::run_seeds`]).
    Seeds(usize),
    /// The demonstration-count study ([`crate::reproduce::run_demos`]).
    Demos {
        /// The demonstration counts.
        counts: &'a [usize],
        /// Seeds per count.
        seeds: usize,
    },
}

/// What a [`Study`] gave.
#[derive(Debug)]
pub enum Studied {
    /// [`Study::One`]'s results.
    One(Results),
    /// [`Study::Seeds`]' results.
    Seeds(SeedResults),
    /// [`Study::Demos`]' results.
    Demos(DemoResults),
}

/// World `W` as a [`WorldPlugin`].
struct Plugin<W>(PhantomData<fn() -> W>);

/// [`WorldInfo`] of `W`.
pub(crate) fn info<W: WorldEntry>() -> WorldInfo {
    WorldInfo {
        name: W::NAME,
        about: W::ABOUT,
        env_id: W::env_id(),
        episode_steps: W::EPISODE_STEPS,
        continuous: W::CONTINUOUS,
        obstacles: W::OBSTACLES,
        sim_key: W::SIM_KEY,
    }
}

impl<W: WorldEntry> WorldPlugin for Plugin<W> {
    fn name(&self) -> &'static str {
        W::NAME
    }
    fn info(&self) -> WorldInfo {
        info::<W>()
    }
    fn register_world(&self) -> Result<()> {
        let spec = W::default().world()?.spec().name;
        if !matches!(spec, pgvl_world::GridWorld::NAME | pgvl_world::ReacherWorld::NAME) {
            pgvl_world::register_world(spec, build_world::<W>);
        }
        Ok(())
    }
    fn default_config(&self) -> Box<dyn WorldConfig> {
        Box::new(Config(W::default()))
    }
    fn resolve(
        &self,
        file: Option<&Path>,
        sets: &[String],
        seed: Option<u64>,
    ) -> Result<Box<dyn WorldConfig>> {
        Ok(Box::new(Config(W::resolve(file, sets, seed)?)))
    }
    fn resolve_keywords(&self, keywords: toml::Table, origin: &str) -> Result<Box<dyn WorldConfig>> {
        Ok(Box::new(Config(W::resolve_keywords(keywords, origin)?)))
    }
    fn read_saved(&self, json: serde_json::Value) -> std::result::Result<Box<dyn WorldConfig>, String> {
        let cfg: W = serde_json::from_value(json).map_err(|e| e.to_string())?;
        cfg.validate_world().map_err(|e| e.to_string())?;
        Ok(Box::new(Config(cfg)))
    }
    fn sim_set(&self, sim: &str, prefix: &str) -> Result<String> {
        W::sim_set(sim, prefix)
    }
    fn paper_policy(&self) -> PolicyTrainConfig {
        W::reproduce_defaults(Scale::Paper).policy
    }
    fn reproduce(&self, scale: Scale, file: Option<&Path>, sets: &[String]) -> Result<Box<dyn ReproduceRun>> {
        Ok(Box::new(ReproduceConfig::<W>::resolve(scale, file, sets)?))
    }
}

/// A `generate` config as a [`WorldConfig`].
#[derive(Debug)]
struct Config<W>(W);

impl<W: WorldEntry + std::fmt::Debug> WorldConfig for Config<W> {
    fn info(&self) -> WorldInfo {
        info::<W>()
    }
    fn to_json(&self, pretty: bool) -> Result<String> {
        let json = ExperimentError::json("config");
        Ok(if pretty {
            serde_json::to_string_pretty(&self.0).map_err(json)? + "\n"
        } else {
            serde_json::to_string(&self.0).map_err(json)?
        })
    }
    fn to_toml(&self) -> Result<String> {
        toml::to_string(&self.0).map_err(|e| ExperimentError::input(format!("config as TOML: {e}")))
    }
    fn dataset(&self) -> DatasetConfig {
        self.0.dataset()
    }
    fn splits_mut(&mut self) -> &mut pgvl_data::SplitsConfig {
        self.0.splits_mut()
    }
    fn image_side(&self) -> usize {
        self.0.image_side()
    }
    fn world(&self) -> Result<AnyWorld> {
        self.0.world()
    }
    fn expert(&self) -> WorldExpert {
        self.0.expert()
    }
    fn world_config_json(&self) -> Result<String> {
        self.0.world_config_json()
    }
    fn bench_images(&self) -> usize {
        W::BENCH_IMAGES
    }
    fn generate_shard(&self, dir: &Path, shard: Shard, progress: &dyn Progress) -> Result<GenerateReport> {
        self.0.generate_shard(dir, shard, progress)
    }
}

impl<W: WorldEntry> ReproduceRun for ReproduceConfig<W> {
    fn info(&self) -> WorldInfo {
        info::<W>()
    }
    fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| ExperimentError::input(format!("config as TOML: {e}")))
    }
    fn check_demos(&self, counts: &[usize]) -> Result<Vec<usize>> {
        crate::reproduce::check_demos(self, counts)
    }
    fn run(
        &self,
        study: Study<'_>,
        scale: Scale,
        dir: &Path,
        jobs: Option<usize>,
        observer: &dyn Observer,
    ) -> Result<Studied> {
        use crate::reproduce::{run, run_demos, run_seeds};
        Ok(match study {
            Study::One => Studied::One(run(self, scale, dir, jobs, observer)?),
            Study::Seeds(seeds) => Studied::Seeds(run_seeds(self, scale, dir, seeds, jobs, observer)?),
            Study::Demos { counts, seeds } => {
                Studied::Demos(run_demos(self, scale, dir, counts, seeds, jobs, observer)?)
            }
        })
    }
}

/// A dataset folder's `config.json` (the `generate` config): its path, the world its `world`
/// key names, and the JSON, for a plugin to read as that world's config.
pub(crate) fn read_generate_config(dir: &Path) -> Result<(PathBuf, String, serde_json::Value)> {
    let path = dir.join("config.json");
    let bad = |m: String| ExperimentError::input(format!("{}: {m}", path.display()));
    let text = pgvl_data::read_text(&path)
        .map_err(|e| bad(format!("{e} (expected the config `pgvl generate` saves)")))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let Some(name) = value.get("world").and_then(|w| w.as_str()).map(str::to_owned) else {
        return Err(bad("expected a `world` key naming the world (the config `pgvl generate` saves)".into()));
    };
    Ok((path, name, value))
}

/// Checks that a dataset folder's `config.json` (the `generate` config) describes its split
/// files: each `*.safetensors` file's metadata names the config's world, world parameters and
/// seed. Bad input naming the file and the key where they disagree.
pub fn check_dataset_config(dir: &Path) -> Result<()> {
    let (path, name, value) = read_generate_config(dir)?;
    let bad = |m: String| ExperimentError::input(format!("{}: {m}", path.display()));
    let cfg = plugin(&name)?.read_saved(value).map_err(bad)?;
    let expected = (|| -> Result<[String; 3]> {
        let world = cfg.world()?.spec().name.to_string();
        Ok([world, cfg.world_config_json()?, cfg.dataset().seed.to_string()])
    })()
    .map_err(|e| bad(e.to_string()))?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(ExperimentError::io("reading", dir))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
        .collect();
    files.sort();
    for file in files {
        // The header alone: merging reads the tensors.
        let meta = pgvl_data::SafetensorsFile::read_metadata(&file)?;
        for (key, want) in ["world", "world_config", "seed"].iter().zip(&expected) {
            let found = meta.get(*key).map(String::as_str).unwrap_or("");
            if found != want {
                return Err(ExperimentError::input(format!(
                    "{}: metadata `{key}` is {found:?} but {} says {want:?}: the config is not the one its data were generated with",
                    file.display(),
                    path.display()
                )));
            }
        }
    }
    Ok(())
}

/// Reads `dir/config.json` once: the config of the world named by its `world` key, which must be
/// a world of kind `world` (the dataset files' world, e.g. `grid` for `grid-obstacles`).
pub fn dataset_source(dir: &Path, world: &str) -> Result<DatasetSource> {
    let (path, name, value) = read_generate_config(dir)?;
    let bad = |e: &dyn std::fmt::Display| ExperimentError::input(format!("{}: {e}", path.display()));
    let plugin = plugin(&name)?;
    let cfg = plugin.read_saved(value).map_err(|e| bad(&e))?;
    let kind = cfg.world().map_err(|e| bad(&e))?.spec().name;
    let source = DatasetSource { expert: cfg.expert(), policy: plugin.paper_policy() };
    if kind != world {
        return Err(bad(&format!("a `{name}` config, but the data are of the `{world}` world")));
    }
    Ok(source)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_world_is_found_by_name_and_names_its_config() {
        let infos = worlds();
        let names: Vec<&str> = infos.iter().map(|w| w.name).collect();
        assert_eq!(names[..4], ["grid", "reacher", "grid-obstacles", "arm-obstacles"]);
        for w in &infos {
            let p = plugin(w.name).unwrap();
            assert_eq!(&p.info(), w);
            let saved: serde_json::Value =
                serde_json::from_str(&p.default_config().to_json(true).unwrap()).unwrap();
            assert_eq!(saved["world"], w.name);
        }
        let ids: Vec<String> = infos.iter().take(4).map(|w| w.env_id.clone()).collect();
        assert_eq!(ids, ["pgvl/Grid-v0", "pgvl/Reacher-v0", "pgvl/GridObstacles-v0", "pgvl/ArmObstacles-v0"]);
        let e = plugin("mars").err().unwrap().to_string();
        assert!(e.contains("mars") && e.contains("grid-obstacles"), "{e}");
        let e = register::<GridGenerateConfig>().unwrap_err().to_string();
        assert!(e.contains("built-in"), "{e}");
    }
}
