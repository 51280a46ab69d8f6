//! The whole experiment over several seeds: run `k` (of `N`) adds `k` to every seed of the config
//! (the datasets', and each training stage's initialisation and shuffling), so run 0 is the
//! single-seed experiment. Each run has its own folder (`DIR/seed-K`) and stage cache; nothing
//! is shared between runs. Each metric is reported as the mean over runs with a 95 % Student-t
//! interval over runs (`mean ± t(0.975, N-1) · sd / √N`), beside the paper's figure and whether
//! it lies inside, above or below the interval.

use super::paper;
use super::*;
use crate::settings::PaperTable;

/// How many seeds `--seeds` may ask for.
pub const MAX_SEEDS: usize = 100;

/// One metric of one method and rollout kind, over the seeds.
#[derive(Debug, Clone, Serialize)]
pub struct SeedRow {
    /// The method (`pi_mp`, `finetune_y`, ...).
    pub name: String,
    /// The rollout kind.
    pub rollout: RolloutKind,
    /// The metric (`success_pct`, `accuracy_pct`, `goal_deviation_avg`, ...).
    pub metric: &'static str,
    /// Each seed's value, in seed order.
    pub values: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// The 95 % t-interval's ends (the mean itself for one seed).
    pub low: f64,
    /// The upper end.
    pub high: f64,
    /// The paper's figure for this method and metric, where it reports one.
    pub paper: Option<f64>,
    /// `inside`, `above` or `below` the interval, or `-` without a paper figure.
    pub paper_vs_interval: &'static str,
}

/// A method's row of the paper's table against the means over seeds: met only when every figure
/// of the row is met on the mean (each at the precision the paper prints it).
#[derive(Debug, Clone, Serialize)]
pub struct SeedVerdict {
    /// The method.
    pub name: String,
    /// The rollout kind.
    pub rollout: RolloutKind,
    /// Whether the mean meets every figure of the paper's row.
    pub meets: bool,
    /// The figures the mean falls short of, each with where the paper's figure lies against the
    /// interval (`inside` is short, not met).
    pub short: Vec<String>,
}

/// `DIR/results.json` of a multi-seed run.
#[derive(Debug, Clone, Serialize)]
pub struct SeedResults {
    /// The world.
    pub world: &'static str,
    /// The size preset.
    pub scale: Scale,
    /// The number of seeds.
    pub seeds: usize,
    /// How the intervals were computed.
    pub interval: &'static str,
    /// Every method, rollout kind and metric.
    pub rows: Vec<SeedRow>,
    /// Each method the paper reports, per rollout kind, against its row on the means.
    pub paper: Vec<SeedVerdict>,
    /// Each seed's own results (its `seed-K/results.json`).
    pub runs: Vec<Results>,
}

/// The config of run `k`: every seed moved by `k`.
pub fn seeded<D: WorldEntry>(cfg: &ReproduceConfig<D>, k: u64) -> Result<ReproduceConfig<D>> {
    let mut c = cfg.clone();
    let shift = |s: &mut u64, key: &str| -> Result<()> {
        *s = s.checked_add(k).filter(|&v| v < 1 << 63).ok_or_else(|| {
            ExperimentError::input(format!(
                "config key `{key}` = {s}: too large for --seeds (seed + {k} >= 2^63)"
            ))
        })?;
        Ok(())
    };
    shift(c.data.seed_mut(), "data.seed")?;
    shift(&mut c.policy.fit.seed, "policy.fit.seed")?;
    shift(&mut c.autoencoder.fit.seed, "autoencoder.fit.seed")?;
    shift(&mut c.visuomotor.latent.seed, "visuomotor.latent.seed")?;
    shift(&mut c.visuomotor.e2e.seed, "visuomotor.e2e.seed")?;
    shift(&mut c.baseline.fit.seed, "baseline.fit.seed")?;
    Ok(c)
}

/// Runs the experiment `cfg` for `seeds` seeds into `DIR/seed-0` .. `DIR/seed-(N-1)` (each as
/// [`run`]), then writes the summary: `DIR/results.json`, `DIR/results.csv`, `DIR/report.md`.
pub fn run_seeds<D: WorldEntry>(
    cfg: &ReproduceConfig<D>,
    scale: Scale,
    dir: &Path,
    seeds: usize,
    jobs: Option<usize>,
    observer: &dyn Observer,
) -> Result<SeedResults> {
    if seeds == 0 || seeds > MAX_SEEDS {
        return Err(ExperimentError::input(format!("--seeds {seeds}: expected between 1 and {MAX_SEEDS}")));
    }
    let configs: Vec<_> = (0..seeds as u64).map(|k| seeded(cfg, k)).collect::<Result<_>>()?;
    check_mode(dir, Mode::Seeds)?;
    std::fs::create_dir_all(dir)
        .map_err(|e| ExperimentError::input(format!("--out {}: cannot create ({e})", dir.display())))?;
    write_json(
        &dir.join("config.json"),
        &serde_json::json!({ "scale": scale, "seeds": seeds, "config": cfg }),
    )?;
    let mut runs = Vec::new();
    for (k, c) in configs.iter().enumerate() {
        observer.log(&format!("seed {k} of {seeds}"));
        runs.push(run(c, scale, &dir.join(format!("seed-{k}")), jobs, observer)?);
    }
    let rows = summarise_seeds::<D>(&runs);
    let paper = verdicts::<D>(&rows);
    let results = SeedResults {
        world: D::NAME,
        scale,
        seeds,
        interval: "95 % Student-t interval over seeds: mean ± t(0.975, N-1) · sd / √N (sd with N-1)",
        rows,
        paper,
        runs,
    };
    write_json(&dir.join("results.json"), &results)?;
    let path = dir.join("results.csv");
    write_atomic(&path, seeds_csv(&results.rows).as_bytes())
        .map_err(ExperimentError::io("writing", &path))?;
    let path = dir.join("report.md");
    write_atomic(&path, seeds_report::<D>(&results).as_bytes())
        .map_err(ExperimentError::io("writing", &path))?;
    Ok(results)
}

/// t(0.975, df) for df = 1..=30; beyond, the normal quantile is within 2 %.
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
    2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
];

/// Mean and 95 % t-interval of `v` (the mean alone for one value).
pub fn t_interval(v: &[f64]) -> (f64, f64, f64) {
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, mean, mean);
    }
    let sd = (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64).sqrt();
    let t = T975.get(n - 2).copied().unwrap_or(1.96);
    let half = t * sd / (n as f64).sqrt();
    (mean, mean - half, mean + half)
}

/// The paper's figure for `name`'s `metric` in the world's table ([`WorldEntry::PAPER`]: Table II
/// on the grid, Table III on the reacher, none among obstacles).
fn paper_figure<D: WorldEntry>(name: &str, metric: &str) -> Option<f64> {
    paper::figure(D::PAPER?, name, metric)
}

/// The metrics summarised over seeds, in the order of the tables.
pub(super) const SEED_METRICS: [&str; 13] = [
    "success_pct",
    "clean_success_pct",
    "accuracy_pct",
    "accuracy_worst_pct",
    "goal_deviation_avg",
    "goal_deviation_worst",
    "trajectory_error_avg",
    "policy_error_avg",
    "collision_pct",
    "hand_error_avg_cm",
    "hand_error_worst_cm",
    "path_ratio",
    "steps_to_goal",
];

/// Every method, rollout kind and metric over the runs (methods in the first run's order).
fn summarise_seeds<D: WorldEntry>(runs: &[Results]) -> Vec<SeedRow> {
    let mut rows = Vec::new();
    let Some(first) = runs.first() else { return rows };
    for m0 in &first.methods {
        for metric in SEED_METRICS {
            if metric == "collision_pct" && !D::OBSTACLES {
                continue;
            }
            let values: Vec<f64> = runs
                .iter()
                .filter_map(|r| r.methods.iter().find(|m| m.name == m0.name && m.rollout == m0.rollout))
                .filter_map(|m| super::results::metric(m, metric))
                .collect();
            if values.len() != runs.len() {
                continue;
            }
            let (mean, low, high) = t_interval(&values);
            let paper = paper_figure::<D>(&m0.name, metric);
            let paper_vs_interval = match paper {
                None => "-",
                Some(p) if p < low => "below",
                Some(p) if p > high => "above",
                Some(_) => "inside",
            };
            rows.push(SeedRow {
                name: m0.name.clone(),
                rollout: m0.rollout,
                metric,
                values,
                mean,
                low,
                high,
                paper,
                paper_vs_interval,
            });
        }
    }
    rows
}

fn seeds_csv(rows: &[SeedRow]) -> String {
    let mut s =
        String::from("name,rollout,metric,seeds,mean,ci95_low,ci95_high,paper,paper_vs_interval,values\n");
    for r in rows {
        let values: Vec<String> = r.values.iter().map(f64::to_string).collect();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{}",
            r.name,
            r.rollout.name(),
            r.metric,
            r.values.len(),
            r.mean,
            r.low,
            r.high,
            r.paper.map(|p| p.to_string()).unwrap_or_default(),
            r.paper_vs_interval,
            values.join(" ")
        );
    }
    s
}

/// The methods of `rows` with rollouts of `kind`, in their first appearance's order.
fn method_names(rows: &[SeedRow], kind: RolloutKind) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| r.rollout == kind) {
        if !names.contains(&r.name.as_str()) {
            names.push(&r.name);
        }
    }
    names
}

/// Each method of the paper's table ([`WorldEntry::PAPER`]), per rollout kind, against its row.
fn verdicts<D: WorldEntry>(rows: &[SeedRow]) -> Vec<SeedVerdict> {
    let Some(table) = D::PAPER else { return Vec::new() };
    let mut out = Vec::new();
    for kind in [RolloutKind::Exact, RolloutKind::Horizon] {
        for name in method_names(rows, kind) {
            let find = |metric: &str| {
                rows.iter().find(|r| r.name == name && r.rollout == kind && r.metric == metric)
            };
            let Some(short) = paper::shortfalls(table, name, |k| find(k).map(|r| r.mean)) else { continue };
            let short: Vec<String> = short
                .iter()
                .map(|(c, ours, theirs)| {
                    let mut s = paper::describe(c, *ours, *theirs);
                    if let Some(r) = find(c.metric) {
                        let _ = write!(
                            s,
                            " (the paper's figure {} the interval [{}, {}])",
                            r.paper_vs_interval,
                            c.precision.show(r.low),
                            c.precision.show(r.high)
                        );
                    }
                    s
                })
                .collect();
            out.push(SeedVerdict { name: name.into(), rollout: kind, meets: short.is_empty(), short });
        }
    }
    out
}

/// `v` printed for the seeds' tables: at the paper's precision where it has the column, else
/// two decimals for percentages and four significant digits for the rest.
fn show(metric: &str, v: f64, table: Option<PaperTable>) -> String {
    if let Some(c) = table.and_then(|t| paper::columns(t).iter().find(|c| c.metric == metric)) {
        return c.precision.show(v);
    }
    if metric.ends_with("_pct") || metric.ends_with("_cm") {
        format!("{v:.2}")
    } else if v != 0.0 && v.abs() < 0.01 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

fn seeds_report<D: WorldEntry>(r: &SeedResults) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# pgvl reproduce {} ({:?} scale, {} seeds)\n", D::NAME, r.scale, r.seeds);
    let _ = writeln!(
        s,
        "Each cell: the mean over seeds and its interval [{}]; where the paper reports the method, its \
         figure and where it lies against the interval (`below`: ours is higher). A row meets the paper only \
         when every figure of the paper's row is met on the mean, at the precision the paper prints it. Seed k \
         adds k to every seed of the config; each run's own report is in `seed-K/report.md`, every value in \
         `results.json` and `results.csv`.\n",
        r.interval
    );
    // The paper's columns first, in its order, then the rest.
    let mut metrics: Vec<&str> =
        D::PAPER.map(|t| paper::columns(t).iter().map(|c| c.metric).collect()).unwrap_or_default();
    for m in SEED_METRICS {
        if !metrics.contains(&m) {
            metrics.push(m);
        }
    }
    metrics.retain(|m| r.rows.iter().any(|x| x.metric == *m));
    for kind in [RolloutKind::Exact, RolloutKind::Horizon] {
        let _ = writeln!(s, "## {} rollouts\n", kind.name());
        let _ = writeln!(s, "| method | {} |", metrics.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(metrics.len()));
        for name in method_names(&r.rows, kind) {
            let _ = write!(s, "| {name} |");
            for metric in &metrics {
                let cell = r.rows.iter().find(|x| x.name == name && x.rollout == kind && x.metric == *metric);
                let _ = match cell {
                    None => write!(s, " - |"),
                    Some(x) => {
                        let f = |v| show(metric, v, D::PAPER);
                        let theirs = x
                            .paper
                            .map(|p| format!(" (paper {p}, {})", x.paper_vs_interval))
                            .unwrap_or_default();
                        write!(s, " {} [{}, {}]{theirs} |", f(x.mean), f(x.low), f(x.high))
                    }
                };
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
        let verdicts: Vec<&SeedVerdict> = r.paper.iter().filter(|v| v.rollout == kind).collect();
        if !verdicts.is_empty() {
            let table = if D::PAPER == Some(PaperTable::II) { "Table II" } else { "Table III" };
            let _ = writeln!(s, "Against the paper's {table}, on the mean of the {} seeds:\n", r.seeds);
            for v in verdicts {
                if v.meets {
                    let _ = writeln!(s, "- `{}` meets every figure of its row.", v.name);
                } else {
                    let _ = writeln!(s, "- `{}` is **short**: {}.", v.name, v.short.join("; "));
                }
            }
            let _ = writeln!(s);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_intervals_match_the_textbook() {
        // 1, 2, 3: mean 2, sd 1, t(0.975, 2) = 4.303: 2 ± 4.303 / √3.
        let (m, lo, hi) = t_interval(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((hi - 2.0 - 4.303 / 3f64.sqrt()).abs() < 1e-12 && (m - lo - (hi - m)).abs() < 1e-12);
        assert_eq!(t_interval(&[5.0]), (5.0, 5.0, 5.0));
    }

    fn row(name: &str, metric: &'static str, values: &[f64]) -> SeedRow {
        let (mean, low, high) = t_interval(values);
        let paper = paper_figure::<crate::GridGenerateConfig>(name, metric);
        let paper_vs_interval = match paper {
            None => "-",
            Some(p) if p < low => "below",
            Some(p) if p > high => "above",
            Some(_) => "inside",
        };
        SeedRow {
            name: name.into(),
            rollout: RolloutKind::Exact,
            metric,
            values: values.to_vec(),
            mean,
            low,
            high,
            paper,
            paper_vs_interval,
        }
    }

    #[test]
    fn a_row_is_met_only_when_every_mean_meets_the_paper() {
        // Finetune/xy in the paper: 99.06 / 0 / 1.3e-2 / 0.013 / 1.0 / 98.6.
        let met = [
            row("finetune_xy", "accuracy_pct", &[99.2, 99.3, 99.1]),
            row("finetune_xy", "accuracy_worst_pct", &[40.0, 50.0, 60.0]),
            row("finetune_xy", "trajectory_error_avg", &[0.010, 0.012, 0.014]),
            row("finetune_xy", "goal_deviation_avg", &[0.010, 0.012, 0.013]),
            row("finetune_xy", "goal_deviation_worst", &[1.0, 1.0, 1.0]),
            row("finetune_xy", "success_pct", &[99.0, 98.8, 99.4]),
        ];
        let v = verdicts::<crate::GridGenerateConfig>(&met);
        assert_eq!(v.len(), 1);
        assert!(
            v[0].meets && v[0].short.is_empty(),
            "the paper inside an interval is met when the mean is: {v:?}"
        );
        let mut short = met.to_vec();
        short[4] = row("finetune_xy", "goal_deviation_worst", &[1.0, 1.0, 5.0]);
        short.pop();
        let v = verdicts::<crate::GridGenerateConfig>(&short);
        assert!(!v[0].meets, "{v:?}");
        assert_eq!(
            v[0].short,
            [
                "goal dev worst 2.33 > 1 (the paper's figure inside the interval [-3.40, 8.07])",
                "success % missing (paper 98.6)"
            ]
        );
        assert!(verdicts::<crate::GridGenerateConfig>(&[row("image_bc", "success_pct", &[1.0])]).is_empty());
    }

    #[test]
    fn every_seed_of_a_config_moves() {
        let cfg = crate::GridGenerateConfig::reproduce_defaults(Scale::Quick);
        let c = seeded(&cfg, 3).unwrap();
        assert_eq!(c.data.seed, cfg.data.seed + 3);
        assert_eq!(c.policy.fit.seed, cfg.policy.fit.seed + 3);
        assert_eq!(c.visuomotor.e2e.seed, cfg.visuomotor.e2e.seed + 3);
        assert_eq!(c.baseline.fit.seed, cfg.baseline.fit.seed + 3);
        assert_eq!(json(&seeded(&cfg, 0).unwrap()), json(&cfg), "seed 0 is the single-seed run");
        let mut big = cfg.clone();
        big.policy.fit.seed = (1 << 63) - 2;
        assert!(seeded(&big, 5).unwrap_err().to_string().contains("policy.fit.seed"));
    }
}
