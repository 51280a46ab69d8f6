//! `pgvl`: motion planner guided visuomotor policy learning, from the command line, as a library
//! so that a program that adds its own worlds runs the same command line:
//!
//! ```no_run
//! # #[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)] struct LineConfig;
//! fn main() -> std::process::ExitCode {
//!     // pgvl_experiment::register::<LineConfig>().expect("the line world");
//!     pgvl::main()
//! }
//! ```
//!
//! Exit codes: 0 on success, 2 on bad input (flag, key, value, file), 1 on a failure while
//! running. Errors are one line on stderr. A closed stdout stops the printing, not the command
//! (`stdout.rs`).

mod args;
mod bench;
mod dagger;
mod eval;
mod export;
mod generate;
mod inspect;
mod output;
mod plan;
mod progress;
mod reproduce;
mod stdout;
mod train;

use stdout::errln;

use pgvl_experiment::config;

use std::process::ExitCode;

use clap::Parser;

pub(crate) use args::*;

/// Whether an error was caused by the caller's input.
fn is_bad_input(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<BadInput>()
            || c.downcast_ref::<pgvl_data::DataError>().is_some_and(|d| d.is_bad_input())
            || c.is::<pgvl_world::WorldError>()
            || c.downcast_ref::<pgvl_learn::LearnError>().is_some_and(|d| d.is_bad_input())
            || c.downcast_ref::<pgvl_experiment::ExperimentError>().is_some_and(|d| d.is_bad_input())
            || c.downcast_ref::<pgvl_export::ExportError>().is_some_and(|d| d.is_bad_input())
            || c.is::<serde_json::Error>()
            || c.is::<pgvl_plan::PlanError>()
    })
}

/// Runs `pgvl worlds`.
fn worlds(json: bool) -> anyhow::Result<()> {
    for w in pgvl_experiment::worlds() {
        if json {
            let line = serde_json::json!({
                "name": w.name,
                "about": w.about,
                "env_id": w.env_id,
                "episode_steps": w.episode_steps,
                "continuous": w.continuous,
                "obstacles": w.obstacles,
                "sim_key": w.sim_key,
            });
            stdout::outln!("{line}");
        } else {
            stdout::outln!("{:<16} {}", w.name, w.about);
        }
    }
    Ok(())
}

/// The most worker threads `--threads` may ask for.
const MAX_THREADS: usize = 1024;

/// Runs the command line on the process's arguments, with every world the program registered
/// ([`pgvl_experiment::register`]) beside the built-in ones; returns the exit code.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help and --version
        Err(e) => {
            // One line, as for every other error: clap's message and hints without the usage block.
            let text = e.render().to_string();
            let lines: Vec<&str> = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:"))
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
                .collect();
            errln!("{} (see pgvl --help)", lines.join(" "));
            return ExitCode::from(2);
        }
    };
    let quiet = cli.quiet;
    if let Some(t) = cli.threads.filter(|&t| t == 0 || t > MAX_THREADS) {
        errln!("error: --threads {t}: expected between 1 and {MAX_THREADS}");
        return ExitCode::from(2);
    }
    // Subnormal floats slow training several-fold on x86: flush them on every compute thread.
    pgvl_learn::flush_denormals();
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(cli.threads.unwrap_or(0))
        .start_handler(|_| pgvl_learn::flush_denormals())
        .build_global();
    let threads = cli.threads;
    let result = match cli.command {
        Command::Generate(args) => generate::run(args, quiet),
        Command::Merge(args) => generate::merge(args),
        Command::Train(args) => train::run(args, quiet),
        Command::Inspect(args) => inspect::run(args),
        Command::Export(args) => export::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Plan(args) => {
            let PlannerName::RrtConnect = args.planner;
            plan::run(args, quiet)
        }
        Command::Problems(args) => plan::problems(args),
        Command::Reproduce(args) => reproduce::run(args, quiet),
        Command::Dagger(args) => dagger::run(args, quiet),
        Command::Worlds { json } => worlds(json),
        Command::Bench { what: BenchCommand::Train { data, warmup, steps, models, alternate } } => {
            let nets = models;
            let alternate = alternate.map(|b| usize::try_from(b).unwrap_or(usize::MAX));
            bench::train(data, threads, alternate, warmup, steps, &nets)
        }
        Command::Bench { what: BenchCommand::Generate { world, repeats, dir } } => {
            bench::generate(world, repeats, dir, quiet)
        }
    };
    // Whatever could not be printed, the files the command wrote are complete by now.
    let stdout_error = stdout::finish();
    match result {
        Ok(()) => match stdout_error {
            None => ExitCode::SUCCESS,
            Some(e) => {
                errln!(
                    "error: cannot write to stdout ({e}); every file the command wrote is complete, only its printed text is lost"
                );
                ExitCode::FAILURE
            }
        },
        Err(e) => {
            errln!("error: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::from(if is_bad_input(&e) { 2 } else { 1 })
        }
    }
}
