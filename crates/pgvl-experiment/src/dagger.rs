//! DAgger with the planner as the expert, for π_mp: train on the planner data, roll the policy
//! out from planner trajectories' starts, ask the planner for its action at every state the
//! rollouts visited, add those rows to the data, train again (Ross, Gordon and Bagnell, 2011).
//!
//! [`dagger_images`] does the same for an image policy (a PGVL variant or BC from images): its
//! rollouts see the world's images, and each relabelled state is added with the image the world
//! renders of it, so no demonstration is needed beyond the first set.
//!
//! The planner answers from any state, which no human demonstrator can. Its answers are
//! consistent: the plan from a state is seeded by the state itself ([`state_seed`]), so the same
//! state gets the same action however often it is asked, and relabelled rows never contradict
//! each other. Each round trains π_mp afresh, with the same config and seed, on everything
//! gathered so far, and is scored on the test split as `pgvl eval` scores a policy.

use std::path::Path;

use pgvl_data::Expert;
use pgvl_eval::{MethodSummary, Policy, RolloutConfig, TestTrajectory, rollout_all};
use pgvl_learn::{Checkpoint, EpisodeSet, PolicyTrainConfig, StageDir, TrainProgress, train_policy};
use pgvl_world::{AnyWorld, SplitMix64, World, derive_seed};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::evaluate::{Trained, evaluate, test_trajectories};
use crate::fs::write_json;
pub use crate::settings::{DaggerConfig, DaggerRunConfig, ImageDaggerConfig, MAX_ROUNDS, MAX_SLACK};
use crate::worlds::WorldExpert;
use crate::{ExperimentError, Result};

/// Where the seed of a plan made from the middle of an episode comes from.
const STATE_STREAM: u64 = 0x0073_7461_7465; // "state"

/// The planner's seed for a plan from state `x` in environment `y`: a function of the values'
/// bits, so that the expert answers a state the same way whenever it is asked.
pub fn state_seed(x: &[f32], y: &[f32]) -> u64 {
    x.iter().chain(y).fold(STATE_STREAM, |h, v| derive_seed(h, u64::from(v.to_bits())))
}

/// The expert's action from state `x` in environment `y`: `Ok(None)` where it considers the
/// goal reached, an error where it cannot plan from there (a state inside an obstacle, one cut
/// off from the goal).
pub fn expert_action(
    world: &AnyWorld,
    expert: &WorldExpert,
    x: &[f32],
    y: &[f32],
) -> std::result::Result<Option<Vec<f32>>, String> {
    let mut w = world.clone();
    w.set_state(x, y).map_err(|e| e.to_string())?;
    let mut plan = expert.begin(&w, state_seed(x, y))?;
    Ok(expert.next(&mut plan, &w))
}

/// What a dataset folder's `config.json` (the `generate` config) says DAgger needs.
#[derive(Debug, Clone)]
pub struct DatasetSource {
    /// The expert that labelled the data (its planner settings).
    pub expert: WorldExpert,
    /// π_mp's settings in `pgvl reproduce <world>` at paper scale for the config's world (e.g.
    /// three layers of 256 on `grid-obstacles`): the defaults of `pgvl dagger`.
    pub policy: PolicyTrainConfig,
}

/// One round: the data π_mp trained on and how it did.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DaggerRound {
    /// 0 for π_mp on the planner data alone.
    pub round: usize,
    /// β^round, the share of rollout steps that followed the expert (0 in round 0: no rollouts).
    pub beta: f64,
    /// Rows π_mp trained on.
    pub rows: usize,
    /// Rows this round's relabelling added (0 in round 0).
    pub added: usize,
    /// Visited states the expert could not plan from, left out.
    pub refused: usize,
    /// Rollouts of this round whose path touched an obstacle, a share (0 in round 0).
    pub rollout_collision_rate: f64,
    /// The round's π_mp on the test split: rollouts of the trajectories' lengths, then of the
    /// horizon.
    pub methods: Vec<MethodSummary>,
    /// Seconds this round took (rollouts, relabelling, training, scoring).
    pub seconds: f64,
}

/// What the rollouts of one round gave.
struct Gathered {
    x: Vec<f32>,
    u: Vec<f32>,
    y: Vec<f32>,
    offsets: Vec<usize>,
    refused: usize,
    collided: usize,
}

/// The expert's answer from a state: [`expert_action`]'s result.
type Answer = std::result::Result<Option<Vec<f32>>, String>;

/// The expert's answers within one round, each state planned once: the rollouts' mixing and the
/// relabelling after them ask for the same states (the answer is a function of the state).
struct Labels<'a> {
    world: &'a AnyWorld,
    expert: &'a WorldExpert,
    memo: std::sync::Mutex<std::collections::HashMap<Vec<u32>, Answer>>,
}

impl<'a> Labels<'a> {
    fn new(world: &'a AnyWorld, expert: &'a WorldExpert) -> Self {
        Self { world, expert, memo: Default::default() }
    }

    /// [`expert_action`] from `x` in `y`, planned only the first time it is asked.
    fn get(&self, x: &[f32], y: &[f32]) -> Answer {
        let key: Vec<u32> = x.iter().chain(y).map(|v| v.to_bits()).collect();
        if let Some(a) = self.memo.lock().expect("labels lock").get(&key) {
            return a.clone();
        }
        let a = expert_action(self.world, self.expert, x, y);
        self.memo.lock().expect("labels lock").insert(key, a.clone());
        a
    }
}

/// π_mp with the expert's action in place of the policy's at a seeded share `beta` of the steps.
struct Mixed<'a> {
    policy: &'a dyn Policy,
    labels: &'a Labels<'a>,
    beta: f64,
    seed: u64,
    dx: usize,
    dy: usize,
}

impl Policy for Mixed<'_> {
    fn needs_images(&self) -> bool {
        self.policy.needs_images()
    }
    fn act(&self, x: &[f32], y: &[f32], images: &[u8]) -> Vec<f32> {
        let mut u = self.policy.act(x, y, images);
        let rows = x.len() / self.dx.max(1);
        if self.beta <= 0.0 || rows == 0 {
            return u;
        }
        let du = u.len() / rows;
        let (labels, beta, seed, dx, dy) = (self.labels, self.beta, self.seed, self.dx, self.dy);
        u.par_chunks_mut(du.max(1)).enumerate().for_each(|(i, a)| {
            let (xi, yi) = (&x[i * dx..(i + 1) * dx], &y[i * dy..(i + 1) * dy]);
            let draw = SplitMix64::new(derive_seed(seed, state_seed(xi, yi))).uniform();
            if draw < beta {
                match labels.get(xi, yi) {
                    Ok(Some(e)) if e.len() == a.len() => a.copy_from_slice(&e),
                    Ok(None) => a.fill(0.0),
                    // The policy's action where the expert has none.
                    _ => {}
                }
            }
        });
        u
    }
}

/// Rolls `policy` (mixed with the expert at `beta`) out from `starts` and labels every visited
/// state but the last with the expert's action (the stay action, zeros, where it is at its goal).
fn gather(
    labels: &Labels<'_>,
    policy: &dyn Policy,
    starts: &[TestTrajectory],
    slack: usize,
) -> Result<Gathered> {
    let world = labels.world;
    let spec = world.spec();
    let (dx, du, dy) = (spec.state_dim, spec.action_dim, spec.env_dim);
    let rollouts =
        rollout_all(world, policy, starts, &|i| starts[i].len(du) + slack, &RolloutConfig::default())?;
    let labelled: Vec<(Vec<f32>, Vec<f32>, usize)> = rollouts
        .par_iter()
        .zip(starts)
        .map(|(r, t)| {
            let (mut xs, mut us, mut refused) = (Vec::new(), Vec::new(), 0);
            let steps = r.states.len() / dx - 1;
            for s in 0..steps {
                let x = &r.states[s * dx..(s + 1) * dx];
                match labels.get(x, &t.y) {
                    Ok(a) => {
                        xs.extend_from_slice(x);
                        us.extend(a.unwrap_or_else(|| vec![0.0; du]));
                    }
                    Err(_) => refused += 1,
                }
            }
            (xs, us, refused)
        })
        .collect();
    let mut g = Gathered {
        x: Vec::new(),
        u: Vec::new(),
        y: Vec::new(),
        offsets: vec![0],
        refused: 0,
        collided: rollouts.iter().filter(|r| r.collisions > 0).count(),
    };
    for ((xs, us, refused), t) in labelled.into_iter().zip(starts) {
        g.refused += refused;
        let n = xs.len() / dx;
        if n == 0 {
            continue;
        }
        g.x.extend(xs);
        g.u.extend(us);
        for _ in 0..n {
            g.y.extend_from_slice(&t.y[..dy]);
        }
        g.offsets.push(g.offsets.last().unwrap() + n);
    }
    Ok(g)
}

/// The world's image of every row of `x` in the environment of the same row of `y`:
/// `[rows * H * W]` ([`pgvl_data::render_steps`]).
fn render_rows(world: &AnyWorld, x: &[f32], y: &[f32]) -> Result<Vec<u8>> {
    let spec = world.spec();
    let mut images = vec![0u8; x.len() / spec.state_dim.max(1) * spec.image_len()];
    pgvl_data::render_steps(world, x, y, &mut images)?;
    Ok(images)
}

/// Appends `g`'s rollouts to `data` as new episodes, with `images` of its rows where `data`
/// holds images.
fn aggregate(data: &mut EpisodeSet, g: Gathered, images: Option<Vec<u8>>) {
    if let (Some(all), Some(new)) = (data.image.as_mut(), images) {
        all.extend(new);
    }
    let base = data.steps();
    data.x.extend(g.x);
    data.u.extend(g.u);
    data.y.extend(g.y);
    data.offsets.extend(g.offsets[1..].iter().map(|o| base + o));
}

/// `k` of `n` indices, drawn without replacement by a seeded shuffle, in ascending order.
fn draw(n: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    let mut rng = SplitMix64::new(seed);
    let k = k.min(n);
    for i in 0..k {
        let j = i + (rng.uniform() * (n - i) as f64) as usize;
        idx.swap(i, j.min(n - 1));
    }
    let mut out = idx[..k].to_vec();
    out.sort_unstable();
    out
}

/// What one round of rollouts added to the data.
struct Added {
    rows: usize,
    refused: usize,
    collision_rate: f64,
}

/// One round's data: rolls the policy of `ckpt` out (mixed with `expert` at β^`round`) from
/// `cfg.episodes` of `starts`, drawn by the round's seed, and appends every visited state with
/// the expert's action (and the world's image of it, where `data` holds images) to `data`.
fn collect_round(
    world: &AnyWorld,
    expert: &WorldExpert,
    ckpt: &Checkpoint,
    starts: &[TestTrajectory],
    cfg: &DaggerConfig,
    round: usize,
    data: &mut EpisodeSet,
) -> Result<Added> {
    let beta = cfg.beta.powi(round as i32);
    let trained = Trained::load(ckpt)?;
    let labels = Labels::new(world, expert);
    let mixed = Mixed {
        policy: &trained,
        labels: &labels,
        beta,
        seed: derive_seed(cfg.seed, 2 * round as u64 + 1),
        dx: data.dx,
        dy: data.dy,
    };
    let picked = draw(starts.len(), cfg.episodes, derive_seed(cfg.seed, 2 * round as u64));
    let chosen: Vec<TestTrajectory> = picked.iter().map(|&i| starts[i].clone()).collect();
    let g = gather(&labels, &mixed, &chosen, cfg.slack)?;
    let images = match data.image {
        Some(_) => Some(render_rows(world, &g.x, &g.y)?),
        None => None,
    };
    let added = Added {
        rows: g.x.len() / data.dx.max(1),
        refused: g.refused,
        collision_rate: g.collided as f64 / chosen.len().max(1) as f64,
    };
    aggregate(data, g, images);
    Ok(added)
}

/// `pgvl dagger` as one call: DAgger for π_mp ([`dagger`]) on the `plan` and `test` splits of
/// the dataset folder `data`, labelled by the planner of `source` (from [`dataset_source`]),
/// with `cfg`, into the folder `dir` (created if missing): `config.json` (`cfg`, which
/// `--config` reads back), `round-0` .. `round-R`, `dagger.json` (`data` and every round) and
/// `report.md` (a table of the rounds). Calls `on_round` after every round.
#[allow(clippy::too_many_arguments)]
pub fn run(
    data: &Path,
    plan: &EpisodeSet,
    test: &EpisodeSet,
    source: &DatasetSource,
    cfg: &DaggerRunConfig,
    dir: &Path,
    progress: &dyn TrainProgress,
    on_round: &mut dyn FnMut(&DaggerRound),
) -> Result<Vec<DaggerRound>> {
    cfg.policy.validate("policy.")?;
    std::fs::create_dir_all(dir).map_err(ExperimentError::io("creating", dir))?;
    write_json(&dir.join("config.json"), cfg)?;
    let rounds = dagger(plan, test, &source.expert, &cfg.policy, &cfg.dagger, dir, progress, on_round)?;
    write_json(
        &dir.join("dagger.json"),
        &serde_json::json!({ "data": data.display().to_string(), "rounds": rounds }),
    )?;
    let path = dir.join("report.md");
    crate::fs::write_atomic(&path, report(data, plan, cfg, &rounds).as_bytes())
        .map_err(ExperimentError::io("writing", &path))?;
    Ok(rounds)
}

/// One line about a round, for the terminal.
pub fn round_line(r: &DaggerRound) -> String {
    format!(
        "round {}: {} rows ({} added, {} states the planner refused), beta {:.3}, rollouts collided {:.1}%, {:.1} s",
        r.round,
        r.rows,
        r.added,
        r.refused,
        r.beta,
        r.rollout_collision_rate * 100.0,
        r.seconds
    )
}

/// `report.md` of [`run`]: one table row per round and rollout length.
fn report(data: &Path, plan: &EpisodeSet, cfg: &DaggerRunConfig, rounds: &[DaggerRound]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "# pgvl dagger ({})\n\nπ_mp trained by DAgger on `{}`: {} rounds of {} rollouts (β = {}), the planner \
         relabelling every visited state. Round 0 is π_mp on the planner data alone.\n\n",
        plan.world,
        data.display(),
        cfg.dagger.rounds,
        cfg.dagger.episodes,
        cfg.dagger.beta
    );
    s += "| round | rows | added | refused | rollout | success % | collision % | goal deviation avg | trajectory error |\n";
    s += "|---|---|---|---|---|---|---|---|---|\n";
    for r in rounds {
        for m in &r.methods {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.4} | {:.4} |",
                r.round,
                r.rows,
                r.added,
                r.refused,
                m.rollout.name(),
                m.success_rate * 100.0,
                m.collision_rate * 100.0,
                m.goal_deviation_avg,
                m.trajectory_error_avg
            );
        }
    }
    s
}

/// Refuses `dagger.episodes` beyond the `n` trajectories of `split` that rollouts start from:
/// a round would silently roll out fewer than asked.
pub fn check_episodes(cfg: &DaggerConfig, n: usize, split: &EpisodeSet) -> Result<()> {
    if cfg.rounds > 0 && cfg.episodes > n {
        return Err(ExperimentError::input(format!(
            "dagger.episodes = {}: expected at most the {n} trajectories of {} that rollouts start from",
            cfg.episodes,
            split.path.display()
        )));
    }
    Ok(())
}

/// Runs DAgger: π_mp on `plan`, then `cfg.rounds` rounds of rollouts from `plan`'s trajectories,
/// relabelling by `expert` and retraining, each round's checkpoint in `out/round-R` (which
/// must not exist) and each scored on `test`. Calls `on_round` after every round.
#[allow(clippy::too_many_arguments)]
pub fn dagger(
    plan: &EpisodeSet,
    test: &EpisodeSet,
    expert: &WorldExpert,
    policy: &PolicyTrainConfig,
    cfg: &DaggerConfig,
    out: &Path,
    progress: &dyn TrainProgress,
    on_round: &mut dyn FnMut(&DaggerRound),
) -> Result<Vec<DaggerRound>> {
    cfg.validate("dagger.")?;
    let world = crate::worlds::of_dataset(plan)?;
    if test.world != plan.world || test.world_config != plan.world_config {
        return Err(ExperimentError::input(format!(
            "{}: a dataset of another world or world config than {}",
            test.path.display(),
            plan.path.display()
        )));
    }
    let starts = test_trajectories(plan);
    check_episodes(cfg, starts.len(), plan)?;
    let began = std::time::Instant::now();
    let mut train = |set: &EpisodeSet, dir: &Path| -> Result<Checkpoint> {
        Ok(train_policy(set, policy, StageDir::new(dir).progress(progress))?)
    };
    let first = in_round_dir(out, 0, |dir| train(plan, dir))?;
    let rounds =
        Rounds { world: &world, expert, starts: &starts, test, cfg, eval: &RolloutConfig::default(), out };
    Ok(rounds.run(None, plan.clone(), first, began, &mut train, on_round)?.0)
}

/// Creates `out/round-R` and runs `train` into it.
fn in_round_dir(
    out: &Path,
    round: usize,
    train: impl FnOnce(&Path) -> Result<Checkpoint>,
) -> Result<Checkpoint> {
    let dir = out.join(format!("round-{round}"));
    std::fs::create_dir_all(&dir).map_err(ExperimentError::io("creating", &dir))?;
    train(&dir)
}

/// What every DAgger round shares: the world and its expert, the rollouts' starts, the test
/// split and how it is scored, the schedule, and the folder of the rounds' checkpoints.
struct Rounds<'a> {
    world: &'a AnyWorld,
    expert: &'a WorldExpert,
    starts: &'a [TestTrajectory],
    test: &'a EpisodeSet,
    cfg: &'a DaggerConfig,
    eval: &'a RolloutConfig,
    out: &'a Path,
}

impl Rounds<'_> {
    /// Round 0 scores `first` (trained on `data`, started at `began`); each round r ≥ 1 adds
    /// [`collect_round`]'s rows to the data and trains on all of it with `train` into
    /// `out/round-r`, then scores the result. `name`, where given, names the method in the
    /// scores. Calls `on_round` after every round; returns the rounds and the last checkpoint.
    fn run(
        &self,
        name: Option<&str>,
        mut data: EpisodeSet,
        first: Checkpoint,
        began: std::time::Instant,
        train: &mut dyn FnMut(&EpisodeSet, &Path) -> Result<Checkpoint>,
        on_round: &mut dyn FnMut(&DaggerRound),
    ) -> Result<(Vec<DaggerRound>, Checkpoint)> {
        let mut rounds = Vec::new();
        let mut last = first;
        for round in 0..=self.cfg.rounds {
            let t0 = if round == 0 { began } else { std::time::Instant::now() };
            let mut added = Added { rows: 0, refused: 0, collision_rate: 0.0 };
            if round > 0 {
                added =
                    collect_round(self.world, self.expert, &last, self.starts, self.cfg, round, &mut data)?;
                last = in_round_dir(self.out, round, |dir| train(&data, dir))?;
            }
            let mut report = evaluate(&last, self.test, self.eval)?;
            if let Some(name) = name {
                for m in &mut report.methods {
                    m.name = name.to_string();
                }
            }
            let r = DaggerRound {
                round,
                beta: if round == 0 { 0.0 } else { self.cfg.beta.powi(round as i32) },
                rows: data.steps(),
                added: added.rows,
                refused: added.refused,
                rollout_collision_rate: added.collision_rate,
                methods: report.methods,
                seconds: t0.elapsed().as_secs_f64(),
            };
            on_round(&r);
            rounds.push(r);
        }
        Ok((rounds, last))
    }
}

/// The files of a trained checkpoint that [`Checkpoint::open`] and the reports read (not the
/// optimiser state kept for resuming).
const CHECKPOINT_FILES: [&str; 4] =
    ["config.json", "weights.safetensors", "normalization.json", "metrics.jsonl"];

/// DAgger for an image policy. Round 0 is `first`, the policy trained on `demo` (which must hold
/// images, and becomes the first part of the data); each round r ≥ 1 rolls the last round's
/// policy out from `cfg.episodes` of `starts` (mixed with the expert at β^r), adds every visited
/// state with the expert's action and the world's image of it to the data, and trains a new
/// policy on everything gathered so far with `train` into `out/round-r` (which must not exist). Every round is scored on `test` with
/// `eval`; `name` names the method in the scores. Calls `on_round` after every round. Returns
/// the rounds and the last checkpoint.
#[allow(clippy::too_many_arguments)]
pub fn dagger_images(
    name: &str,
    demo: EpisodeSet,
    first: &Checkpoint,
    starts: &[TestTrajectory],
    test: &EpisodeSet,
    expert: &WorldExpert,
    cfg: &DaggerConfig,
    eval: &RolloutConfig,
    out: &Path,
    train: &mut dyn FnMut(&EpisodeSet, &Path) -> Result<Checkpoint>,
    on_round: &mut dyn FnMut(&DaggerRound),
) -> Result<(Vec<DaggerRound>, Checkpoint)> {
    cfg.validate("dagger.")?;
    if demo.image.is_none() {
        return Err(ExperimentError::input(format!(
            "{}: no `image` tensor (DAgger for an image policy adds images to the demonstrations)",
            demo.path.display()
        )));
    }
    let world = crate::worlds::of_dataset(&demo)?;
    let rounds = Rounds { world: &world, expert, starts, test, cfg, eval, out };
    rounds.run(Some(name), demo, first.clone(), std::time::Instant::now(), train, on_round)
}

/// Copies the files of `ckpt` that make it a checkpoint (config, weights, normalisation,
/// training metrics) into `dir`.
pub fn copy_checkpoint(ckpt: &Checkpoint, dir: &Path) -> Result<()> {
    for file in CHECKPOINT_FILES {
        let (from, to) = (ckpt.dir.join(file), dir.join(file));
        if from.exists() {
            std::fs::copy(&from, &to).map_err(ExperimentError::io("copying", &from))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WorldEntry;
    use pgvl_data::GreedyGridExpert;
    use pgvl_plan::GreedyGridPlanner;
    use pgvl_world::{GridConfig, GridWorld};

    /// Always the same action.
    struct Constant(Vec<f32>);
    impl Policy for Constant {
        fn needs_images(&self) -> bool {
            false
        }
        fn act(&self, x: &[f32], _: &[f32], _: &[u8]) -> Vec<f32> {
            (0..x.len() / 2).flat_map(|_| self.0.clone()).collect()
        }
    }

    /// Trajectories of `len` steps from `x0` towards `goal` on the free 32×32 grid.
    fn starts(cases: &[([f32; 2], [f32; 2])], len: usize) -> Vec<TestTrajectory> {
        cases
            .iter()
            .map(|(x0, goal)| TestTrajectory {
                y: goal.to_vec(),
                states: x0.to_vec(),
                actions: vec![0.0; 2 * len],
            })
            .collect()
    }

    #[test]
    fn relabelled_rows_are_the_planners_moves_where_the_policy_went() {
        let world = AnyWorld::Grid(GridWorld::new(GridConfig::default()).unwrap());
        let expert = WorldExpert::new::<GridWorld, _>(GreedyGridExpert);
        // A policy that always moves right, from starts whose goals lie up and to the left.
        let right = Constant(vec![1.0, 0.0]);
        let cases = [([5.0, 5.0], [3.0, 20.0]), ([10.0, 12.0], [12.0, 12.0]), ([26.0, 8.0], [4.0, 4.0])];
        let g = gather(&Labels::new(&world, &expert), &right, &starts(&cases, 6), 2).unwrap();
        assert_eq!((g.refused, g.collided), (0, 0));
        assert_eq!(g.offsets, vec![0, 8, 16, 24], "6 + 2 steps each, every visited state but the last");
        for (k, (x0, goal)) in cases.iter().enumerate() {
            for t in 0..8 {
                let row = g.offsets[k] + t;
                // The policy's path: one cell right per step, then against the wall (x ≤ 29).
                let x = [(x0[0] + t as f32).min(29.0), x0[1]];
                assert_eq!(&g.x[2 * row..2 * row + 2], &x, "case {k} step {t}");
                assert_eq!(&g.y[2 * row..2 * row + 2], goal);
                let cell = |v: [f32; 2]| [v[0] as i32, v[1] as i32];
                let want = if cell(x) == cell(*goal) {
                    [0, 0]
                } else {
                    GreedyGridPlanner::action(cell(x), cell(*goal))
                };
                let want = [want[0] as f32, want[1] as f32];
                assert_eq!(&g.u[2 * row..2 * row + 2], &want, "case {k} step {t}: the planner's move");
            }
        }
        // The rows land after the planner data as new episodes.
        let mut set = EpisodeSet {
            path: "plan".into(),
            world: "grid".into(),
            world_config: String::new(),
            dx: 2,
            du: 2,
            dy: 2,
            x: vec![1.0; 6],
            u: vec![0.0; 6],
            y: vec![2.0; 6],
            image: None,
            image_hw: (0, 0),
            offsets: vec![0, 3],
            discrete_actions: true,
        };
        aggregate(&mut set, g, None);
        assert_eq!(set.offsets, vec![0, 3, 11, 19, 27]);
        assert_eq!((set.x.len(), set.u.len(), set.y.len()), (54, 54, 54));
    }

    /// Moves right and records the image it was shown at each state.
    struct Watching {
        seen: std::sync::Mutex<Vec<(Vec<f32>, Vec<u8>)>>,
        hw: usize,
    }
    impl Policy for Watching {
        fn needs_images(&self) -> bool {
            true
        }
        fn act(&self, x: &[f32], _: &[f32], images: &[u8]) -> Vec<f32> {
            let mut seen = self.seen.lock().unwrap();
            for (i, xi) in x.chunks(2).enumerate() {
                seen.push((xi.to_vec(), images[i * self.hw..(i + 1) * self.hw].to_vec()));
            }
            x.chunks(2).flat_map(|_| [1.0, 0.0]).collect()
        }
    }

    #[test]
    fn relabelled_rows_of_an_image_policy_carry_the_image_it_saw_there() {
        let world = AnyWorld::Grid(GridWorld::new(GridConfig::default()).unwrap());
        let hw = world.spec().image_len();
        let expert = WorldExpert::new::<GridWorld, _>(GreedyGridExpert);
        let watching = Watching { seen: Default::default(), hw };
        let labels = Labels::new(&world, &expert);
        let mixed = Mixed { policy: &watching, labels: &labels, beta: 0.0, seed: 1, dx: 2, dy: 2 };
        assert!(mixed.needs_images(), "the mixed policy asks for the images its policy needs");
        let cases = [([5.0, 5.0], [3.0, 20.0]), ([10.0, 12.0], [12.0, 28.0])];
        let g = gather(&labels, &mixed, &starts(&cases, 5), 1).unwrap();
        let images = render_rows(&world, &g.x, &g.y).unwrap();
        assert_eq!(images.len(), g.x.len() / 2 * hw);
        let seen = watching.seen.lock().unwrap();
        for (row, x) in g.x.chunks(2).enumerate() {
            let shown =
                seen.iter().find(|(sx, _)| sx == x).map(|(_, i)| i).expect("the policy saw this state");
            assert_eq!(&images[row * hw..(row + 1) * hw], shown.as_slice(), "row {row} at {x:?}");
        }
        // Images travel with their rows; a set without images gets none.
        let mut set = EpisodeSet {
            path: "demo".into(),
            world: "grid".into(),
            world_config: String::new(),
            dx: 2,
            du: 2,
            dy: 2,
            x: vec![1.0; 2],
            u: vec![0.0; 2],
            y: vec![2.0; 2],
            image: Some(vec![7; hw]),
            image_hw: (32, 32),
            offsets: vec![0, 1],
            discrete_actions: true,
        };
        let rows = g.x.len() / 2;
        aggregate(&mut set, g, Some(images.clone()));
        assert_eq!(set.steps(), 1 + rows);
        let all = set.image.as_ref().unwrap();
        assert_eq!(all.len(), (1 + rows) * hw);
        assert_eq!(&all[hw..], images.as_slice(), "the new images follow the old ones, row by row");
    }

    #[test]
    fn beta_one_follows_the_expert_and_beta_zero_the_policy() {
        let world = AnyWorld::Grid(GridWorld::new(GridConfig::default()).unwrap());
        let expert = WorldExpert::new::<GridWorld, _>(GreedyGridExpert);
        let stay = Constant(vec![0.0, 0.0]);
        let cases = [([5.0, 5.0], [9.0, 15.0]), ([20.0, 12.0], [12.0, 12.0])];
        let end = |beta: f64| {
            let labels = Labels::new(&world, &expert);
            let mixed = Mixed { policy: &stay, labels: &labels, beta, seed: 3, dx: 2, dy: 2 };
            let rollouts =
                rollout_all(&world, &mixed, &starts(&cases, 12), &|_| 12, &RolloutConfig::default()).unwrap();
            rollouts.iter().map(|r| r.states[r.states.len() - 2..].to_vec()).collect::<Vec<_>>()
        };
        assert_eq!(end(1.0), vec![vec![9.0, 15.0], vec![12.0, 12.0]], "the planner's moves reach the goals");
        assert_eq!(end(0.0), vec![vec![5.0, 5.0], vec![20.0, 12.0]], "the policy stays put");
    }

    #[test]
    fn the_arm_planner_answers_a_state_the_same_way_every_time() {
        let cfg = crate::ArmObstaclesGenerateConfig::default();
        let (mut world, expert) = (cfg.world().unwrap(), cfg.expert());
        let mut answered = 0;
        for seed in 0..6 {
            world.reset(seed).unwrap();
            let (x, y) = (world.x(), world.y());
            let a = expert_action(&world, &expert, &x, &y);
            assert_eq!(a, expert_action(&world, &expert, &x, &y), "seed {seed}");
            answered += usize::from(matches!(a, Ok(Some(_))));
        }
        assert!(answered >= 3, "the planner answered only {answered} of 6 starts");
    }

    #[test]
    fn draws_are_distinct_sorted_and_seeded() {
        let a = draw(50, 20, 7);
        assert_eq!(a.len(), 20);
        assert!(a.windows(2).all(|w| w[0] < w[1]), "{a:?}");
        assert_eq!(a, draw(50, 20, 7));
        assert_ne!(a, draw(50, 20, 8));
        assert_eq!(draw(5, 9, 1), vec![0, 1, 2, 3, 4], "at most every index");
    }

    #[test]
    fn bad_settings_name_their_key() {
        let e = DaggerConfig { beta: 1.5, ..DaggerConfig::default() }.validate("dagger.").unwrap_err();
        assert!(e.to_string().contains("dagger.beta = 1.5"), "{e}");
        let e = DaggerConfig { episodes: 0, ..DaggerConfig::default() }.validate("dagger.").unwrap_err();
        assert!(e.to_string().contains("dagger.episodes"), "{e}");
        let e = DaggerConfig { beta: f64::NAN, ..DaggerConfig::default() }.validate("").unwrap_err();
        assert!(e.to_string().contains("beta = NaN"), "{e}");
        assert!(DaggerConfig { rounds: 0, episodes: 0, ..DaggerConfig::default() }.validate("").is_ok());
    }
}
