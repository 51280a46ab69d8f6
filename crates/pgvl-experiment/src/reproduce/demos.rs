//! The demonstration-count study, `pgvl reproduce <world> --demos 30,100,... [--seeds N]`: how
//! the image policies' rollouts improve with the number of demonstration trajectories.
//!
//! Per seed (seed `k` moves every seed of the config by `k`, as `--seeds`), into `DIR/seed-K`:
//! the datasets are generated once, π_mp and the autoencoder (which read no demonstrations) are
//! trained once, and then Finetune/y, E2E/y, Latent/y, the environment decoder and image BC are
//! trained on the first `n` trajectories of the demonstration split for every count `n` (nested
//! subsets), into `DIR/seed-K/demos-N`, and evaluated on the same test trajectories. Each count
//! trains for as many optimiser steps as the configured epochs give on the whole split (epochs
//! scaled by split / `n`), but for at most [`MAX_EPOCH_FACTOR`] times the configured epochs.
//! (`patience`, which counts epochs, is not scaled.) The study sets `visuomotor.demo_episodes` and
//! `baseline.demo_episodes` itself and refuses a config that sets them.
//! Every metric is reported per method and count as the mean over seeds with a 95 % Student-t
//! interval (as `--seeds`); π_mp on the true `y` is the reference line. `DIR/results.json`,
//! `DIR/results.csv`, `DIR/report.md` and the figures `DIR/demos_*.{svg,png}` hold the summary.

use super::figures::write_figure;
use super::*;

/// The methods of the study, by checkpoint name (besides π_mp, the reference).
pub const STUDY_METHODS: [&str; 5] = ["finetune_y", "e2e_y", "latent_y", "env_decoder", "image_bc"];

/// A count below the demonstration split's size trains for at most this many times the
/// configured epochs.
pub const MAX_EPOCH_FACTOR: usize = 10;

/// How many counts `--demos` may list.
pub const MAX_COUNTS: usize = 32;

/// The epochs of a count: `epochs` on `split` trajectories, scaled to the same number of
/// optimiser steps on `n` of them (`⌈epochs · split / n⌉`), at most `MAX_EPOCH_FACTOR · epochs`.
pub fn study_epochs(epochs: usize, split: usize, n: usize) -> usize {
    if n == 0 || n >= split {
        return epochs;
    }
    epochs.saturating_mul(split).div_ceil(n).min(epochs.saturating_mul(MAX_EPOCH_FACTOR))
}

/// One metric of one method at one count, over the seeds.
#[derive(Debug, Clone, Serialize)]
pub struct DemoPoint {
    /// The method (`finetune_y`, ..., `pi_mp`).
    pub name: String,
    /// The demonstration trajectories it trained on (`None` for π_mp, which reads none).
    pub demos: Option<usize>,
    /// The rollout kind.
    pub rollout: RolloutKind,
    /// The metric (`success_pct`, `goal_deviation_avg`, `collision_pct`, ...).
    pub metric: &'static str,
    /// Each seed's value, in seed order.
    pub values: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// The 95 % t-interval's lower end (the mean for one seed).
    pub low: f64,
    /// The upper end.
    pub high: f64,
}

/// One method's summary at one count.
#[derive(Debug, Clone, Serialize)]
pub struct DemoSummary {
    /// The demonstration trajectories (`None` for π_mp).
    pub demos: Option<usize>,
    /// Its rollouts' summary.
    pub summary: MethodSummary,
}

/// One seed's run of the study (`DIR/seed-K`).
#[derive(Debug, Clone, Serialize)]
pub struct DemoRun {
    /// Every method at every count.
    pub summaries: Vec<DemoSummary>,
    /// Each stage's time, and whether it was reused from an earlier run.
    pub stages: Vec<StageTime>,
}

/// `DIR/results.json` of the study.
#[derive(Debug, Clone, Serialize)]
pub struct DemoResults {
    /// The world.
    pub world: &'static str,
    /// The size preset.
    pub scale: Scale,
    /// The number of seeds.
    pub seeds: usize,
    /// The demonstration counts, ascending.
    pub counts: Vec<usize>,
    /// The demonstration split's size (the configured epochs' reference).
    pub split: usize,
    /// How the epochs of a count are chosen.
    pub schedule: String,
    /// How the intervals were computed.
    pub interval: &'static str,
    /// Every method, count, rollout kind and metric.
    pub points: Vec<DemoPoint>,
    /// Each seed's own results.
    pub runs: Vec<DemoRun>,
}

/// The counts, ascending and without repeats, checked against the demonstration split's size.
pub fn check_counts(counts: &[usize], split: usize) -> Result<Vec<usize>> {
    let mut c = counts.to_vec();
    c.sort_unstable();
    c.dedup();
    let bad = |what: String| Err(ExperimentError::input(format!("--demos: {what}")));
    if c.is_empty() {
        return bad("expected at least one count (e.g. --demos 30,100,300)".into());
    }
    if c.len() > MAX_COUNTS {
        return bad(format!("{} counts; expected at most {MAX_COUNTS}", c.len()));
    }
    if c[0] < 2 {
        return bad(format!("{}: expected counts of at least 2 trajectories", c[0]));
    }
    let last = c[c.len() - 1];
    if last > split {
        return bad(format!(
            "{last}: the demonstration split has {split} trajectories (data.splits.demo.episodes); \
             expected counts up to {split}, or a larger split"
        ));
    }
    Ok(c)
}

/// Checks a study before it runs: the counts (as [`check_counts`], against the config's
/// demonstration split) and that the config leaves the stages' `demo_episodes` to the study.
/// Returns the counts, ascending.
pub fn check_demos<D: WorldEntry>(cfg: &ReproduceConfig<D>, counts: &[usize]) -> Result<Vec<usize>> {
    let counts = check_counts(counts, cfg.data.dataset().splits.demo.episodes)?;
    for (key, n) in [
        ("visuomotor.demo_episodes", cfg.visuomotor.demo_episodes),
        ("baseline.demo_episodes", cfg.baseline.demo_episodes),
    ] {
        if n != 0 {
            return Err(ExperimentError::input(format!(
                "config key `{key}` = {n}: --demos sets the demonstration count of every stage; leave it 0"
            )));
        }
    }
    Ok(counts)
}

/// Runs the study of `cfg` (checked with [`ReproduceConfig::validate`]) at `counts` for `seeds`
/// seeds into `dir`, at most `jobs` training stages at once; finished stages are reused as by
/// [`run`].
pub fn run_demos<D: WorldEntry>(
    cfg: &ReproduceConfig<D>,
    scale: Scale,
    dir: &Path,
    counts: &[usize],
    seeds: usize,
    jobs: Option<usize>,
    observer: &dyn Observer,
) -> Result<DemoResults> {
    if seeds == 0 || seeds > MAX_SEEDS {
        return Err(ExperimentError::input(format!("--seeds {seeds}: expected between 1 and {MAX_SEEDS}")));
    }
    let split = cfg.data.dataset().splits.demo.episodes;
    let counts = check_demos(cfg, counts)?;
    check_mode(dir, Mode::Demos)?;
    let configs: Vec<_> = (0..seeds as u64).map(|k| seeded(cfg, k)).collect::<Result<_>>()?;
    std::fs::create_dir_all(dir)
        .map_err(|e| ExperimentError::input(format!("--out {}: cannot create ({e})", dir.display())))?;
    write_json(
        &dir.join("config.json"),
        &serde_json::json!({ "scale": scale, "seeds": seeds, "demos": counts, "config": cfg }),
    )?;
    let mut runs = Vec::new();
    for (k, c) in configs.iter().enumerate() {
        observer.log(&format!("seed {k} of {seeds}"));
        runs.push(run_seed(c, &dir.join(format!("seed-{k}")), &counts, jobs, observer)?);
    }
    let points = summarise(&runs);
    let results = DemoResults {
        world: D::NAME,
        scale,
        seeds,
        counts,
        split,
        schedule: format!(
            "the first n trajectories of each seed's demonstration split (nested subsets); a count n \
             trains for ⌈epochs · {split} / n⌉ epochs (the configured epochs' optimiser steps on the \
             whole split), at most {MAX_EPOCH_FACTOR} · epochs"
        ),
        interval: "95 % Student-t interval over seeds: mean ± t(0.975, N-1) · sd / √N (sd with N-1)",
        points,
        runs,
    };
    write_json(&dir.join("results.json"), &results)?;
    let path = dir.join("results.csv");
    write_atomic(&path, demos_csv(&results.points).as_bytes())
        .map_err(ExperimentError::io("writing", &path))?;
    let figures = write_demo_figures::<D>(dir, &results)?;
    let path = dir.join("report.md");
    write_atomic(&path, demos_report::<D>(&results, &figures).as_bytes())
        .map_err(ExperimentError::io("writing", &path))?;
    Ok(results)
}

/// One seed of the study into `dir`.
fn run_seed<D: WorldEntry>(
    cfg: &ReproduceConfig<D>,
    dir: &Path,
    counts: &[usize],
    jobs: Option<usize>,
    observer: &dyn Observer,
) -> Result<DemoRun> {
    std::fs::create_dir_all(dir).map_err(ExperimentError::io("creating", dir))?;
    write_json(&dir.join("config.json"), &serde_json::json!({ "demos": counts, "config": cfg }))?;
    let jobs = jobs.unwrap_or_else(rayon::current_num_threads).max(1);
    let mut p = Pipeline { observer, jobs, threads: rayon::current_num_threads(), stages: Vec::new() };
    let data_dir = dir.join("data");
    let data_fp = p.generate(&cfg.data, &data_dir)?;
    let load =
        |split: &str, images: bool| EpisodeSet::load(&data_dir.join(format!("{split}.safetensors")), images);
    let demo = load("demo", true)?;
    let split = demo.episodes();
    if let Some(&n) = counts.iter().find(|&&n| n > split) {
        return Err(ExperimentError::input(format!(
            "--demos {n}: {} holds {split} demonstration trajectories",
            data_dir.join("demo.safetensors").display()
        )));
    }
    // Each count's configs: the count, and the epochs scaled to the whole split's steps.
    let per: Vec<(usize, VisuomotorTrainConfig, BaselineTrainConfig)> = counts
        .iter()
        .map(|&n| {
            let mut vis = cfg.visuomotor.clone();
            vis.demo_episodes = n;
            vis.latent.epochs = study_epochs(vis.latent.epochs, split, n);
            vis.e2e.epochs = study_epochs(vis.e2e.epochs, split, n);
            let mut base = cfg.baseline.clone();
            base.demo_episodes = n;
            base.fit.epochs = study_epochs(base.fit.epochs, split, n);
            (n, vis, base)
        })
        .collect();
    let (mut graph, up) = upstream_jobs(cfg, dir, &data_dir, &data_fp);
    // (count, name, checkpoint, eval folder, fingerprint) of every method to evaluate.
    let mut methods = vec![(
        None,
        "pi_mp".to_string(),
        checkpoint_dir(dir, "pi_mp"),
        dir.join("eval").join("pi_mp"),
        up.policy.clone(),
    )];
    for (n, vis, base) in &per {
        let sub = dir.join(format!("demos-{n}"));
        for (name, variant) in demo_methods().into_iter().filter(|(m, _)| STUDY_METHODS.contains(&m.as_str()))
        {
            let on = OnDemos { demo: &demo, vis, base };
            let mut job = method_job(&name, variant, on, dir, &up, checkpoint_dir(&sub, &name));
            job.name = format!("train {name} on {n} demonstrations");
            methods.push((
                Some(*n),
                name.clone(),
                job.out.clone(),
                sub.join("eval").join(&name),
                job.fp.clone(),
            ));
            graph.push(job);
        }
    }
    p.run_graph(graph)?;
    let test = load("test", false)?;
    let mut summaries = Vec::new();
    for (n, name, ck, out, fp) in &methods {
        let label = match n {
            Some(n) => format!("eval {name} on {n} demonstrations"),
            None => format!("eval {name}"),
        };
        for summary in p.evaluate(&label, ck, out, fp, &test, &cfg.eval)? {
            summaries.push(DemoSummary { demos: *n, summary });
        }
    }
    Ok(DemoRun { summaries, stages: p.stages })
}

/// The metrics of the study, by their keys in [`results::metric`](super::results::metric).
const METRICS: [&str; 6] = [
    "success_pct",
    "clean_success_pct",
    "goal_deviation_avg",
    "collision_pct",
    "accuracy_pct",
    "policy_error_avg",
];

/// Every method, count, rollout kind and metric over the runs, in the first run's order.
fn summarise(runs: &[DemoRun]) -> Vec<DemoPoint> {
    let mut points = Vec::new();
    let Some(first) = runs.first() else { return points };
    for s0 in &first.summaries {
        for metric in METRICS {
            let values: Vec<f64> = runs
                .iter()
                .filter_map(|r| {
                    r.summaries.iter().find(|s| {
                        s.demos == s0.demos
                            && s.summary.name == s0.summary.name
                            && s.summary.rollout == s0.summary.rollout
                    })
                })
                .filter_map(|s| super::results::metric(&s.summary, metric))
                .collect();
            if values.len() != runs.len() {
                continue;
            }
            let (mean, low, high) = t_interval(&values);
            points.push(DemoPoint {
                name: s0.summary.name.clone(),
                demos: s0.demos,
                rollout: s0.summary.rollout,
                metric,
                values,
                mean,
                low,
                high,
            });
        }
    }
    points
}

fn demos_csv(points: &[DemoPoint]) -> String {
    let mut s = String::from("name,demos,rollout,metric,seeds,mean,ci95_low,ci95_high,values\n");
    for p in points {
        let values: Vec<String> = p.values.iter().map(f64::to_string).collect();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            p.name,
            p.demos.map(|n| n.to_string()).unwrap_or_default(),
            p.rollout.name(),
            p.metric,
            p.values.len(),
            p.mean,
            p.low,
            p.high,
            values.join(" ")
        );
    }
    s
}

/// The plotted metrics: file stem, metric, axis label. Collisions only where there are obstacles.
fn plotted<D: WorldEntry>() -> Vec<(&'static str, &'static str, String)> {
    let unit = if D::CONTINUOUS { "rad" } else { "cells" };
    let mut v = vec![
        ("demos_success", "success_pct", "success rate (%)".to_string()),
        ("demos_goal_deviation", "goal_deviation_avg", format!("average goal deviation ({unit})")),
    ];
    if D::OBSTACLES {
        v.push(("demos_collision", "collision_pct", "collision rate (%)".to_string()));
    }
    v
}

/// The study's figures (rollouts of the ground-truth length), as SVG and PNG; returns the SVG
/// files' names.
fn write_demo_figures<D: WorldEntry>(dir: &Path, r: &DemoResults) -> Result<Vec<String>> {
    let mut files = Vec::new();
    for (stem, metric, label) in plotted::<D>() {
        let at = |p: &&DemoPoint| p.metric == metric && p.rollout == RolloutKind::Exact;
        let series: Vec<pgvl_eval::BandSeries> = STUDY_METHODS
            .iter()
            .map(|&name| {
                // Bands are clipped to the metric's range (0-100 %, deviations ≥ 0); the tables
                // keep the intervals as computed.
                let clip = |v: f64| if metric.ends_with("_pct") { v.clamp(0.0, 100.0) } else { v.max(0.0) };
                let pts = r
                    .points
                    .iter()
                    .filter(at)
                    .filter(|p| p.name == name)
                    .filter_map(|p| p.demos.map(|n| (n as f64, p.mean, clip(p.low), clip(p.high))));
                (name.to_string(), pts.collect())
            })
            .collect();
        let reference: Vec<(String, f64)> = r
            .points
            .iter()
            .filter(at)
            .filter(|p| p.demos.is_none())
            .map(|p| (format!("{} (true y)", p.name), p.mean))
            .collect();
        let title = format!(
            "{}: {label}, mean and 95 % t-interval over {} seed{}",
            D::NAME,
            r.seeds,
            if r.seeds == 1 { "" } else { "s" }
        );
        let svg = pgvl_eval::band_plot_svg(&series, &reference, &title, "demonstration trajectories", &label);
        let file = format!("{stem}.svg");
        write_figure(dir, &file, &svg)?;
        files.push(file);
    }
    Ok(files)
}

fn demos_report<D: WorldEntry>(r: &DemoResults, figures: &[String]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# pgvl reproduce {} --demos ({:?} scale, {} seed{})\n",
        D::NAME,
        r.scale,
        r.seeds,
        if r.seeds == 1 { "" } else { "s" }
    );
    let _ = writeln!(
        s,
        "Demonstration counts {:?} of a {}-trajectory split: {}. Each cell: mean over seeds \
         [{}]. π_mp (on the true y, trained once per seed on the planner data) reads no \
         demonstrations. Each seed's runs are in `seed-K/demos-N`.\n",
        r.counts, r.split, r.schedule, r.interval
    );
    for f in figures {
        let _ = writeln!(s, "![{f}]({})\n", f.replace(".svg", ".png"));
    }
    let mut metrics: Vec<&str> = plotted::<D>().iter().map(|p| p.1).collect();
    if !D::CONTINUOUS {
        metrics.push("accuracy_pct");
    }
    for kind in [RolloutKind::Exact, RolloutKind::Horizon] {
        for metric in &metrics {
            let _ = writeln!(s, "## {metric}, {} rollouts\n", kind.name());
            let _ = write!(s, "| method |");
            for n in &r.counts {
                let _ = write!(s, " {n} |");
            }
            let _ = writeln!(s, "\n|---|{}", "---|".repeat(r.counts.len()));
            let at = |name: &str, n: Option<usize>| {
                r.points
                    .iter()
                    .find(|p| p.name == name && p.demos == n && p.metric == *metric && p.rollout == kind)
            };
            let cell = |p: &DemoPoint| format!("{:.2} [{:.2}, {:.2}]", p.mean, p.low, p.high);
            for name in STUDY_METHODS {
                let _ = write!(s, "| {name} |");
                for &n in &r.counts {
                    let _ = write!(s, " {} |", at(name, Some(n)).map(cell).unwrap_or_else(|| "-".into()));
                }
                let _ = writeln!(s);
            }
            if let Some(p) = at("pi_mp", None) {
                let _ = writeln!(
                    s,
                    "| pi_mp (true y, every count) |{}",
                    format!(" {} |", cell(p)).repeat(r.counts.len())
                );
            }
            let _ = writeln!(s);
        }
    }
    let _ = writeln!(s, "## PGVL against BC from images (success, exact rollouts)\n");
    let _ = writeln!(
        s,
        "The best PGVL variant by mean success (Finetune/y, E2E/y or Latent/y) against image BC at each \
         count: `beats` or `loses` where the two intervals do not overlap, `overlaps` where they do{}.\n",
        if r.seeds == 1 { " (one seed: the means alone, no interval)" } else { "" }
    );
    let _ = writeln!(s, "| demonstrations | best PGVL | its success | image BC | verdict |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for &n in &r.counts {
        let at = |name: &str| {
            r.points.iter().find(|p| {
                p.name == name
                    && p.demos == Some(n)
                    && p.metric == "success_pct"
                    && p.rollout == RolloutKind::Exact
            })
        };
        let best = ["finetune_y", "e2e_y", "latent_y"]
            .iter()
            .filter_map(|&m| at(m))
            .max_by(|a, b| a.mean.total_cmp(&b.mean));
        if let (Some(b), Some(bc)) = (best, at("image_bc")) {
            let verdict = if b.low > bc.high {
                "beats"
            } else if b.high < bc.low {
                "loses"
            } else {
                "overlaps"
            };
            let _ = writeln!(
                s,
                "| {n} | {} | {:.2} [{:.2}, {:.2}] | {:.2} [{:.2}, {:.2}] | {verdict} |",
                b.name, b.mean, b.low, b.high, bc.mean, bc.low, bc.high
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_train_for_the_whole_splits_steps_up_to_the_cap() {
        assert_eq!(study_epochs(20, 10_000, 10_000), 20);
        assert_eq!(study_epochs(20, 10_000, 3_000), 67, "⌈20 · 10000 / 3000⌉");
        assert_eq!(study_epochs(20, 10_000, 1_000), 200);
        assert_eq!(study_epochs(20, 10_000, 30), 200, "capped at 10 × 20");
        assert_eq!(study_epochs(30, 900, 300), 90);
    }

    #[test]
    fn counts_are_sorted_and_checked_against_the_split() {
        assert_eq!(check_counts(&[300, 30, 100, 30], 1000).unwrap(), vec![30, 100, 300]);
        let err = |c: &[usize]| check_counts(c, 1000).unwrap_err().to_string();
        assert!(err(&[30, 2000]).contains("data.splits.demo.episodes"), "{}", err(&[30, 2000]));
        assert!(err(&[1]).contains("at least 2"));
        assert!(err(&[]).contains("at least one"));
        assert!(err(&(2..40).collect::<Vec<_>>()).contains("at most 32"));
    }
}
