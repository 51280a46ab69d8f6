//! Motion planners that act as the expert of the paper's planner dataset `D_plan`
//! (Section II-A). Planners work on the low-dimensional world only (robot state, goal,
//! obstacles) and know nothing of images or learning.

mod greedy;

pub use greedy::GreedyGridPlanner;
