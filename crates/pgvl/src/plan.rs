//! `pgvl plan` (solve a file of planar-arm or Panda problems with RRT-Connect) and `pgvl
//! problems` (write a random problem set in that format).

use crate::stdout::{out, outln};
use std::time::Duration;

use crate::output::{OutKind, OutPath, write_atomic};
use crate::{BadInput, PlanArgs, ProblemsArgs, RobotName, config};
use anyhow::Context;
use pgvl_panda::scene::{PandaProblemSet, PandaProblemsConfig, SolveConfig};
use pgvl_plan::RrtConnectConfig;
use pgvl_plan::arm::{
    ArmProblem, CheckerKind, MAX_PROBLEMS, Outcome, ProblemSet, ProblemSetConfig, ShortestConfig,
    random_problems, solve_best_of, solve_shortest,
};
use pgvl_world::{PlanarArm, derive_seed};
use rayon::prelude::*;

/// `pgvl plan --checker`: how motions are checked ([`CheckerKind`]).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub(crate) enum CheckerName {
    /// One state at a time.
    Scalar,
    /// Several states at a time, vectorised.
    Batched,
    /// Each tested state certifies its neighbours along the motion by its clearance, so most
    /// states are answered without a test; the same answers.
    Certified,
}

/// The longest `--time-limit` accepted, in seconds: a day.
pub(crate) const MAX_TIME_LIMIT: f64 = 86_400.0;

/// `v` as `Display` writes it, or in exponent notation where that would take dozens of digits.
fn show(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e9).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// Runs `pgvl plan`.
pub(crate) fn run(args: PlanArgs, quiet: bool) -> anyhow::Result<()> {
    if !(args.time_limit.is_finite() && args.time_limit > 0.0 && args.time_limit <= MAX_TIME_LIMIT) {
        return Err(BadInput(format!(
            "--time-limit {}: expected seconds > 0 and at most {MAX_TIME_LIMIT} (a day)",
            show(args.time_limit)
        ))
        .into());
    }
    if let Some(range) = args.range
        && !(range.is_finite() && range > 0.0)
    {
        return Err(
            BadInput(format!("--range {}: expected a finite distance > 0 (radians)", show(range))).into()
        );
    }
    let path = &args.problems;
    let text = pgvl_data::read_text(path)
        .map_err(|e| BadInput(format!("--problems {}: cannot read ({e})", path.display())))?;
    if let Ok(serde_json::Value::Object(top)) = serde_json::from_str::<serde_json::Value>(&text)
        && top.get("robot").is_some_and(serde_json::Value::is_string)
    {
        return plan_panda(&args, &text, quiet);
    }
    // Each problem stays raw JSON here, so that a malformed one becomes an error line of its own.
    let set: ProblemSet<serde_json::Value> = serde_json::from_str(&text).map_err(|e| {
        BadInput(format!(
            "--problems {}: {e} (expected {{\"robot\": {{\"link_lengths\", \"link_radius\", \"base\", \"joint_limits\"}}, \"motion_resolution\", \"problems\": [{{\"id\", \"obstacles\", \"start\", \"goal\"}}]}})",
            path.display()
        ))
    })?;
    set.validate().map_err(|e| BadInput(format!("--problems {}: {e}", path.display())))?;
    let _claim = OutPath::claim("--out", &args.out, OutKind::File, &[("--problems", path)], args.force)?;
    let cfg = RrtConnectConfig {
        range: args.range,
        resolution: set.motion_resolution,
        max_time: Duration::from_secs_f64(args.time_limit),
        ..RrtConnectConfig::default()
    };
    // --shortest and its parts; without any of them, `solve_best_of` as before.
    let defaults = ShortestConfig::default();
    let shortest =
        (args.shortest || args.lattice.is_some() || args.polish.is_some()).then(|| ShortestConfig {
            runs: args.runs.map_or(if args.shortest { defaults.runs } else { 1 }, |r| r as usize),
            lattice: match &args.lattice {
                Some(l) => l.clone(),
                None if args.shortest => defaults.lattice.clone(),
                None => vec![],
            },
            polish: args.polish.unwrap_or(if args.shortest { defaults.polish } else { 0 }),
            lattice_shortcuts: defaults.lattice_shortcuts,
        });
    if let Some(sh) = &shortest {
        sh.validate(&set.robot).map_err(|e| BadInput(format!("--lattice: {e}")))?;
    }
    let runs = args.runs.unwrap_or(1) as usize;
    let kind = match args.checker {
        CheckerName::Scalar => CheckerKind::Scalar,
        CheckerName::Batched => CheckerKind::Batched,
        CheckerName::Certified => CheckerKind::Certified,
    };
    let outcomes =
        plan_each(&set.problems, quiet, |i, raw| match serde_json::from_value::<ArmProblem>(raw.clone()) {
            Ok(p) => {
                let seed = derive_seed(args.seed, p.id);
                match &shortest {
                    Some(sh) => solve_shortest(&set.robot, &p, &cfg, seed, kind, sh),
                    None => solve_best_of(&set.robot, &p, &cfg, args.shortcut, seed, kind, runs),
                }
            }
            Err(e) => Outcome::unsolved(
                raw.get("id").and_then(serde_json::Value::as_u64).unwrap_or(i as u64),
                0.0,
                Some(format!("problems[{i}]: {e}")),
            ),
        });
    report(&args, &outcomes)
}

/// `solve(i, problem)` for every problem, in parallel with a progress bar: one problem per
/// thread at a time, so that each `time_ms` is single-threaded wall time.
fn plan_each<P: Sync>(
    problems: &[P],
    quiet: bool,
    solve: impl Fn(usize, &P) -> Outcome + Sync,
) -> Vec<Outcome> {
    let bar = crate::progress::bar(quiet, "{msg:>8} [{bar:30}] {pos}/{len} problems eta {eta}");
    bar.set_message("planning");
    bar.set_length(problems.len() as u64);
    let outcomes = problems
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let o = solve(i, p);
            bar.inc(1);
            o
        })
        .collect();
    bar.finish_and_clear();
    outcomes
}

/// Writes `outcomes` to `--out`, one JSON line each, and prints the summary line.
fn report(args: &PlanArgs, outcomes: &[Outcome]) -> anyhow::Result<()> {
    let mut out = String::new();
    for o in outcomes {
        out += &serde_json::to_string(o)?;
        out.push('\n');
    }
    write_atomic(&args.out, out.as_bytes()).with_context(|| format!("writing {}", args.out.display()))?;
    let solved = outcomes.iter().filter(|o| o.solved).count();
    let errors = outcomes.iter().filter(|o| o.error.is_some()).count();
    let mut times: Vec<f64> = outcomes.iter().filter(|o| o.solved).map(|o| o.time_ms).collect();
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    outln!(
        "planned {} problems into {}: {solved} solved, {} unsolved, {errors} with errors; median time {median:.2} ms",
        outcomes.len(),
        args.out.display(),
        outcomes.len() - solved - errors
    );
    Ok(())
}

/// `pgvl plan` on a Panda problem file (`text`, read from `--problems`).
fn plan_panda(args: &PlanArgs, text: &str, quiet: bool) -> anyhow::Result<()> {
    let path = &args.problems;
    for (flag, given) in [
        ("--runs", args.runs.is_some()),
        ("--shortest", args.shortest),
        ("--lattice", args.lattice.is_some()),
        ("--polish", args.polish.is_some()),
    ] {
        if given {
            return Err(BadInput(format!(
                "{flag}: only for the planar arm's problems, and --problems {} holds the Panda's",
                path.display()
            ))
            .into());
        }
    }
    let set = PandaProblemSet::from_json(text, &format!("--problems {}", path.display()))
        .map_err(|e| BadInput(e.to_string()))?;
    let _claim = OutPath::claim("--out", &args.out, OutKind::File, &[("--problems", path)], args.force)?;
    let cfg = SolveConfig {
        range: args.range.or(SolveConfig::default().range),
        max_time: Duration::from_secs_f64(args.time_limit),
        shortcut: args.shortcut,
        seed: args.seed,
        ..SolveConfig::default()
    };
    let outcomes = plan_each(&set.problems, quiet, |_, p| pgvl_panda::scene::solve(&set, p, &cfg));
    report(args, &outcomes)
}

/// Runs `pgvl problems`.
pub(crate) fn problems(args: ProblemsArgs) -> anyhow::Result<()> {
    if args.robot == RobotName::Panda {
        return problems_panda(args);
    }
    let mut sets = args.layers.sets.clone();
    if let Some(n) = args.count
        && n > MAX_PROBLEMS
    {
        return Err(BadInput(format!("--count {n}: expected at most {MAX_PROBLEMS} problems")).into());
    }
    if let Some(n) = args.count {
        sets.push(format!("count={n}"));
    }
    if let Some(s) = args.seed {
        sets.push(format!("seed={s}"));
    }
    let cfg: ProblemSetConfig = config::resolve(args.layers.config.as_deref(), &sets, None)?;
    cfg.validate().map_err(|e| BadInput(e.to_string()))?;
    if args.print_config {
        out!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let config_input = args.layers.config.as_deref().map(|c| ("--config", c));
    let _claim = OutPath::claim("--out", &args.out, OutKind::File, config_input.as_slice(), args.force)?;
    let set = random_problems(&PlanarArm::three_link(), &cfg)?;
    let text = serde_json::to_string_pretty(&set)? + "\n";
    write_atomic(&args.out, text.as_bytes()).with_context(|| format!("writing {}", args.out.display()))?;
    outln!("wrote {} arm problems into {}", set.problems.len(), args.out.display());
    Ok(())
}

/// `pgvl problems --robot panda`.
fn problems_panda(args: ProblemsArgs) -> anyhow::Result<()> {
    let mut sets = args.layers.sets.clone();
    if let Some(n) = args.count {
        if !(1..=MAX_PROBLEMS).contains(&n) {
            return Err(BadInput(format!("--count {n}: expected 1 to {MAX_PROBLEMS} problems")).into());
        }
        sets.push(format!("count={n}"));
    }
    if let Some(s) = args.seed {
        sets.push(format!("seed={s}"));
    }
    let cfg: PandaProblemsConfig = config::resolve(args.layers.config.as_deref(), &sets, None)?;
    cfg.families().map_err(BadInput)?;
    if !(1..=MAX_PROBLEMS).contains(&cfg.count) {
        return Err(BadInput(format!(
            "config key `count` = {}: expected 1 to {MAX_PROBLEMS} problems",
            cfg.count
        ))
        .into());
    }
    if args.print_config {
        out!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let config_input = args.layers.config.as_deref().map(|c| ("--config", c));
    let _claim = OutPath::claim("--out", &args.out, OutKind::File, config_input.as_slice(), args.force)?;
    let problems = (0..cfg.count)
        .into_par_iter()
        .map(|i| cfg.problem(i).map_err(|e| BadInput(format!("problem {i}: {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let set = PandaProblemSet {
        robot: pgvl_panda::scene::ROBOT.into(),
        motion_resolution: 1.0 / 32.0,
        joint_limits: pgvl_panda::JOINT_LIMITS,
        finger_opening: 0.0,
        problems,
    };
    let text = serde_json::to_string_pretty(&set)? + "\n";
    write_atomic(&args.out, text.as_bytes()).with_context(|| format!("writing {}", args.out.display()))?;
    outln!("wrote {} Panda problems into {}", set.problems.len(), args.out.display());
    Ok(())
}
