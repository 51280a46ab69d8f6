//! The rollout engine: many test trajectories stepped together, the policy called once per
//! step on the batch of trajectories still running.

use pgvl_world::World;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of evaluation.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The world rejected a state or action.
    #[error(transparent)]
    World(#[from] pgvl_world::WorldError),
    /// The policy returned the wrong number of values.
    #[error("the policy returned {got} action values for {rows} rows of {du}")]
    PolicyShape {
        /// Values returned.
        got: usize,
        /// Rows asked for.
        rows: usize,
        /// Action length.
        du: usize,
    },
    /// A rollout setting is unusable.
    #[error("{field} = {value}: {expected}")]
    InvalidConfig {
        /// The key.
        field: String,
        /// The value found.
        value: String,
        /// What would have been accepted.
        expected: String,
    },
}

/// A policy to evaluate: actions for a batch of states. `images` holds one rendered
/// observation per row (`[B * H * W]`) when [`Policy::needs_images`] is true, else is empty.
pub trait Policy {
    /// Whether `act` needs the rendered images.
    fn needs_images(&self) -> bool;
    /// Actions `[B * du]` for robot states `x` `[B * dx]`, environment states `y` `[B * dy]`
    /// (for policies that may see them) and images.
    fn act(&self, x: &[f32], y: &[f32], images: &[u8]) -> Vec<f32>;
}

/// One test trajectory: its start, environment and the expert's states and actions.
#[derive(Debug, Clone, PartialEq)]
pub struct TestTrajectory {
    /// The environment state y (constant over the trajectory).
    pub y: Vec<f32>,
    /// Ground-truth states x*_0..x*_T, `[(T + 1) * dx]`.
    pub states: Vec<f32>,
    /// Ground-truth actions u*_0..u*_{T-1}, `[T * du]`.
    pub actions: Vec<f32>,
}

impl TestTrajectory {
    /// The ground-truth length T.
    pub fn len(&self, du: usize) -> usize {
        self.actions.len() / du
    }

    /// Whether T = 0.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The trajectories of a dataset split's columns: states `x` `[N * dx]`, actions `u`
    /// `[N * du]`, environment states `y` `[N * dy]`, episode boundaries `offsets` `[E + 1]`
    /// (rising strictly from 0 to N). An episode's final state x*_T is x*_{T-1} + u*_{T-1},
    /// the state its last action leads to, where actions are displacements of x (`du == dx`,
    /// as in pgvl's worlds); otherwise it is x*_{T-1}.
    pub fn from_columns(
        (x, u, y): (&[f32], &[f32], &[f32]),
        (dx, du, dy): (usize, usize, usize),
        offsets: &[usize],
    ) -> Vec<Self> {
        offsets
            .windows(2)
            .map(|w| {
                let (s, e) = (w[0], w[1]);
                let mut states = x[s * dx..e * dx].to_vec();
                let displacement = |d: usize| if du == dx { u[(e - 1) * du + d] } else { 0.0 };
                states.extend((0..dx).map(|d| x[(e - 1) * dx + d] + displacement(d)));
                Self { y: y[s * dy..(s + 1) * dy].to_vec(), states, actions: u[s * du..e * du].to_vec() }
            })
            .collect()
    }
}

/// Rollout settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RolloutConfig {
    /// The fixed horizon H; 0 means "longest test trajectory + 10".
    pub horizon: usize,
    /// Trajectories stepped together per policy call.
    pub batch: usize,
}

impl Default for RolloutConfig {
    fn default() -> Self {
        Self { horizon: 0, batch: 512 }
    }
}

/// One policy rollout: the visited states `x_0..x_L` and chosen actions `u_0..u_{L-1}`.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// States, `[(L + 1) * dx]`.
    pub states: Vec<f32>,
    /// Actions, `[L * du]`.
    pub actions: Vec<f32>,
    /// Steps whose motion touched an obstacle ([`pgvl_world::Step::collided`]).
    pub collisions: usize,
}

/// What a rollout does to a policy's actions before the world takes them: in a world of
/// discrete actions each value (a regression head's output, say) is rounded to the nearest of -1,
/// 0, 1 (a value that is not finite becomes 0); continuous actions pass unchanged.
pub fn sanitise(u: &mut [f32], discrete: bool) {
    if discrete {
        for v in u {
            *v = if v.is_finite() { v.round().clamp(-1.0, 1.0) } else { 0.0 };
        }
    }
}

/// Rolls `policy` out from the start of every trajectory for `length(i)` steps. Deterministic:
/// the worlds are deterministic and the policy is called on fixed batches.
pub fn rollout_all<W: World>(
    world: &W,
    policy: &dyn Policy,
    tests: &[TestTrajectory],
    length: &dyn Fn(usize) -> usize,
    cfg: &RolloutConfig,
) -> Result<Vec<Rollout>, EvalError> {
    let spec = world.spec();
    let (dx, dy, du, hw) = (spec.state_dim, spec.env_dim, spec.action_dim, spec.image_len());
    let mut out = Vec::with_capacity(tests.len());
    for (chunk_start, chunk) in
        tests.chunks(cfg.batch.max(1)).enumerate().map(|(i, c)| (i * cfg.batch.max(1), c))
    {
        let mut worlds: Vec<W> = Vec::with_capacity(chunk.len());
        let mut rollouts: Vec<Rollout> = Vec::with_capacity(chunk.len());
        for t in chunk {
            let mut w = world.clone();
            w.set_state(&t.states[..dx], &t.y)?;
            rollouts.push(Rollout { states: t.states[..dx].to_vec(), actions: Vec::new(), collisions: 0 });
            worlds.push(w);
        }
        let lengths: Vec<usize> = (0..chunk.len()).map(|i| length(chunk_start + i)).collect();
        let steps = lengths.iter().copied().max().unwrap_or(0);
        let mut images = Vec::new();
        for step in 0..steps {
            let live: Vec<usize> = (0..chunk.len()).filter(|&i| lengths[i] > step).collect();
            let mut xs = Vec::with_capacity(live.len() * dx);
            let mut ys = Vec::with_capacity(live.len() * dy);
            for &i in &live {
                xs.extend(worlds[i].x());
                ys.extend_from_slice(&chunk[i].y);
            }
            images.clear();
            if policy.needs_images() {
                images.resize(live.len() * hw, 0);
                for (k, &i) in live.iter().enumerate() {
                    worlds[i].render(&mut images[k * hw..(k + 1) * hw])?;
                }
            }
            let mut u = policy.act(&xs, &ys, &images);
            if u.len() != live.len() * du {
                return Err(EvalError::PolicyShape { got: u.len(), rows: live.len(), du });
            }
            sanitise(&mut u, spec.discrete_actions);
            for (k, &i) in live.iter().enumerate() {
                let a = &u[k * du..(k + 1) * du];
                let s = worlds[i].step(a)?;
                rollouts[i].actions.extend_from_slice(a);
                rollouts[i].states.extend(s.x);
                rollouts[i].collisions += usize::from(s.collided);
            }
        }
        out.extend(rollouts);
    }
    Ok(out)
}
