//! Examples of pgvl used as a library, one file each beside this one:
//!
//! - `line.rs` (the module [`line`]): a world defined outside pgvl's crates, as a plug-in, and
//!   `pgvl_line.rs`, the `pgvl` command line with it registered (`cargo run -p pgvl-examples
//!   --bin pgvl-line -- worlds`).
//! - `grid_policy.rs`: the grid's planner datasets generated, π_mp (Eq. 1) trained on them and
//!   rolled out from the test split, with the paper's metrics
//!   (`cargo run --release -p pgvl-examples --example grid_policy`).

pub mod line;
