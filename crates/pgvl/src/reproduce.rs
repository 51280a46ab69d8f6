//! `pgvl reproduce grid`: the paper's whole grid experiment (Section III-A, Table II) in one
//! command: generate, train π_mp, the autoencoder, the six variants and both baselines,
//! evaluate each, and write `results.json`, `results.csv` and `report.md`.
//!
//! Every stage writes its outputs atomically and records a fingerprint of its config and its
//! inputs (`stage.json`); a rerun into the same folder skips stages whose fingerprint matches
//! and redoes those whose config (or whose inputs) changed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use pgvl_eval::{MethodSummary, RolloutConfig, RolloutKind};
use pgvl_learn::{
    AutoencoderTrainConfig, BaselineTrainConfig, Checkpoint, EpisodeSet, ImageSet, PolicyTrainConfig,
    Variant, VisuomotorTrainConfig,
};
use serde::{Deserialize, Serialize};

use crate::generate::GridGenerateConfig;
use crate::output::write_atomic;
use crate::train::TrainBar;
use crate::{BadInput, ReproduceArgs, config};

/// The size presets of `--scale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Scale {
    /// The paper's dataset sizes and our default epochs.
    Paper,
    /// The same pipeline on small data, in a few minutes.
    Quick,
}

/// The full config of `pgvl reproduce grid`, saved as `DIR/config.json`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct ReproduceGridConfig {
    /// The datasets.
    pub(crate) data: GridGenerateConfig,
    /// π_mp (Eq. 1).
    pub(crate) policy: PolicyTrainConfig,
    /// The autoencoder (Eq. 2).
    pub(crate) autoencoder: AutoencoderTrainConfig,
    /// The six variants (Eq. 4).
    pub(crate) visuomotor: VisuomotorTrainConfig,
    /// Both baselines.
    pub(crate) baseline: BaselineTrainConfig,
    /// Rollouts.
    pub(crate) eval: RolloutConfig,
}

impl ReproduceGridConfig {
    fn for_scale(scale: Scale) -> Self {
        let mut c = Self::default();
        if scale == Scale::Quick {
            c.data.splits.plan.episodes = 2000;
            c.data.splits.demo.episodes = 300;
            c.data.splits.auto.images = 3000;
            c.data.splits.test.episodes = 100;
            c.policy.fit.epochs = 15;
            c.autoencoder.fit.epochs = 3;
            c.visuomotor.latent.epochs = 5;
            c.visuomotor.e2e.epochs = 1;
            c.baseline.fit.epochs = 2;
        }
        c
    }
}

/// The paper's Table II, for the report: (method, accuracy avg %, goal deviation avg, worst, success %).
const TABLE_II: [(&str, f64, f64, f64, f64); 5] = [
    ("env_decoder", 99.38, 0.025, 1.0, 96.0),
    ("latent_y", 88.64, 0.90, 24.5, 60.8),
    ("finetune_y", 99.18, 0.016, 1.0, 97.6),
    ("latent_xy", 95.84, 0.12, 1.5, 79.2),
    ("finetune_xy", 99.06, 0.013, 1.0, 98.6),
];

/// What `stage.json` records.
#[derive(Debug, Serialize, Deserialize)]
struct StageRecord {
    fingerprint: String,
    seconds: f64,
}

/// FNV-1a of text, as hex: enough to notice a changed config.
fn fingerprint(parts: &[&str]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.bytes().chain([0u8]) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// One stage's timing, for results.json.
#[derive(Debug, Clone, Serialize)]
struct StageTime {
    name: String,
    seconds: f64,
    reused: bool,
}

struct Pipeline {
    dir: PathBuf,
    quiet: bool,
    stages: Vec<StageTime>,
}

impl Pipeline {
    /// Runs `work` into `out` unless `out/stage.json` holds `fp`; returns the fingerprint.
    fn stage(
        &mut self,
        name: &str,
        out: &Path,
        fp: String,
        work: impl FnOnce(&Path) -> anyhow::Result<()>,
    ) -> anyhow::Result<String> {
        let record = out.join("stage.json");
        if let Ok(text) = std::fs::read_to_string(&record)
            && let Ok(r) = serde_json::from_str::<StageRecord>(&text)
            && r.fingerprint == fp
        {
            self.stages.push(StageTime { name: name.into(), seconds: r.seconds, reused: true });
            return Ok(fp);
        }
        if !self.quiet {
            eprintln!("[{}] {name}", self.stages.len() + 1);
        }
        let t0 = Instant::now();
        let work_dir = crate::output::partial_dir(out);
        if work_dir.exists() {
            std::fs::remove_dir_all(&work_dir).with_context(|| format!("removing {}", work_dir.display()))?;
        }
        std::fs::create_dir_all(&work_dir).with_context(|| format!("creating {}", work_dir.display()))?;
        work(&work_dir).with_context(|| format!("stage {name}"))?;
        let seconds = t0.elapsed().as_secs_f64();
        let text = serde_json::to_string_pretty(&StageRecord { fingerprint: fp.clone(), seconds })? + "\n";
        write_atomic(&work_dir.join("stage.json"), text.as_bytes())?;
        crate::output::move_into_place(&work_dir, out)
            .with_context(|| format!("moving {} into place", out.display()))?;
        self.stages.push(StageTime { name: name.into(), seconds, reused: false });
        Ok(fp)
    }
}

fn json(v: &impl Serialize) -> String {
    serde_json::to_string(v).expect("serialisable")
}

/// `results.json`.
#[derive(Debug, Serialize)]
struct Results {
    world: &'static str,
    scale: Scale,
    methods: Vec<MethodSummary>,
    stages: Vec<StageTime>,
}

/// Runs `pgvl reproduce grid`.
pub(crate) fn run(args: ReproduceArgs, quiet: bool) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let scale = args.scale;
    let defaults = ReproduceGridConfig::for_scale(scale);
    let cfg: ReproduceGridConfig =
        config::resolve_from(defaults, args.layers.config.as_deref(), &args.layers.sets)?;
    cfg.data.grid.validate()?;
    cfg.data.dataset().validate()?;
    let dir = args.out.clone();
    std::fs::create_dir_all(&dir)
        .map_err(|e| BadInput(format!("--out {}: cannot create ({e})", dir.display())))?;
    let saved = serde_json::to_string_pretty(&serde_json::json!({ "scale": scale, "config": &cfg }))? + "\n";
    write_atomic(&dir.join("config.json"), saved.as_bytes()).context("writing config.json")?;
    let mut p = Pipeline { dir: dir.clone(), quiet, stages: Vec::new() };
    let ck = |name: &str| p_dir(&dir, name);

    // Datasets.
    let data_dir = dir.join("data");
    let data_fp = p.stage("generate", &data_dir, fingerprint(&[&json(&cfg.data)]), |w| {
        cfg.data.generate(w, &crate::progress::Bar::new(quiet))?;
        write_atomic(&w.join("config.json"), (serde_json::to_string_pretty(&cfg.data)? + "\n").as_bytes())?;
        Ok(())
    })?;
    let load =
        |split: &str, images: bool| EpisodeSet::load(&data_dir.join(format!("{split}.safetensors")), images);

    // π_mp and the autoencoder.
    let policy_fp =
        p.stage("train pi_mp", &ck("pi_mp"), fingerprint(&[&data_fp, &json(&cfg.policy)]), |w| {
            pgvl_learn::train_policy(&load("plan", false)?, &cfg.policy, w, false, &TrainBar::new(quiet))?;
            Ok(())
        })?;
    let ae_fp = p.stage(
        "train autoencoder",
        &ck("autoencoder"),
        fingerprint(&[&data_fp, &json(&cfg.autoencoder)]),
        |w| {
            let auto = ImageSet::load(&data_dir.join("auto.safetensors"))?;
            pgvl_learn::train_autoencoder(&auto, &cfg.autoencoder, w, false, &TrainBar::new(quiet))?;
            Ok(())
        },
    )?;
    let policy = Checkpoint::open(&ck("pi_mp"))?;
    let ae = Checkpoint::open(&ck("autoencoder"))?;
    let demo = load("demo", true)?;

    // The six variants and the two baselines.
    let mut methods: Vec<(String, String)> = vec![("pi_mp".into(), policy_fp.clone())];
    let fp = p.stage(
        "train env_decoder",
        &ck("env_decoder"),
        fingerprint(&[&data_fp, &policy_fp, &json(&cfg.baseline)]),
        |w| {
            pgvl_learn::train_env_decoder(&demo, &policy, &cfg.baseline, w, false, &TrainBar::new(quiet))?;
            Ok(())
        },
    )?;
    methods.push(("env_decoder".into(), fp));
    for v in Variant::ALL {
        let name = v.name().replace('/', "_");
        let fp = p.stage(
            &format!("train {name}"),
            &ck(&name),
            fingerprint(&[&data_fp, &policy_fp, &ae_fp, v.name(), &json(&cfg.visuomotor)]),
            |w| {
                pgvl_learn::train_visuomotor(
                    &demo,
                    &policy,
                    &ae,
                    v,
                    &cfg.visuomotor,
                    w,
                    false,
                    &TrainBar::new(quiet),
                )?;
                Ok(())
            },
        )?;
        methods.push((name, fp));
    }
    let fp =
        p.stage("train image_bc", &ck("image_bc"), fingerprint(&[&data_fp, &json(&cfg.baseline)]), |w| {
            pgvl_learn::train_image_bc(&demo, &cfg.baseline, w, false, &TrainBar::new(quiet))?;
            Ok(())
        })?;
    methods.push(("image_bc".into(), fp));

    // Evaluation.
    let test = load("test", false)?;
    let mut summaries = Vec::new();
    for (name, fp) in &methods {
        let out = dir.join("eval").join(name);
        p.stage(&format!("eval {name}"), &out, fingerprint(&[fp, &json(&cfg.eval)]), |w| {
            let report = crate::eval::evaluate(&Checkpoint::open(&ck(name))?, &test, &cfg.eval)?;
            write_atomic(
                &w.join("results.json"),
                (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
            )?;
            Ok(())
        })?;
        let text = std::fs::read_to_string(out.join("results.json"))?;
        let report: serde_json::Value = serde_json::from_str(&text)?;
        for m in report["methods"].as_array().cloned().unwrap_or_default() {
            summaries.push(serde_json::from_value::<MethodSummary>(m)?);
        }
    }

    write_figures(&dir, &methods.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>())?;
    let best = write_gifs(&dir, &summaries, &test, &cfg.eval)?;
    let results = Results { world: "grid", scale, methods: summaries, stages: p.stages.clone() };
    write_atomic(&dir.join("results.json"), (serde_json::to_string_pretty(&results)? + "\n").as_bytes())?;
    write_atomic(&dir.join("results.csv"), csv(&results.methods).as_bytes())?;
    write_atomic(
        &dir.join("report.md"),
        report(&results, &cfg, t0.elapsed().as_secs_f64(), &best).as_bytes(),
    )?;
    for m in &results.methods {
        println!("{}", crate::eval::summary_line(m));
    }
    println!(
        "reproduce grid ({scale:?}) in {:.1} s: {}",
        t0.elapsed().as_secs_f64(),
        p.dir.join("report.md").display()
    );
    Ok(())
}

/// `goal_deviation.svg` (box plots like the paper's Fig. 5, both rollout lengths) and
/// `loss_curves.svg` (every stage's training loss per epoch).
fn write_figures(dir: &Path, methods: &[String]) -> anyhow::Result<()> {
    for (kind, file, title) in [
        ("exact", "goal_deviation.svg", "Goal deviation per method, rollouts of the ground-truth length"),
        ("horizon", "goal_deviation_horizon.svg", "Goal deviation per method, rollouts of the fixed horizon"),
    ] {
        let mut series = Vec::new();
        for name in methods {
            let text = std::fs::read_to_string(dir.join("eval").join(name).join("results.json"))?;
            let r: serde_json::Value = serde_json::from_str(&text)?;
            let v: Vec<f64> = r["per_trajectory"]
                .as_array()
                .map(|a| a.iter().filter_map(|t| t[kind]["goal_deviation"].as_f64()).collect())
                .unwrap_or_default();
            series.push((name.clone(), v));
        }
        let svg = pgvl_eval::box_plot_svg(&series, title, "goal deviation (cells)");
        write_figure(dir, file, &svg)?;
    }
    let mut curves = Vec::new();
    for name in std::iter::once("autoencoder").chain(methods.iter().map(String::as_str)) {
        let text = std::fs::read_to_string(p_dir(dir, name).join("metrics.jsonl")).unwrap_or_default();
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
fn write_figure(dir: &Path, file: &str, svg: &str) -> anyhow::Result<()> {
    write_atomic(&dir.join(file), svg.as_bytes())?;
    let png = pgvl_eval::svg_to_png(svg).map_err(|e| anyhow::anyhow!("rendering {file}: {e}"))?;
    write_atomic(&dir.join(file.replace(".svg", ".png")), &png)?;
    Ok(())
}

/// GIFs of the best image policy's best and worst test rollouts; returns that policy's name.
fn write_gifs(
    dir: &Path,
    summaries: &[MethodSummary],
    test: &EpisodeSet,
    eval: &RolloutConfig,
) -> anyhow::Result<String> {
    let exact = |m: &&MethodSummary| m.rollout == RolloutKind::Exact && m.name != "pi_mp";
    let best = summaries
        .iter()
        .filter(exact)
        .max_by(|a, b| {
            (a.success_rate, a.policy_accuracy_avg.unwrap_or(0.0))
                .partial_cmp(&(b.success_rate, b.policy_accuracy_avg.unwrap_or(0.0)))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(|m| m.name.clone())
        .context("no image policy was evaluated")?;
    let text = std::fs::read_to_string(dir.join("eval").join(&best).join("results.json"))?;
    let r: serde_json::Value = serde_json::from_str(&text)?;
    let per = r["per_trajectory"].as_array().cloned().unwrap_or_default();
    let dev = |i: usize| per[i]["exact"]["goal_deviation"].as_f64().unwrap_or(0.0);
    let len = |i: usize| per[i]["length"].as_u64().unwrap_or(0);
    let idx: Vec<usize> = (0..per.len()).collect();
    // Best: the longest of the most accurate trajectories; worst: the largest deviation.
    let b =
        idx.iter().copied().min_by(|&i, &j| dev(i).total_cmp(&dev(j)).then(len(j).cmp(&len(i)))).unwrap_or(0);
    let w = idx.iter().copied().max_by(|&i, &j| dev(i).total_cmp(&dev(j))).unwrap_or(0);
    let tests = crate::eval::test_trajectories(test);
    let horizon = r["horizon"].as_u64().unwrap_or(0) as usize;
    let world = pgvl_world::GridWorld::new(serde_json::from_str(&test.world_config)?)?;
    let policy = crate::eval::Trained::load(&Checkpoint::open(&p_dir(dir, &best))?)?;
    for (i, file) in [(b, "rollout_best.gif"), (w, "rollout_worst.gif")] {
        let t = &tests[i..=i];
        let rollout = pgvl_eval::rollout_all(&world, &policy, t, &|_| horizon, eval)?;
        let bytes = pgvl_eval::rollout_gif(&world, &t[0], &rollout[0], 8)?;
        write_atomic(&dir.join(file), &bytes)?;
    }
    Ok(best)
}

fn p_dir(dir: &Path, name: &str) -> PathBuf {
    dir.join("checkpoints").join(name)
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map(|v| format!("{:.*}", digits, v * scale)).unwrap_or_else(|| "-".into())
}

fn csv(methods: &[MethodSummary]) -> String {
    let mut s = String::from(
        "name,rollout,success_rate,goal_deviation_avg,goal_deviation_worst,trajectory_error_avg,policy_error_avg,policy_accuracy_avg,policy_accuracy_worst\n",
    );
    for m in methods {
        let kind = if m.rollout == RolloutKind::Exact { "exact" } else { "horizon" };
        let _ = writeln!(
            s,
            "{},{kind},{},{},{},{},{},{},{}",
            m.name,
            m.success_rate,
            m.goal_deviation_avg,
            m.goal_deviation_worst,
            m.trajectory_error_avg,
            m.policy_error_avg,
            opt(m.policy_accuracy_avg, 1.0, 6).replace('-', ""),
            opt(m.policy_accuracy_worst, 1.0, 6).replace('-', "")
        );
    }
    s
}

fn report(r: &Results, cfg: &ReproduceGridConfig, seconds: f64, best: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# pgvl reproduce grid ({:?} scale)\n", r.scale);
    let _ = writeln!(
        s,
        "Paper Section III-A, Table II. {} planner and {} demonstration trajectories, {} autoencoder images, {} test trajectories. \
         The stages took {:.0} s in all (this run: {seconds:.0} s, reusing finished stages).\n",
        cfg.data.splits.plan.episodes,
        cfg.data.splits.demo.episodes,
        cfg.data.splits.auto.images,
        cfg.data.splits.test.episodes,
        r.stages.iter().map(|s| s.seconds).sum::<f64>()
    );
    for kind in [RolloutKind::Exact, RolloutKind::Horizon] {
        let title = if kind == RolloutKind::Exact {
            "exactly the ground-truth length T"
        } else {
            "the fixed horizon H"
        };
        let _ = writeln!(s, "## Rollouts of {title}\n");
        let _ = writeln!(
            s,
            "| method | accuracy % avg | accuracy % worst | trajectory error avg | goal deviation avg | goal deviation worst | success % | paper: accuracy % / goal dev avg / worst / success % |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        for m in r.methods.iter().filter(|m| m.rollout == kind) {
            let paper = TABLE_II
                .iter()
                .find(|p| p.0 == m.name)
                .map(|p| format!("{} / {} / {} / {}", p.1, p.2, p.3, p.4))
                .unwrap_or_else(|| "-".into());
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.4} | {:.4} | {:.2} | {:.1} | {paper} |",
                m.name,
                opt(m.policy_accuracy_avg, 100.0, 2),
                opt(m.policy_accuracy_worst, 100.0, 1),
                m.trajectory_error_avg,
                m.goal_deviation_avg,
                m.goal_deviation_worst,
                m.success_rate * 100.0
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "The paper does not say which rollout length its table used; both are shown.\n");
    let _ = writeln!(s, "![goal deviation per method](goal_deviation.png)\n");
    let _ = writeln!(s, "![goal deviation per method, horizon](goal_deviation_horizon.png)\n");
    let _ = writeln!(s, "![training losses](loss_curves.png)\n");
    let _ = writeln!(
        s,
        "The best image policy by exact-length success, `{best}`, on its best and worst test trajectories \
         (fixed-horizon rollouts; planner's path in green, the policy's in red):\n\n\
         ![best rollout](rollout_best.gif) ![worst rollout](rollout_worst.gif)\n"
    );
    let _ = writeln!(s, "## Stages\n\n| stage | seconds | reused |\n|---|---|---|");
    for st in &r.stages {
        let _ = writeln!(s, "| {} | {:.1} | {} |", st.name, st.seconds, if st.reused { "yes" } else { "" });
    }
    let _ =
        writeln!(s, "\n## Config\n\n```json\n{}\n```", serde_json::to_string_pretty(cfg).unwrap_or_default());
    s
}
