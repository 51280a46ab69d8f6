//! `pgvl reproduce <world>`: the pipeline of `pgvl_experiment::reproduce` with the output guard,
//! progress bars and the terminal summary.

use crate::stdout::{errln, out, outln};
use std::time::Instant;

use indicatif::MultiProgress;
use pgvl_experiment::reproduce::Observer;
use pgvl_experiment::{Studied, Study};
use pgvl_learn::TrainProgress;

use crate::ReproduceArgs;
use crate::output::{FolderKind, OutKind, OutPath};
use crate::train::TrainBar;

/// Progress bars: the generation bar on its own, training bars among each other.
struct Bars {
    bars: MultiProgress,
    quiet: bool,
}

impl Observer for Bars {
    fn log(&self, line: &str) {
        if self.quiet {
            return;
        }
        if self.bars.is_hidden() {
            errln!("{line}");
        } else {
            let _ = self.bars.println(line);
        }
    }
    fn generation(&self) -> Box<dyn pgvl_data::Progress + '_> {
        Box::new(crate::progress::Bar::new(self.quiet))
    }
    fn training(&self) -> Box<dyn TrainProgress + '_> {
        Box::new(TrainBar::in_multi(&self.bars, self.quiet))
    }
}

/// Runs `pgvl reproduce <world>`.
pub(crate) fn run(args: ReproduceArgs, quiet: bool) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let plugin = pgvl_experiment::plugin(&args.world)?;
    let name = plugin.name();
    let saved = args.layers.config.as_deref().and_then(pgvl_experiment::config::saved_scale);
    let scale = args.scale.or(saved).unwrap_or(pgvl_experiment::reproduce::Scale::Paper);
    let mut sets = args.layers.sets.clone();
    if let Some(sim) = args.sim {
        sets.push(plugin.sim_set(sim.name(), "data.")?);
    }
    let cfg = plugin.reproduce(scale, args.layers.config.as_deref(), &sets)?;
    if args.print_config {
        out!("{}", cfg.to_toml()?);
        return Ok(());
    }
    let counts: Vec<usize> = args.demos.iter().map(|&n| n as usize).collect();
    if !counts.is_empty() {
        // Before the output folder is claimed: a bad count leaves nothing behind.
        cfg.check_demos(&counts)?;
    }
    let config_input = args.layers.config.as_deref().map(|c| ("--config", c));
    let claim = OutPath::claim(
        "--out",
        &args.out,
        OutKind::Folder(FolderKind::Experiment),
        config_input.as_slice(),
        false,
    )?;
    claim.begin_experiment()?;
    let bars = Bars { bars: MultiProgress::with_draw_target(crate::progress::draw_target(quiet)), quiet };
    let jobs = args.jobs.map(|j| j as usize);
    let seeds = args.seeds.map(|s| s as usize);
    let study = match (counts.is_empty(), seeds) {
        (false, _) => Study::Demos { counts: &counts, seeds: seeds.unwrap_or(1) },
        (true, Some(n)) => Study::Seeds(n),
        (true, None) => Study::One,
    };
    let what = match cfg.run(study, scale, &args.out, jobs, &bars)? {
        Studied::Demos(r) => {
            for p in r
                .points
                .iter()
                .filter(|p| p.metric == "success_pct" && p.rollout == pgvl_eval::RolloutKind::Exact)
            {
                let demos = p.demos.map(|n| format!("{n} demos")).unwrap_or_else(|| "true y".into());
                outln!("{:<12} {demos:>13}  success {:6.2}% [{:.2}, {:.2}]", p.name, p.mean, p.low, p.high);
            }
            format!("--demos ({scale:?}, {} seed{})", r.seeds, if r.seeds == 1 { "" } else { "s" })
        }
        Studied::Seeds(r) => {
            for row in r.rows.iter().filter(|x| x.metric == "success_pct") {
                outln!(
                    "{:<12} {:<7} success {:6.2}% [{:.2}, {:.2}] over {} seeds{}",
                    row.name,
                    row.rollout.name(),
                    row.mean,
                    row.low,
                    row.high,
                    r.seeds,
                    row.paper.map(|p| format!(" (paper {p}: {})", row.paper_vs_interval)).unwrap_or_default()
                );
            }
            for v in &r.paper {
                let verdict = if v.meets {
                    "meets the paper".to_string()
                } else {
                    format!("short: {}", v.short.join("; "))
                };
                outln!("{:<12} {:<7} {verdict}", v.name, v.rollout.name());
            }
            format!("({scale:?}, {} seeds)", r.seeds)
        }
        Studied::One(r) => {
            for m in &r.methods {
                outln!("{}", pgvl_experiment::summary_line(m));
            }
            format!("({scale:?})")
        }
    };
    outln!(
        "reproduce {name} {what} in {:.1} s: {}",
        t0.elapsed().as_secs_f64(),
        args.out.join("report.md").display()
    );
    Ok(())
}
