//! Examples of pgvl used as a library, one file each beside this one:
//!
//! - `grid_policy.rs`: the grid's planner datasets generated, π_mp (Eq. 1) trained on them and
//!   rolled out from the test split, with the paper's metrics
//!   (`cargo run --release -p pgvl-examples --example grid_policy`).
