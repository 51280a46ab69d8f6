//! Rollouts and metrics (paper Section III): a trained policy is run in the world from every
//! test trajectory's start, for exactly the ground-truth length T and for a fixed horizon
//! H > every T, and scored with goal deviation, trajectory error, policy error, policy accuracy
//! and success rate.
//!
//! The policy is anything that implements [`Policy`]; this crate knows nothing of networks, so
//! it builds and tests without the DL framework.

mod anim;
mod metrics;
mod plot;
mod rollout;

pub use anim::rollout_gif;
pub use metrics::{
    MethodSummary, RolloutKind, TrajectoryMetrics, arrival, clean_success_rate, end_states, summarise,
    trajectory_metrics,
};
pub use plot::{BandSeries, band_plot_svg, box_plot_log_svg, box_plot_svg, line_plot_svg, svg_to_png};
pub use rollout::{EvalError, Policy, Rollout, RolloutConfig, TestTrajectory, rollout_all, sanitise};
