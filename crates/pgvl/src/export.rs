//! `pgvl export lerobot`: one split of a dataset as a LeRobot v3.0 dataset.

use crate::stdout::outln;
use anyhow::Context;
use pgvl_export::{Episodes, ExportConfig, write_lerobot};
use pgvl_learn::EpisodeSet;

use crate::output::{FolderKind, OutKind, OutPath, Staging, write_atomic};
use crate::{BadInput, ExportArgs, ExportFormat};

/// Runs `pgvl export`.
pub(crate) fn run(args: ExportArgs) -> anyhow::Result<()> {
    let ExportFormat::Lerobot = args.format;
    let path = if args.data.is_dir() {
        args.data.join(format!("{}.safetensors", args.split))
    } else {
        args.data.clone()
    };
    if !path.is_file() {
        return Err(BadInput(format!(
            "--data {}: no {} (expected a folder made by `pgvl generate` or a .safetensors file)",
            args.data.display(),
            path.display()
        ))
        .into());
    }
    // The reader checks the file against its world (columns, offsets, finite values).
    let set = EpisodeSet::load(&path, false).map_err(|e| BadInput(format!("--data: {e}")))?;
    let out = OutPath::claim(
        "--out",
        &args.out,
        OutKind::Folder(FolderKind::Lerobot),
        &[("--data", args.data.as_path())],
        args.force,
    )?;
    let staging = Staging::new(&out)?;
    let task = args.task.clone().unwrap_or_else(|| format!("reach the goal in the {} world", set.world));
    let cfg = ExportConfig { fps: args.fps, task: task.clone() };
    let images = set.image.as_deref().map(|px| (px, set.image_hw));
    let src = Episodes {
        world: &set.world,
        x: &set.x,
        u: &set.u,
        y: &set.y,
        dims: (set.dx, set.du, set.dy),
        images,
        offsets: &set.offsets,
    };
    let report = write_lerobot(&src, &cfg, staging.path())?;
    // The export's own settings, beside the LeRobot files (LeRobot reads only `meta/` and `data/`).
    let saved = serde_json::json!({
        "format": "lerobot",
        "codebase_version": pgvl_export::CODEBASE_VERSION,
        "data": path.display().to_string(),
        "split": if args.data.is_dir() {
            args.split.clone()
        } else {
            set.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
        },
        "world": set.world,
        "world_config": set.world_config,
        "fps": args.fps,
        "task": task,
    });
    let text = serde_json::to_string_pretty(&saved)? + "\n";
    write_atomic(&staging.path().join("config.json"), text.as_bytes()).context("writing config.json")?;
    staging.commit().with_context(|| format!("moving the outputs into {}", args.out.display()))?;
    outln!(
        "exported {} episodes, {} frames{} as LeRobot {} into {}",
        report.episodes,
        report.frames,
        if src.images.is_some() { " with images" } else { "" },
        pgvl_export::CODEBASE_VERSION,
        args.out.display()
    );
    Ok(())
}
