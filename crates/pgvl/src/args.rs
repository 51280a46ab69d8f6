//! The command line's flags and subcommands (clap): what each command takes, nothing it does.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::plan;

/// An error in the caller's input: reported on one line, exit code 2.
#[derive(Debug)]
pub(crate) struct BadInput(pub String);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadInput {}

#[derive(Parser)]
#[command(
    name = "pgvl",
    version,
    about = "Motion planner guided visuomotor policy learning (generate datasets, inspect them, benchmark)",
    long_about = "Motion planner guided visuomotor policy learning.\n\n\
        A motion planner on the low-dimensional world generates the planner dataset; behavioural \
        cloning learns π_mp(x, y); an autoencoder learns a latent from unlabelled images; both are \
        joined into a visuomotor policy π_img(x, I) trained on few image demonstrations.\n\n\
        Quick start:\n  pgvl reproduce grid --out runs/quick --scale quick   # everything, small\n  \
        pgvl reproduce reacher --out runs/rq --scale quick  # the reacher (Table III), small\n  \
        pgvl generate grid --out runs/grid\n  pgvl inspect runs/grid/demo.safetensors --png demo.png\n  \
        pgvl train policy --data runs/grid --out runs/policy\n  \
        pgvl eval --checkpoint runs/policy --data runs/grid --out results.json"
)]
pub(crate) struct Cli {
    /// Print no progress bars or logs (they are also off when stderr is not a terminal).
    #[arg(long, short, global = true)]
    pub(crate) quiet: bool,
    /// Worker threads for data generation and training (default: all cores).
    #[arg(long, global = true, value_name = "N")]
    pub(crate) threads: Option<usize>,
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Generate a world's datasets: plan, demo, auto and test splits as safetensors files.
    Generate(GenerateArgs),
    /// Join the shard folders of a sharded `generate --shard I/N` into one dataset, byte-identical to an unsharded run.
    Merge(MergeArgs),
    /// Train one stage: π_mp, the autoencoder, a visuomotor variant, or a baseline.
    Train(TrainArgs),
    /// Run a whole experiment: generate, train every method, evaluate, report (Table II or III).
    Reproduce(ReproduceArgs),
    /// Roll a trained policy out from every test trajectory and score it with the paper's metrics.
    Eval(EvalArgs),
    /// Train π_mp by DAgger: roll it out, let the planner relabel every visited state, retrain; each round scored.
    Dagger(DaggerArgs),
    /// Solve a file of planar-arm or Panda problems with RRT-Connect: one JSON line each.
    Plan(PlanArgs),
    /// Write a random set of planar-arm or Panda problems, in `plan`'s format.
    Problems(ProblemsArgs),
    /// Print a dataset file's tensors, statistics, metadata and episodes; optionally draw them.
    Inspect(InspectArgs),
    /// Write a dataset split in a format other tools read: a LeRobot v3.0 dataset (parquet).
    Export(ExportArgs),
    /// List the worlds `generate`, `reproduce` and `bench generate` take: the built-in ones and any the program registered.
    Worlds {
        /// One JSON object per line (name, about, env_id, episode_steps, continuous, obstacles, sim_key).
        #[arg(long)]
        json: bool,
    },
    /// Measure speed and print a table.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

/// The config layers every command shares: a file, then `--set` overrides.
#[derive(Args)]
pub(crate) struct ConfigArgs {
    /// A TOML config file (or a saved config.json) with any of the command's keys; `--print-config` lists them.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Override one config key with a dotted name, e.g. `--set fit.epochs=5` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) sets: Vec<String>,
}

/// Every world (the built-in ones and those the program registered), as `generate`,
/// `reproduce` and `bench generate` take them.
pub(crate) fn world_names() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(
        pgvl_experiment::worlds()
            .into_iter()
            .map(|w| clap::builder::PossibleValue::new(w.name).help(w.about)),
    )
}

/// A flag's value among a library type's `choices` (`T::ALL`), by their `name`, each listed
/// with its `about` line in `--help`: the library's enum, not a copy of it.
pub(crate) fn choice<T: Copy + Send + Sync + 'static>(
    choices: &'static [T],
    name: fn(T) -> &'static str,
    about: fn(T) -> &'static str,
) -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(
        choices.iter().map(move |&c| clap::builder::PossibleValue::new(name(c)).help(about(c))),
    )
    // The parser above admits only the names of `choices`.
    .map(move |s: String| choices.iter().copied().find(|&c| name(c) == s).unwrap_or(choices[0]))
}

/// `--scale`'s values: [`pgvl_experiment::reproduce::Scale`].
pub(crate) fn scales() -> impl clap::builder::TypedValueParser<Value = pgvl_experiment::reproduce::Scale> {
    use pgvl_experiment::reproduce::Scale;
    choice(&Scale::ALL, Scale::name, Scale::about)
}

/// `--sim`'s values: [`pgvl_world::SimKind`].
pub(crate) fn sims() -> impl clap::builder::TypedValueParser<Value = pgvl_world::SimKind> {
    use pgvl_world::SimKind;
    choice(&SimKind::ALL, SimKind::name, SimKind::about)
}

/// `bench train --model`'s values: [`pgvl_learn::BenchNet`].
pub(crate) fn bench_nets() -> impl clap::builder::TypedValueParser<Value = pgvl_learn::BenchNet> {
    use pgvl_learn::BenchNet;
    choice(&BenchNet::ALL, BenchNet::name, BenchNet::about)
}

#[derive(Args)]
pub(crate) struct GenerateArgs {
    /// Which world.
    #[arg(value_parser = world_names())]
    pub(crate) world: String,
    /// Output folder; must not exist or be empty, unless --force (see "Errors" in the docs for
    /// the paths that are always refused).
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) layers: ConfigArgs,
    /// The master seed (same as `--set seed=N`).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Reacher only: the simulator (same as `--set reacher.sim.kind=...`).
    #[arg(long, value_parser = sims())]
    pub(crate) sim: Option<pgvl_world::SimKind>,
    /// Replace an existing output folder (only one that a pgvl command wrote: it holds a
    /// config.json).
    #[arg(long)]
    pub(crate) force: bool,
    /// Print the resolved config as TOML and exit without generating.
    #[arg(long)]
    pub(crate) print_config: bool,
    /// Generate only shard I of N (0 <= I < N): a block of each split's episodes and images,
    /// with the seeds of an unsharded run; `pgvl merge` joins the N folders into the unsharded
    /// files. For job arrays: `--shard "$SLURM_ARRAY_TASK_ID/N"`, `--shard "$JOB_COMPLETION_INDEX/N"`.
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    pub(crate) shard: Option<pgvl_data::Shard>,
}

pub(crate) fn parse_shard(text: &str) -> Result<pgvl_data::Shard, String> {
    pgvl_data::Shard::parse(text)
}

#[derive(Args)]
pub(crate) struct MergeArgs {
    /// The shard folders of one sharded `pgvl generate` (every shard once, any order).
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub(crate) shards: Vec<PathBuf>,
    /// Output folder for the joined dataset; must not exist or be empty, unless --force.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Replace an existing output folder (only one that a pgvl command wrote).
    #[arg(long)]
    pub(crate) force: bool,
}

/// The training stages.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum StageName {
    /// π_mp(x, y) → u on the planner data (Eq. 1).
    Policy,
    /// g_enc / g_dec on the unlabelled images (Eq. 2).
    Autoencoder,
    /// π_img(x, I) on the demonstrations (Eq. 3, 4); needs --variant and --init of π_mp and the autoencoder.
    Visuomotor,
    /// Baseline: behavioural cloning from images.
    ImageBc,
    /// Baseline: I → y decoder feeding the frozen π_mp; needs --init of π_mp.
    EnvDecoder,
}

#[derive(Args)]
pub(crate) struct TrainArgs {
    /// Which stage.
    pub(crate) stage: StageName,
    /// A dataset folder from `pgvl generate` (or one .safetensors split).
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Output checkpoint folder; must not exist or be empty, unless --force.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Visuomotor variant: latent/y, e2e/y, finetune/y, latent/xy, e2e/xy, finetune/xy.
    #[arg(long)]
    pub(crate) variant: Option<String>,
    /// Checkpoint folders of earlier stages (π_mp, autoencoder), repeatable.
    #[arg(long, value_name = "DIR")]
    pub(crate) init: Vec<PathBuf>,
    #[command(flatten)]
    pub(crate) layers: ConfigArgs,
    /// Seed of the weights, the validation split and the batch order.
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Continue an interrupted run of the same --out.
    #[arg(long)]
    pub(crate) resume: bool,
    /// Print the stage's resolved config as TOML and exit without training.
    #[arg(long)]
    pub(crate) print_config: bool,
    /// Replace an existing output folder (only one that a pgvl command wrote: it holds a
    /// config.json).
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(Args)]
#[command(after_help = "Example:\n  pgvl generate grid-obstacles --out runs/go\n  \
    pgvl dagger --data runs/go --out runs/go-dagger --set dagger.rounds=3 --set dagger.episodes=1000")]
pub(crate) struct DaggerArgs {
    /// A dataset folder from `pgvl generate`: its plan split trains π_mp and gives the rollouts' starts, its test split scores every round, its config.json gives the planner.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Output folder (round-0 .. round-R checkpoints, dagger.json, report.md, config.json); must not exist or be empty, unless --force.
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) layers: ConfigArgs,
    /// Seed of π_mp's weights, validation split and batch order, and of DAgger's draws.
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Print the resolved config (`policy.*`, `dagger.rounds`, `dagger.beta`, `dagger.episodes`, `dagger.slack`, `dagger.seed`) as TOML and exit.
    #[arg(long)]
    pub(crate) print_config: bool,
    /// Replace an existing output folder (only one that a pgvl command wrote: it holds a config.json).
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(Args)]
pub(crate) struct ReproduceArgs {
    /// Which world.
    #[arg(value_parser = world_names())]
    pub(crate) world: String,
    /// The experiment folder; rerunning into it continues, skipping finished stages whose config is unchanged.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// `paper` (the paper's dataset sizes) or `quick` (the same pipeline, small, in minutes);
    /// default: the scale of a saved `config.json` given to --config, else `paper`.
    #[arg(long, value_parser = scales())]
    pub(crate) scale: Option<pgvl_experiment::reproduce::Scale>,
    /// Reacher only: the simulator (same as `--set data.reacher.sim.kind=...`).
    #[arg(long, value_parser = sims())]
    pub(crate) sim: Option<pgvl_world::SimKind>,
    /// Training stages run side by side (default: the number of threads): π_mp and the
    /// autoencoder, which the others wait for, on every thread, the others on one each. Results
    /// do not depend on it, nor on --threads.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) jobs: Option<u64>,
    /// Run the whole experiment for N seeds (run k adds k to every seed: data, initialisation,
    /// shuffling) into OUT/seed-K, and report each metric's mean and 95 % t-interval over seeds.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=100))]
    pub(crate) seeds: Option<u64>,
    /// The demonstration-count study: train Finetune/y, E2E/y, Latent/y, the environment decoder
    /// and image BC on the first N trajectories of the demonstration split for each count (π_mp and
    /// the autoencoder once per seed), and plot success and goal deviation against N with
    /// 95 % intervals over --seeds (default 1). E.g. `--demos 30,100,300,1000,3000,10000`.
    #[arg(long, value_name = "N,N,...", value_delimiter = ',', value_parser = clap::value_parser!(u64).range(2..))]
    pub(crate) demos: Vec<u64>,
    /// Print the resolved config (for this --scale) as TOML and exit without running.
    #[arg(long)]
    pub(crate) print_config: bool,
    #[command(flatten)]
    pub(crate) layers: ConfigArgs,
}

/// The sampling-based planners of `pgvl plan`.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum PlannerName {
    /// RRT-Connect with OMPL's semantics (no goal bias; motions checked at `motion_resolution`).
    RrtConnect,
}

#[derive(Args)]
pub(crate) struct PlanArgs {
    /// The problem file. The planar arm's: {"robot": {"link_lengths", "link_radius", "base",
    /// "joint_limits"}, "motion_resolution", "problems": [{"id", "obstacles": [[cx, cy, r], ..],
    /// "start", "goal"}]}. The Panda's: {"robot": "panda", "motion_resolution", "joint_limits",
    /// "problems": [{"id", "obstacles": [{"type": "cuboid" | "cylinder" | "sphere", ..}], "start",
    /// "goal"}]} (`pgvl problems --robot panda` writes one; the Panda is checked on its sphere
    /// model, and takes --shortcut, --seed, --time-limit and --range only).
    #[arg(long, value_name = "FILE.json")]
    pub(crate) problems: PathBuf,
    /// Where to write one result per line: {"id", "solved", "time_ms", "path", "path_length"}
    /// (and "error" for a problem that could not be attempted).
    #[arg(long, value_name = "FILE.jsonl")]
    pub(crate) out: PathBuf,
    /// Which planner.
    #[arg(long, value_enum, default_value = "rrt-connect")]
    pub(crate) planner: PlannerName,
    /// Shorten each path (random shortcuts, then redundant vertices dropped).
    #[arg(long)]
    pub(crate) shortcut: bool,
    /// The seed; problem `id` plans from its own stream, so results do not depend on the thread count.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Give up on a problem after this many seconds (at most 86400): all its runs, lattice
    /// searches and shortcutting stop then, and the shortest path found so far is kept.
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    pub(crate) time_limit: f64,
    /// The longest tree step in joint space (default: 0.2 × the joint box's diagonal, as OMPL;
    /// 1 rad for the Panda).
    #[arg(long)]
    pub(crate) range: Option<f64>,
    /// How motions are checked: `certified` (each tested state's clearance certifies its
    /// neighbours along the motion, so most states need no test; the fastest), `batched` (every
    /// state, several at a time, vectorised) or `scalar` (every state, one at a time). All three
    /// give every state the same answer, so the paths are the same; only the time differs.
    #[arg(long, value_enum, default_value = "certified")]
    pub(crate) checker: plan::CheckerName,
    /// Plan each problem this many times from independent seeds and keep the shortest path
    /// (with --shortcut, 4 runs average 1.06 × a reference optimum, 1 run 1.22 ×; some problems
    /// stay far above it, see --shortest). `time_ms` covers all runs; they stop at --time-limit.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) runs: Option<u64>,
    /// Near-shortest paths: --shortcut --runs 8 --lattice 0.3,0.2 --polish 500 (on the generated
    /// problems within 1.10 × a reference optimum on every one, worst 1.04-1.06; ~60 ms each).
    /// --runs, --lattice and --polish override its values.
    #[arg(long)]
    pub(crate) shortest: bool,
    /// Also search a joint-space lattice of about each of these spacings (radians, comma
    /// separated) and shortcut its path: candidates beside the runs' paths that find ways around
    /// obstacles random runs miss (implies --shortcut; without --shortest: 1 run unless --runs,
    /// no polish unless --polish).
    #[arg(long, value_name = "RADIANS", value_delimiter = ',', num_args = 1..)]
    pub(crate) lattice: Option<Vec<f64>>,
    /// Shortcut the shortest candidate once more, until this many attempts in a row gain nothing
    /// (implies --shortcut; without --shortest: 1 run unless --runs, no lattice unless
    /// --lattice). Stops at --time-limit.
    #[arg(long, value_name = "ATTEMPTS")]
    pub(crate) polish: Option<usize>,
    /// Replace an existing output file.
    #[arg(long)]
    pub(crate) force: bool,
}

/// The robots of `pgvl problems`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum RobotName {
    /// The 3-link planar arm among circles, problems whose straight-line motion collides
    /// (config keys of `pgvl_plan::arm::ProblemSetConfig`).
    Arm,
    /// The 7-DoF Panda in a scene family's scene, problems RRT-Connect connects (config keys
    /// `count`, `seed`, `families`).
    Panda,
}

#[derive(Args)]
pub(crate) struct ProblemsArgs {
    /// Where to write the problem set (JSON, `pgvl plan --problems` format).
    #[arg(long, value_name = "FILE.json")]
    pub(crate) out: PathBuf,
    /// Which robot.
    #[arg(long, value_enum, default_value = "arm")]
    pub(crate) robot: RobotName,
    /// Number of problems (the config key `count`).
    #[arg(long)]
    pub(crate) count: Option<usize>,
    /// The seed (the config key `seed`).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Replace an existing output file.
    #[arg(long)]
    pub(crate) force: bool,
    /// Print the resolved config as TOML and exit.
    #[arg(long)]
    pub(crate) print_config: bool,
    #[command(flatten)]
    pub(crate) layers: ConfigArgs,
}

#[derive(Args)]
pub(crate) struct EvalArgs {
    /// A checkpoint folder from `pgvl train` (π_mp, a visuomotor variant or a baseline).
    #[arg(long)]
    pub(crate) checkpoint: PathBuf,
    /// A test split (`test.safetensors`) or a dataset folder holding one, of the same world.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Where to write the results (JSON).
    #[arg(long, value_name = "results.json")]
    pub(crate) out: PathBuf,
    /// The fixed horizon H of the second rollout (default: the longest test trajectory + 10).
    #[arg(long)]
    pub(crate) horizon: Option<usize>,
    /// Replace an existing results file.
    #[arg(long)]
    pub(crate) force: bool,
}

/// The formats `export` writes.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum ExportFormat {
    /// A LeRobot v3.0 dataset (LeRobot 0.4 and later): parquet data and episodes, meta/info.json,
    /// meta/stats.json, meta/tasks.parquet; images embedded as PNG.
    Lerobot,
}

#[derive(Args)]
pub(crate) struct ExportArgs {
    /// The format.
    pub(crate) format: ExportFormat,
    /// A dataset folder made by `pgvl generate` (or one split's .safetensors file).
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Which split of the folder: `demo` (images, the default), `test` or `plan`.
    #[arg(long, default_value = "demo", value_parser = ["plan", "demo", "test"])]
    pub(crate) split: String,
    /// Output folder; must not exist or be empty, unless --force.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Frames per second of the exported episodes (`timestamp = frame_index / fps`).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub(crate) fps: u32,
    /// The task every episode performs, in words (default: "reach the goal in the WORLD world").
    #[arg(long)]
    pub(crate) task: Option<String>,
    /// Replace an existing output folder (only one that a pgvl command wrote).
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(Args)]
pub(crate) struct InspectArgs {
    /// A dataset file (`*.safetensors`).
    pub(crate) file: PathBuf,
    /// Also write a contact sheet: sampled frames with their trajectories drawn.
    #[arg(long, value_name = "OUT.png")]
    pub(crate) png: Option<PathBuf>,
    /// Tiles on the contact sheet.
    #[arg(long, default_value_t = 16)]
    pub(crate) tiles: usize,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub(crate) json: bool,
    /// Replace an existing --png file.
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(Subcommand)]
pub(crate) enum BenchCommand {
    /// Paper-scale dataset generation (all four splits written) and renderer throughput.
    Generate {
        /// Which world.
        #[arg(default_value = "grid", value_parser = world_names())]
        world: String,
        /// Timed repetitions; the table reports each and the median.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Folder for the temporary datasets (default: the system's temporary folder).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// Training samples per second and GFLOP/s of π_mp, the autoencoder and the visuomotor
    /// network (JSON lines; compare with bench/pytorch_train.py).
    Train {
        /// A dataset folder (default: a small grid and a small reacher dataset, generated in a
        /// temporary folder).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Warm-up steps per network.
        #[arg(long, default_value_t = 10)]
        warmup: usize,
        /// Timed steps per network.
        #[arg(long, default_value_t = 100)]
        steps: usize,
        /// Time only this network (repeat the flag for several; default: all three).
        #[arg(long = "model", value_parser = bench_nets())]
        models: Vec<pgvl_learn::BenchNet>,
        /// Time the thread counts (1 and 2 without --threads) in one training run per network,
        /// taking turns of this many steps, instead of one run after the other: the machine's
        /// drift then falls on both alike, so their ratio is steadier.
        #[arg(long, value_name = "STEPS", value_parser = clap::value_parser!(u64).range(1..))]
        alternate: Option<u64>,
    },
}
