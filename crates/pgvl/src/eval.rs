//! `pgvl eval`: roll a trained policy out in the world from every test trajectory and score it
//! (`pgvl_experiment::evaluate`), guarding `--out`.

use crate::stdout::outln;
use pgvl_eval::RolloutConfig;
use pgvl_experiment::{evaluate, summary_line};
use pgvl_learn::{Checkpoint, EpisodeSet};

use crate::output::{OutKind, OutPath};
use crate::{BadInput, EvalArgs};

/// Runs `pgvl eval`.
pub(crate) fn run(args: EvalArgs) -> anyhow::Result<()> {
    let ckpt = Checkpoint::open(&args.checkpoint).map_err(|e| BadInput(format!("--checkpoint: {e}")))?;
    let path = if args.data.is_dir() { args.data.join("test.safetensors") } else { args.data.clone() };
    let test = EpisodeSet::load(&path, false).map_err(|e| BadInput(format!("--data: {e}")))?;
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| BadInput(format!("--out {}: {e}", args.out.display())))?;
    }
    let inputs = [("--checkpoint", args.checkpoint.as_path()), ("--data", args.data.as_path())];
    let out = OutPath::claim("--out", &args.out, OutKind::File, &inputs, args.force)?;
    let report = evaluate(
        &ckpt,
        &test,
        &RolloutConfig { horizon: args.horizon.unwrap_or(0), ..RolloutConfig::default() },
    )?;
    let text = serde_json::to_string_pretty(&report)? + "\n";
    crate::output::write_atomic(out.path(), text.as_bytes())
        .map_err(|e| BadInput(format!("--out {}: {e}", args.out.display())))?;
    for m in &report.methods {
        outln!("{}", summary_line(m));
    }
    Ok(())
}
