//! The paper's metrics (Section III; `docs/metrics.md`), per trajectory and per method.

use serde::{Deserialize, Serialize};

use crate::{Rollout, TestTrajectory};

/// Which rollout length a summary is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RolloutKind {
    /// Exactly the ground-truth length T: how well the policy mimics the expert.
    Exact,
    /// The fixed horizon H > every T: whether the agent stays at the goal once there.
    Horizon,
}

impl RolloutKind {
    /// Its name in reports and files: `exact` or `horizon`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Horizon => "horizon",
        }
    }
}

/// The metrics of one rollout against its ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryMetrics {
    /// ‖x_end − x*_T‖₂ at the rollout's end.
    pub goal_deviation: f64,
    /// Mean over t = 0..=T of ‖x_t − x*_t‖² (the rollout's first T steps).
    pub trajectory_error: f64,
    /// Mean over t < T of ‖u_t − u*_t‖².
    pub policy_error: f64,
    /// Share of the first T steps whose action equals u*_t in every component (discrete worlds).
    pub policy_accuracy: Option<f64>,
    /// goal_deviation ≤ the success threshold.
    pub success: bool,
    /// Whether any step of the rollout touched an obstacle.
    #[serde(default)]
    pub collided: bool,
    /// The hand's distance (metres) at the rollout's end from where it is at `x*_T`, in worlds
    /// that have one ([`pgvl_world::World::hand_distance`]); set by the caller, who has the world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_error: Option<f64>,
    /// The rollout's path length over the expert's, both summed step lengths in x's space, the
    /// rollout's up to its arrival ([`arrival`]); in worlds with a hand, set by the caller.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_ratio: Option<f64>,
    /// The steps the rollout took to arrive ([`arrival`]); absent when it never arrived or where
    /// `path_ratio` is absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps_to_goal: Option<usize>,
}

/// The rollout's arrival: the first step `t` at which `x_t` is within `threshold` of the
/// ground truth's `x*_T` (`None` if none is), and the rollout's path length up to that state
/// (its whole path when it never arrives) over the ground truth's (`None` when the ground truth
/// does not move).
pub fn arrival(
    rollout: &Rollout,
    truth: &TestTrajectory,
    dx: usize,
    du: usize,
    threshold: f64,
) -> (Option<usize>, Option<f64>) {
    let (_, goal) = end_states(rollout, truth, dx, du);
    let states: Vec<&[f32]> = rollout.states.chunks_exact(dx).collect();
    let steps = states.iter().position(|s| sq_dist(s, goal).sqrt() <= threshold);
    let length = |s: &[&[f32]]| s.windows(2).map(|w| sq_dist(w[0], w[1]).sqrt()).sum::<f64>();
    let walked = length(&states[..steps.map_or(states.len(), |t| t + 1)]);
    let truth_states: Vec<&[f32]> = truth.states.chunks_exact(dx).take(truth.len(du) + 1).collect();
    let planned = length(&truth_states);
    (steps, (planned > 1e-9).then(|| walked / planned))
}

/// The rollout's last state and the ground truth's `x*_T` (`dx`-long states, `du`-long actions).
pub fn end_states<'a>(
    rollout: &'a Rollout,
    truth: &'a TestTrajectory,
    dx: usize,
    du: usize,
) -> (&'a [f32], &'a [f32]) {
    let t_len = truth.len(du);
    let n_states = rollout.states.len() / dx;
    (&rollout.states[(n_states - 1) * dx..], &truth.states[t_len * dx..(t_len + 1) * dx])
}

fn sq_dist(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (f64::from(*p) - f64::from(*q)).powi(2)).sum()
}

/// Scores `rollout` against `truth` (`dx`-long states, `du`-long actions). `discrete` adds the
/// policy accuracy; `threshold` decides success.
pub fn trajectory_metrics(
    rollout: &Rollout,
    truth: &TestTrajectory,
    dx: usize,
    du: usize,
    discrete: bool,
    threshold: f64,
) -> TrajectoryMetrics {
    let t_len = truth.len(du);
    let n_states = rollout.states.len() / dx;
    let (end, goal) = end_states(rollout, truth, dx, du);
    let goal_deviation = sq_dist(end, goal).sqrt();
    let compared = (t_len + 1).min(n_states);
    let trajectory_error = (0..compared)
        .map(|t| sq_dist(&rollout.states[t * dx..(t + 1) * dx], &truth.states[t * dx..(t + 1) * dx]))
        .sum::<f64>()
        / compared.max(1) as f64;
    let acted = t_len.min(rollout.actions.len() / du);
    let pairs =
        (0..acted).map(|t| (&rollout.actions[t * du..(t + 1) * du], &truth.actions[t * du..(t + 1) * du]));
    let policy_error = pairs.clone().map(|(a, b)| sq_dist(a, b)).sum::<f64>() / acted.max(1) as f64;
    let policy_accuracy =
        discrete.then(|| pairs.filter(|(a, b)| a == b).count() as f64 / t_len.max(1) as f64);
    TrajectoryMetrics {
        goal_deviation,
        trajectory_error,
        policy_error,
        policy_accuracy,
        success: goal_deviation <= threshold,
        collided: rollout.collisions > 0,
        hand_error: None,
        path_ratio: None,
        steps_to_goal: None,
    }
}

/// A method's metrics over the test set for one rollout length (the schema of `results.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// The method's name (`pi_mp`, `finetune_y`, ...).
    pub name: String,
    /// Which rollout length.
    pub rollout: RolloutKind,
    /// Share of trajectories that ended within the threshold of the goal, in [0, 1].
    pub success_rate: f64,
    /// Mean goal deviation.
    pub goal_deviation_avg: f64,
    /// Largest goal deviation.
    pub goal_deviation_worst: f64,
    /// Mean trajectory error.
    pub trajectory_error_avg: f64,
    /// Mean policy error.
    pub policy_error_avg: f64,
    /// Mean policy accuracy, in [0, 1] (None for continuous actions).
    pub policy_accuracy_avg: Option<f64>,
    /// Lowest policy accuracy.
    pub policy_accuracy_worst: Option<f64>,
    /// Share of rollouts whose path touched an obstacle, in [0, 1] (0 without obstacles).
    #[serde(default)]
    pub collision_rate: f64,
    /// Share of rollouts that reached the goal without touching an obstacle (or, on the Panda,
    /// the arm itself), in [0, 1]: in worlds with obstacles only (set by the evaluation, which
    /// knows the world; None from [`summarise`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clean_success_rate: Option<f64>,
    /// Mean hand error (metres), in worlds with a hand ([`TrajectoryMetrics::hand_error`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_error_avg: Option<f64>,
    /// Largest hand error (metres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_error_worst: Option<f64>,
    /// Mean path length over the expert's ([`TrajectoryMetrics::path_ratio`]), where every
    /// trajectory has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_ratio_avg: Option<f64>,
    /// Mean steps to the goal over the rollouts that arrived ([`TrajectoryMetrics::steps_to_goal`]),
    /// where the path ratio is given and some rollout arrived.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps_to_goal_avg: Option<f64>,
}

/// The share of `per` that reached the goal without a collision ([`MethodSummary::clean_success_rate`]).
pub fn clean_success_rate(per: &[TrajectoryMetrics]) -> f64 {
    per.iter().filter(|m| m.success && !m.collided).count() as f64 / per.len().max(1) as f64
}

/// Averages and worst cases of per-trajectory metrics.
pub fn summarise(name: &str, rollout: RolloutKind, per: &[TrajectoryMetrics]) -> MethodSummary {
    let n = per.len().max(1) as f64;
    let mean = |f: &dyn Fn(&TrajectoryMetrics) -> f64| per.iter().map(f).sum::<f64>() / n;
    let acc: Vec<f64> = per.iter().filter_map(|m| m.policy_accuracy).collect();
    // Only when every trajectory has one.
    let hands: Option<Vec<f64>> =
        per.iter().map(|m| m.hand_error).collect::<Option<_>>().filter(|h: &Vec<f64>| !h.is_empty());
    let paths: Option<Vec<f64>> =
        per.iter().map(|m| m.path_ratio).collect::<Option<_>>().filter(|p: &Vec<f64>| !p.is_empty());
    let steps: Vec<f64> = per.iter().filter_map(|m| m.steps_to_goal).map(|t| t as f64).collect();
    let arrived = (!steps.is_empty()).then(|| steps.iter().sum::<f64>() / steps.len() as f64);
    MethodSummary {
        name: name.into(),
        rollout,
        success_rate: per.iter().filter(|m| m.success).count() as f64 / n,
        goal_deviation_avg: mean(&|m| m.goal_deviation),
        goal_deviation_worst: per.iter().map(|m| m.goal_deviation).fold(0.0, f64::max),
        trajectory_error_avg: mean(&|m| m.trajectory_error),
        policy_error_avg: mean(&|m| m.policy_error),
        policy_accuracy_avg: (!acc.is_empty()).then(|| acc.iter().sum::<f64>() / acc.len() as f64),
        policy_accuracy_worst: acc.iter().copied().reduce(f64::min),
        collision_rate: per.iter().filter(|m| m.collided).count() as f64 / n,
        clean_success_rate: None,
        hand_error_avg: hands.as_ref().map(|h| h.iter().sum::<f64>() / n),
        hand_error_worst: hands.as_ref().map(|h| h.iter().copied().fold(0.0, f64::max)),
        path_ratio_avg: paths.as_ref().map(|p| p.iter().sum::<f64>() / n),
        steps_to_goal_avg: paths.as_ref().and(arrived),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3-step diagonal trajectory from (5, 5) to (8, 8).
    fn truth() -> TestTrajectory {
        TestTrajectory {
            y: vec![8.0, 8.0],
            states: vec![5.0, 5.0, 6.0, 6.0, 7.0, 7.0, 8.0, 8.0],
            actions: vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
        }
    }

    #[test]
    fn a_perfect_rollout_scores_perfectly() {
        let t = truth();
        let r = Rollout { states: t.states.clone(), actions: t.actions.clone(), collisions: 0 };
        let m = trajectory_metrics(&r, &t, 2, 2, true, 0.5);
        assert_eq!(
            m,
            TrajectoryMetrics {
                goal_deviation: 0.0,
                trajectory_error: 0.0,
                policy_error: 0.0,
                policy_accuracy: Some(1.0),
                success: true,
                collided: false,
                hand_error: None,
                path_ratio: None,
                steps_to_goal: None,
            }
        );
    }

    #[test]
    fn a_policy_that_never_moves_scores_the_start_to_goal_distance() {
        let t = truth();
        let r = Rollout { states: [5.0, 5.0].repeat(4), actions: vec![0.0; 6], collisions: 0 };
        let m = trajectory_metrics(&r, &t, 2, 2, true, 0.5);
        assert!((m.goal_deviation - 18f64.sqrt()).abs() < 1e-12, "{m:?}");
        // ‖x_t − x*_t‖² = 0, 2, 8, 18 for t = 0..3.
        assert!((m.trajectory_error - 28.0 / 4.0).abs() < 1e-12);
        assert!((m.policy_error - 2.0).abs() < 1e-12);
        assert_eq!((m.policy_accuracy, m.success), (Some(0.0), false));
    }

    #[test]
    fn a_one_step_off_policy_has_its_known_values() {
        // Stays put on the first step, then follows the diagonal: ends one diagonal cell short.
        let t = truth();
        let r = Rollout {
            states: vec![5.0, 5.0, 5.0, 5.0, 6.0, 6.0, 7.0, 7.0],
            actions: vec![0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
            collisions: 1,
        };
        let m = trajectory_metrics(&r, &t, 2, 2, true, 0.5);
        assert!((m.goal_deviation - 2f64.sqrt()).abs() < 1e-12);
        assert!((m.trajectory_error - 6.0 / 4.0).abs() < 1e-12); // 0 + 2 + 2 + 2
        assert!((m.policy_error - 2.0 / 3.0).abs() < 1e-12);
        assert!((m.policy_accuracy.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert!(!m.success && m.collided);
        let s = summarise(
            "x",
            RolloutKind::Exact,
            &[
                m.clone(),
                trajectory_metrics(
                    &Rollout { states: t.states.clone(), actions: t.actions.clone(), collisions: 0 },
                    &t,
                    2,
                    2,
                    true,
                    0.5,
                ),
            ],
        );
        assert_eq!((s.success_rate, s.collision_rate), (0.5, 0.5));
        assert!((s.goal_deviation_worst - 2f64.sqrt()).abs() < 1e-12);
        assert!((s.policy_accuracy_worst.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!((s.hand_error_avg, s.hand_error_worst), (None, None));
        // Hand errors are averaged when every trajectory has one, and left out otherwise.
        let hand = |e: Option<f64>| TrajectoryMetrics { hand_error: e, ..m.clone() };
        let s = summarise("x", RolloutKind::Exact, &[hand(Some(0.01)), hand(Some(0.03))]);
        assert!((s.hand_error_avg.unwrap() - 0.02).abs() < 1e-12 && s.hand_error_worst == Some(0.03));
        let s = summarise("x", RolloutKind::Exact, &[hand(Some(0.01)), hand(None)]);
        assert_eq!(s.hand_error_avg, None);
    }

    #[test]
    fn arrival_counts_the_steps_and_the_path_to_the_goal() {
        let t = truth(); // 3 diagonal steps: a path of 3·√2
        let on = Rollout { states: t.states.clone(), actions: t.actions.clone(), collisions: 0 };
        let (steps, ratio) = arrival(&on, &t, 2, 2, 0.5);
        assert_eq!(steps, Some(3));
        assert!((ratio.unwrap() - 1.0).abs() < 1e-12);
        // Out along x to (8, 5), up to the goal (8, 8), then on past it: arrives at step 6
        // after a path of 6 against 3·√2; what it walks after arriving does not count.
        let mut states = vec![5.0, 5.0, 6.0, 5.0, 7.0, 5.0, 8.0, 5.0, 8.0, 6.0, 8.0, 7.0, 8.0, 8.0];
        states.extend([8.0, 9.0, 8.0, 10.0]);
        let detour = Rollout { states, actions: vec![0.0; 16], collisions: 0 };
        let (steps, ratio) = arrival(&detour, &t, 2, 2, 0.5);
        assert_eq!(steps, Some(6));
        assert!((ratio.unwrap() - 6.0 / (3.0 * 2f64.sqrt())).abs() < 1e-12);
        // Never arriving: no step, and the whole path.
        let short = Rollout { states: vec![5.0, 5.0, 6.0, 5.0], actions: vec![1.0, 0.0], collisions: 0 };
        let (steps, ratio) = arrival(&short, &t, 2, 2, 0.5);
        assert_eq!(steps, None);
        assert!((ratio.unwrap() - 1.0 / (3.0 * 2f64.sqrt())).abs() < 1e-12);
        // Summaries: the ratio where every trajectory has one, steps over those that arrived.
        let m = trajectory_metrics(&on, &t, 2, 2, true, 0.5);
        let with = |r: f64, s: Option<usize>| TrajectoryMetrics {
            path_ratio: Some(r),
            steps_to_goal: s,
            ..m.clone()
        };
        let s =
            summarise("x", RolloutKind::Horizon, &[with(1.0, Some(3)), with(2.0, None), with(1.5, Some(6))]);
        assert!((s.path_ratio_avg.unwrap() - 1.5).abs() < 1e-12);
        assert!((s.steps_to_goal_avg.unwrap() - 4.5).abs() < 1e-12);
        let s = summarise("x", RolloutKind::Horizon, std::slice::from_ref(&m));
        assert_eq!((s.path_ratio_avg, s.steps_to_goal_avg), (None, None));
    }

    #[test]
    fn a_horizon_rollout_scores_its_end_but_only_the_first_t_steps() {
        let t = truth();
        // Reaches the goal in 3 steps, then drifts one cell in 2 extra steps.
        let r = Rollout {
            states: vec![5.0, 5.0, 6.0, 6.0, 7.0, 7.0, 8.0, 8.0, 9.0, 8.0, 9.0, 8.0],
            actions: vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0],
            collisions: 0,
        };
        let m = trajectory_metrics(&r, &t, 2, 2, true, 0.5);
        assert_eq!(
            (m.goal_deviation, m.trajectory_error, m.policy_error, m.policy_accuracy),
            (1.0, 0.0, 0.0, Some(1.0))
        );
    }
}
