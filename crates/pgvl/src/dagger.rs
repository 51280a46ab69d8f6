//! `pgvl dagger`: π_mp trained by DAgger with the planner as the expert
//! (`pgvl_experiment::dagger`), each round's checkpoint and scores in one folder.

use crate::stdout::{out, outln};

use anyhow::Context;
use pgvl_experiment::dagger::round_line;
use pgvl_experiment::{DaggerRound, DaggerRunConfig, summary_line};
use pgvl_learn::EpisodeSet;

use crate::output::{FolderKind, OutKind, OutPath};
use crate::train::TrainBar;
use crate::{BadInput, DaggerArgs, config};

/// Runs `pgvl dagger`.
pub(crate) fn run(args: DaggerArgs, quiet: bool) -> anyhow::Result<()> {
    let split = |name: &str| -> anyhow::Result<EpisodeSet> {
        let path = crate::train::split_path(&args.data, name)?;
        Ok(EpisodeSet::load(&path, false).map_err(|e| BadInput(format!("--data: {e}")))?)
    };
    if !args.data.is_dir() {
        return Err(BadInput(format!(
            "--data {}: expected a dataset folder made by `pgvl generate` (its plan and test splits and config.json)",
            args.data.display()
        ))
        .into());
    }
    let plan = split("plan")?;
    // The planner that labelled the data, and π_mp as `pgvl reproduce` trains it for this world.
    let source = pgvl_experiment::dataset_source(&args.data, &plan.world)
        .map_err(|e| BadInput(format!("--data: {e}")))?;
    let mut sets = args.layers.sets.clone();
    if let Some(seed) = args.seed {
        sets.extend(["policy.fit.seed", "dagger.seed"].iter().map(|k| format!("{k}={seed}")));
    }
    let base = DaggerRunConfig { policy: source.policy.clone(), dagger: Default::default() };
    let cfg: DaggerRunConfig = config::resolve_from(base, args.layers.config.as_deref(), &sets)?;
    if args.print_config {
        out!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    cfg.dagger.validate("dagger.").map_err(|e| BadInput(e.to_string()))?;
    cfg.policy.validate("policy.").map_err(|e| BadInput(e.to_string()))?;
    pgvl_experiment::dagger::check_episodes(&cfg.dagger, plan.episodes(), &plan)?;
    let test = split("test")?;

    let mut inputs = vec![("--data", args.data.as_path())];
    inputs.extend(args.layers.config.as_deref().map(|c| ("--config", c)));
    let claim = OutPath::claim("--out", &args.out, OutKind::Folder(FolderKind::Dagger), &inputs, args.force)?;
    let out = claim.path();
    let work = crate::output::partial_dir(out);
    if work.exists() {
        std::fs::remove_dir_all(&work).with_context(|| format!("removing {}", work.display()))?;
    }

    let bar = TrainBar::new(quiet);
    let mut print_round = |r: &DaggerRound| {
        bar_println(&bar, quiet, &round_line(r));
        for m in &r.methods {
            bar_println(&bar, quiet, &format!("  {}", summary_line(m)));
        }
    };
    let result =
        pgvl_experiment::dagger::run(&args.data, &plan, &test, &source, &cfg, &work, &bar, &mut print_round);
    drop(bar);
    let rounds = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&work);
            return Err(if e.is_bad_input() { BadInput(e.to_string()).into() } else { e.into() });
        }
    };
    crate::output::write_marker(&work, FolderKind::Dagger)?;
    crate::output::move_into_place(&work, out)
        .with_context(|| format!("moving the run to {}", out.display()))?;
    outln!(
        "dagger: {} rounds into {} (report.md, dagger.json, round-0 .. round-{})",
        rounds.len() - 1,
        out.display(),
        rounds.len() - 1
    );
    Ok(())
}

/// Prints `line` above the progress bar, or plainly where there is none.
fn bar_println(bar: &TrainBar, quiet: bool, line: &str) {
    if quiet || !bar.println(line) {
        outln!("{line}");
    }
}
