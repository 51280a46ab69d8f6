//! Eq. 1: π_mp cloned from the planner's trajectories.

use super::*;

/// Settings of Eq. 1's stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyTrainConfig {
    /// π_mp's architecture.
    pub policy: PolicyConfig,
    /// Optimisation.
    pub fit: FitConfig,
}

impl Default for PolicyTrainConfig {
    fn default() -> Self {
        Self {
            policy: PolicyConfig::default(),
            fit: FitConfig { epochs: 30, batch_size: 256, ..FitConfig::default() },
        }
    }
}

impl PolicyTrainConfig {
    /// Checks what can be checked without data (layer widths, optimisation), naming keys under
    /// `prefix` (`""` for `pgvl train policy`, `"policy."` inside `pgvl reproduce`'s config).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        self.fit.validate(&format!("{prefix}fit"))?;
        check_widths(&format!("{prefix}policy.hidden"), &self.policy.hidden)?;
        check_widths(&format!("{prefix}policy.obstacles.hidden"), &self.policy.obstacles.hidden)
    }
}

struct PolicyTask<'a> {
    set: &'a EpisodeSet,
    rows: [Vec<usize>; 2],
    norm: &'a Normalization,
    actions: Actions,
}

impl PolicyTask<'_> {
    fn batch(&self, part: Part, rows: &[usize], device: &Device) -> (Tensor<2>, Vec<f32>) {
        let ids: Vec<usize> = rows.iter().map(|&r| self.rows[part as usize][r]).collect();
        let (dx, dy, du) = (self.set.dx, self.set.dy, self.set.du);
        let x = gather(&self.set.x, dx, &ids, &self.norm.x);
        let y = gather(&self.set.y, dy, &ids, &self.norm.y);
        let mut xy = Vec::with_capacity(ids.len() * (dx + dy));
        for i in 0..ids.len() {
            xy.extend_from_slice(&x[i * dx..(i + 1) * dx]);
            xy.extend_from_slice(&y[i * dy..(i + 1) * dy]);
        }
        let u = ids.iter().flat_map(|&r| self.set.u[r * du..(r + 1) * du].iter().copied()).collect();
        (tensor2(xy, ids.len(), dx + dy, device), u)
    }
}

impl Task<PolicyNet> for PolicyTask<'_> {
    fn rows(&self, part: Part) -> usize {
        self.rows[part as usize].len()
    }
    fn loss(&self, model: &PolicyNet, part: Part, rows: &[usize], device: &Device) -> Tensor<1> {
        let (xy, u) = self.batch(part, rows, device);
        self.actions.loss(model.forward(xy), &u, device)
    }
    fn correct(&self, model: &PolicyNet, part: Part, rows: &[usize], device: &Device) -> Option<usize> {
        let (xy, u) = self.batch(part, rows, device);
        self.actions.correct(model.forward(xy), &u)
    }
}

/// Eq. 1: trains π_mp(x, y) → u on the planner dataset into the checkpoint folder `out.dir`.
pub fn train_policy(plan: &EpisodeSet, cfg: &PolicyTrainConfig, out: StageDir<'_>) -> Result<Checkpoint> {
    cfg.validate("")?;
    check_head(&cfg.policy, plan.du, plan.discrete_actions, "policy.head")?;
    let slots = if cfg.policy.obstacles.enabled() {
        plan.slot_layout("policy.obstacles")?
    } else {
        SlotLayout::default()
    };
    let cost = Cost::policy_net(&cfg.policy, plan.dx, plan.dy, plan.du, slots);
    check_fits("π_mp", "policy.hidden, fit.batch_size", cost.train_bytes(cfg.fit.batch_size))?;
    let device = crate::device();
    let (train, val) = plan.split_by_episode(cfg.fit.val_fraction, cfg.fit.seed);
    let norm = Normalization {
        x: Stats::of(&plan.x, plan.dx, &train),
        y: if cfg.policy.obstacles.enabled() {
            Stats::of_slots(&plan.y, plan.dy, &train, slots)
        } else {
            Stats::of(&plan.y, plan.dy, &train)
        },
        u: action_stats(cfg.policy.head, &plan.u, plan.du, &train),
    };
    let config = CheckpointConfig::new(
        &plan.world,
        &plan.world_config,
        Dims { dx: plan.dx, du: plan.du, dy: plan.dy, h: 0, w: 0, slots },
        Architecture::Policy { policy: cfg.policy.clone() },
        to_json(cfg),
        &plan.path,
    );
    let stage = Stage::begin(out, &config, &norm)?;
    let mut rng = SplitMix64::new(derive_seed(cfg.fit.seed, 101));
    let model = PolicyNet::new(&cfg.policy, plan.dx, plan.dy, plan.du, slots, &mut rng, &device)?;
    let task = PolicyTask {
        set: plan,
        rows: [train, val],
        norm: &norm,
        actions: Actions::new(&cfg.policy, plan.du, norm.u.clone(), plan.discrete_actions),
    };
    let saver =
        NamedSaver { device: device.clone(), meta: weight_meta(CheckpointKind::Policy), refreeze: false };
    stage.fit("policy", model, &task, &saver, &cfg.fit, &device)?;
    stage.finish()
}

/// π_mp's task on given training rows (benchmark).
pub(crate) fn bench_policy_task<'a>(
    set: &'a EpisodeSet,
    rows: Vec<usize>,
    norm: &'a Normalization,
    actions: Actions,
) -> impl Task<PolicyNet> + 'a {
    PolicyTask { set, rows: [rows, vec![]], norm, actions }
}
