//! The figures of `pgvl reproduce`: goal-deviation box plots (Fig. 5), loss curves and the
//! GIFs of the best image policy's best and worst rollouts, as SVG and PNG.

use super::*;

/// `goal_deviation.svg` (box plots like the paper's Fig. 5, both rollout lengths) and
/// `loss_curves.svg` (every stage's training loss per epoch).
/// `continuous`: the reacher's deviations, in radians and spanning decades (a log-axis plot too);
/// otherwise grid cells.
pub(super) fn write_figures(dir: &Path, methods: &[String], continuous: bool) -> Result<()> {
    let unit = if continuous { "rad" } else { "cells" };
    for (kind, file, title) in [
        ("exact", "goal_deviation.svg", "Goal deviation per method, rollouts of the ground-truth length"),
        ("horizon", "goal_deviation_horizon.svg", "Goal deviation per method, rollouts of the fixed horizon"),
    ] {
        let mut series = Vec::new();
        for name in methods {
            let path = dir.join("eval").join(name).join("results.json");
            let text = pgvl_data::read_text(&path).map_err(ExperimentError::io("reading", &path))?;
            let r: serde_json::Value =
                serde_json::from_str(&text).map_err(ExperimentError::json(path.display().to_string()))?;
            let v: Vec<f64> = r["per_trajectory"]
                .as_array()
                .map(|a| a.iter().filter_map(|t| t[kind]["goal_deviation"].as_f64()).collect())
                .unwrap_or_default();
            series.push((name.clone(), v));
        }
        let label = format!("goal deviation ({unit})");
        write_figure(dir, file, &pgvl_eval::box_plot_svg(&series, title, &label))?;
        if continuous {
            let svg = pgvl_eval::box_plot_log_svg(&series, title, &label);
            write_figure(dir, &file.replace(".svg", "_log.svg"), &svg)?;
        }
    }
    let mut curves = Vec::new();
    for name in std::iter::once("autoencoder").chain(methods.iter().map(String::as_str)) {
        let text =
            std::fs::read_to_string(checkpoint_dir(dir, name).join("metrics.jsonl")).unwrap_or_default();
        let mut by_stage: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
        for line in text.lines() {
            let Ok(r) = serde_json::from_str::<pgvl_learn::EpochRecord>(line) else { continue };
            let label = match r.stage.split_once('/') {
                Some((_, phase)) => format!("{name} {phase}"),
                None => name.to_string(),
            };
            match by_stage.iter_mut().find(|(l, _)| *l == label) {
                Some((_, pts)) => pts.push((r.epoch as f64, r.train_loss)),
                None => by_stage.push((label, vec![(r.epoch as f64, r.train_loss)])),
            }
        }
        curves.extend(by_stage);
    }
    let svg = pgvl_eval::line_plot_svg(&curves, "Training loss per epoch", "epoch", "training loss", true);
    write_figure(dir, "loss_curves.svg", &svg)
}

/// Writes `file` (SVG) and the same figure as PNG beside it.
pub(super) fn write_figure(dir: &Path, file: &str, svg: &str) -> Result<()> {
    let path = dir.join(file);
    write_atomic(&path, svg.as_bytes()).map_err(ExperimentError::io("writing", &path))?;
    let png = pgvl_eval::svg_to_png(svg)
        .map_err(|message| ExperimentError::Render { file: file.to_string(), message })?;
    let path = dir.join(file.replace(".svg", ".png"));
    write_atomic(&path, &png).map_err(ExperimentError::io("writing", &path))?;
    Ok(())
}

/// GIFs of the best image policy's best and worst test rollouts; returns that policy's name.
pub(super) fn write_gifs(
    dir: &Path,
    summaries: &[MethodSummary],
    test: &EpisodeSet,
    eval: &RolloutConfig,
) -> Result<String> {
    let exact = |m: &&MethodSummary| m.rollout == RolloutKind::Exact && m.name != "pi_mp";
    let best = summaries
        .iter()
        .filter(exact)
        .max_by(|a, b| {
            // Success first; then accuracy (discrete actions) or the smaller goal deviation.
            let key = |m: &MethodSummary| {
                (m.success_rate, m.policy_accuracy_avg.unwrap_or(0.0), -m.goal_deviation_avg)
            };
            key(a).partial_cmp(&key(b)).unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(|m| m.name.clone())
        .ok_or_else(|| ExperimentError::Missing { what: "no image policy was evaluated".into() })?;
    let path = dir.join("eval").join(&best).join("results.json");
    let text = pgvl_data::read_text(&path).map_err(ExperimentError::io("reading", &path))?;
    let r: serde_json::Value =
        serde_json::from_str(&text).map_err(ExperimentError::json(path.display().to_string()))?;
    let per = r["per_trajectory"].as_array().cloned().unwrap_or_default();
    let dev = |i: usize| per[i]["exact"]["goal_deviation"].as_f64().unwrap_or(0.0);
    let len = |i: usize| per[i]["length"].as_u64().unwrap_or(0);
    let idx: Vec<usize> = (0..per.len()).collect();
    // Best: the longest of the most accurate trajectories; worst: the largest deviation.
    let b =
        idx.iter().copied().min_by(|&i, &j| dev(i).total_cmp(&dev(j)).then(len(j).cmp(&len(i)))).unwrap_or(0);
    let w = idx.iter().copied().max_by(|&i, &j| dev(i).total_cmp(&dev(j))).unwrap_or(0);
    let tests = crate::evaluate::test_trajectories(test);
    let horizon = r["horizon"].as_u64().unwrap_or(0) as usize;
    let world = crate::worlds::of_dataset(test)?;
    let policy = crate::evaluate::Trained::load(&Checkpoint::open(&checkpoint_dir(dir, &best))?)?;
    for (i, file) in [(b, "rollout_best.gif"), (w, "rollout_worst.gif")] {
        let t = &tests[i..=i];
        let rollout = pgvl_eval::rollout_all(&world, &policy, t, &|_| horizon, eval)?;
        let bytes = pgvl_eval::rollout_gif(&world, &t[0], &rollout[0], 8)?;
        let path = dir.join(file);
        write_atomic(&path, &bytes).map_err(ExperimentError::io("writing", &path))?;
    }
    Ok(best)
}
