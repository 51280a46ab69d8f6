//! The paper's Tables II and III, column by column, and the one rule that says whether a run (or
//! the mean of several seeds) meets a row: every figure the paper prints for the method, each
//! compared at the precision the paper prints it.

use pgvl_eval::MethodSummary;

use super::results::metric;

use crate::settings::PaperTable;

/// Which way a metric improves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Better {
    /// Larger is better (accuracy, success).
    Higher,
    /// Smaller is better (losses, deviations).
    Lower,
}

/// The precision a figure is compared (and ours printed) at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Precision {
    /// Rounded to this many decimals.
    Decimals(usize),
    /// Rounded to two significant digits (the paper's `2.5e-2`).
    TwoSignificant,
}

impl Precision {
    /// `v` rounded to the precision; values compared after this are compared as printed.
    fn round(self, v: f64) -> f64 {
        match self {
            Precision::Decimals(n) => (v * 10f64.powi(n as i32)).round(),
            Precision::TwoSignificant => format!("{v:.1e}").parse::<f64>().unwrap_or(v),
        }
    }

    /// The value rounded back to its own scale (the paper's figure as a comparable number).
    fn scaled(self, v: f64) -> f64 {
        match self {
            Precision::Decimals(n) => (v * 10f64.powi(n as i32)).round(),
            Precision::TwoSignificant => v,
        }
    }

    /// `v` printed at the precision.
    pub(super) fn show(self, v: f64) -> String {
        match self {
            Precision::Decimals(n) => format!("{v:.n$}"),
            Precision::TwoSignificant => format!("{v:.2e}"),
        }
    }
}

/// One column of a paper table.
#[derive(Debug, Clone, Copy)]
pub(super) struct Column {
    /// The metric's key, as in the seeds' `results.json` (`accuracy_pct`, ...).
    pub metric: &'static str,
    /// The column's name in the reports.
    pub label: &'static str,
    /// Which way it improves.
    pub better: Better,
    /// The precision the paper prints it at.
    pub precision: Precision,
}

const fn col(metric: &'static str, label: &'static str, better: Better, precision: Precision) -> Column {
    Column { metric, label, better, precision }
}

/// Table II's columns, in the paper's order.
pub(super) const COLUMNS_II: [Column; 6] = [
    col("accuracy_pct", "accuracy % avg", Better::Higher, Precision::Decimals(2)),
    col("accuracy_worst_pct", "accuracy % worst", Better::Higher, Precision::Decimals(0)),
    col("trajectory_error_avg", "trajectory loss", Better::Lower, Precision::TwoSignificant),
    col("goal_deviation_avg", "goal dev avg", Better::Lower, Precision::Decimals(4)),
    col("goal_deviation_worst", "goal dev worst", Better::Lower, Precision::Decimals(2)),
    col("success_pct", "success %", Better::Higher, Precision::Decimals(1)),
];

/// Table II (grid): per method, the figures in [`COLUMNS_II`]'s order.
pub(super) const TABLE_II: [(&str, [f64; 6]); 5] = [
    ("env_decoder", [99.38, 60.0, 4.0e-3, 2.5e-2, 1.0, 96.0]),
    ("latent_y", [88.64, 0.0, 2.5e-1, 9.0e-1, 24.5, 60.8]),
    ("finetune_y", [99.18, 60.0, 1.2e-2, 1.6e-2, 1.0, 97.6]),
    ("latent_xy", [95.84, 0.0, 7.7e-2, 1.2e-1, 1.5, 79.2]),
    ("finetune_xy", [99.06, 0.0, 1.3e-2, 1.3e-2, 1.0, 98.6]),
];

/// Table III's columns, in the paper's order.
pub(super) const COLUMNS_III: [Column; 5] = [
    col("goal_deviation_avg", "goal loss avg", Better::Lower, Precision::TwoSignificant),
    col("goal_deviation_worst", "goal loss worst", Better::Lower, Precision::TwoSignificant),
    col("trajectory_error_avg", "trajectory loss", Better::Lower, Precision::TwoSignificant),
    col("policy_error_avg", "policy loss", Better::Lower, Precision::TwoSignificant),
    col("success_pct", "success %", Better::Higher, Precision::Decimals(0)),
];

/// Table III (reacher): per method, the figures in [`COLUMNS_III`]'s order.
pub(super) const TABLE_III: [(&str, [f64; 5]); 3] = [
    ("image_bc", [3.0e-2, 8.3e-2, 6.1e-2, 9.2e-3, 100.0]),
    ("e2e_y", [5.1e-3, 2.1e-2, 5.5e-2, 9.3e-3, 100.0]),
    ("e2e_xy", [1.6e-2, 3.1e-2, 7.9e-2, 1.2e-2, 100.0]),
];

/// The columns of `table`.
pub(super) fn columns(table: PaperTable) -> &'static [Column] {
    match table {
        PaperTable::II => &COLUMNS_II,
        PaperTable::III => &COLUMNS_III,
    }
}

/// The paper's row for `name` in `table`: each column with its figure; None where the paper does
/// not report the method.
pub(super) fn row(table: PaperTable, name: &str) -> Option<Vec<(Column, f64)>> {
    let figures: &[f64] = match table {
        PaperTable::II => &TABLE_II.iter().find(|p| p.0 == name)?.1,
        PaperTable::III => &TABLE_III.iter().find(|p| p.0 == name)?.1,
    };
    Some(columns(table).iter().copied().zip(figures.iter().copied()).collect())
}

/// The paper's figure for `name`'s `metric` in `table`.
pub(super) fn figure(table: PaperTable, name: &str, metric: &str) -> Option<f64> {
    row(table, name)?.into_iter().find(|(c, _)| c.metric == metric).map(|(_, v)| v)
}

/// Whether `ours` meets the paper's `theirs` in column `c`: as good or better once both are
/// rounded to the paper's precision.
pub(super) fn meets(c: &Column, ours: f64, theirs: f64) -> bool {
    let (a, b) = (c.precision.round(ours), c.precision.scaled(theirs));
    match c.better {
        Better::Higher => a >= b,
        Better::Lower => a <= b,
    }
}

/// The columns of the paper's row for `name` that `value` (a metric's value by key) falls short
/// of, each with our value (None: missing, which is short) and the paper's figure; empty when the
/// row is met, None where the paper does not report the method.
pub(super) fn shortfalls(
    table: PaperTable,
    name: &str,
    value: impl Fn(&str) -> Option<f64>,
) -> Option<Vec<(Column, Option<f64>, f64)>> {
    let row = row(table, name)?;
    Some(
        row.into_iter()
            .filter_map(|(c, theirs)| match value(c.metric) {
                Some(ours) if meets(&c, ours, theirs) => None,
                ours => Some((c, ours, theirs)),
            })
            .collect(),
    )
}

/// One shortfall as `label ours < theirs` (`>` where lower is better).
pub(super) fn describe(c: &Column, ours: Option<f64>, theirs: f64) -> String {
    let sign = if c.better == Better::Higher { "<" } else { ">" };
    match ours {
        Some(ours) => format!("{} {} {sign} {theirs}", c.label, c.precision.show(ours)),
        None => format!("{} missing (paper {theirs})", c.label),
    }
}

/// How one run's method compares with its row of `table`: `meets`, the figures that fall short,
/// or `-` for a method the paper does not report.
pub(super) fn versus(table: PaperTable, m: &MethodSummary) -> String {
    match shortfalls(table, &m.name, |k| metric(m, k)) {
        None => "-".into(),
        Some(short) if short.is_empty() => "meets".into(),
        Some(short) => {
            let short: Vec<String> =
                short.iter().map(|(c, ours, theirs)| describe(c, *ours, *theirs)).collect();
            format!("**short**: {}", short.join(", "))
        }
    }
}

#[cfg(test)]
mod tests {
    use pgvl_eval::RolloutKind;

    use super::*;

    fn grid(name: &str, acc: (f64, f64), traj: f64, dev: (f64, f64), success: f64) -> MethodSummary {
        MethodSummary {
            name: name.into(),
            rollout: RolloutKind::Exact,
            success_rate: success,
            goal_deviation_avg: dev.0,
            goal_deviation_worst: dev.1,
            trajectory_error_avg: traj,
            policy_error_avg: 0.0,
            policy_accuracy_avg: Some(acc.0),
            policy_accuracy_worst: Some(acc.1),
            collision_rate: 0.0,
            clean_success_rate: None,
            hand_error_avg: None,
            hand_error_worst: None,
            path_ratio_avg: None,
            steps_to_goal_avg: None,
        }
    }

    #[test]
    fn every_column_of_table_ii_is_held_against_the_paper() {
        // Finetune/y in the paper: 99.18 % / 60 / 1.2e-2 / 0.016 / 1.0 / 97.6 %.
        let t = PaperTable::II;
        assert_eq!(versus(t, &grid("finetune_y", (0.9918, 0.6), 0.012, (0.016, 1.0), 0.976)), "meets");
        assert_eq!(versus(t, &grid("finetune_y", (0.995, 0.8), 0.0118, (0.002, 1.0), 0.998)), "meets");
        assert_eq!(
            versus(t, &grid("finetune_y", (0.9917, 0.5), 0.0126, (0.02, 1.41), 0.975)),
            "**short**: accuracy % avg 99.17 < 99.18, accuracy % worst 50 < 60, trajectory loss 1.26e-2 > 0.012, \
             goal dev avg 0.0200 > 0.016, goal dev worst 1.41 > 1, success % 97.5 < 97.6"
        );
        // The worst accuracy alone is enough to miss the row.
        assert_eq!(
            versus(t, &grid("env_decoder", (0.995, 0.5), 0.002, (0.01, 1.0), 0.99)),
            "**short**: accuracy % worst 50 < 60"
        );
        assert_eq!(versus(t, &grid("image_bc", (0.5, 0.0), 9.0, (9.0, 9.0), 0.1)), "-");
    }

    #[test]
    fn table_iii_compares_losses_at_two_digits_and_success_in_whole_percent() {
        let t = PaperTable::III;
        let mut m = grid("e2e_xy", (0.0, 0.0), 0.079, (0.0164, 0.031), 0.996);
        (m.policy_accuracy_avg, m.policy_accuracy_worst, m.policy_error_avg) = (None, None, 0.012);
        assert_eq!(versus(t, &m), "meets", "0.0164 prints as 1.6e-2, 99.6 % as 100 %");
        m.goal_deviation_worst = 0.0316;
        m.success_rate = 0.994;
        assert_eq!(versus(t, &m), "**short**: goal loss worst 3.16e-2 > 0.031, success % 99 < 100");
    }

    #[test]
    fn each_table_names_its_figures_and_columns_once() {
        assert_eq!(figure(PaperTable::II, "env_decoder", "accuracy_worst_pct"), Some(60.0));
        assert_eq!(figure(PaperTable::II, "latent_xy", "trajectory_error_avg"), Some(0.077));
        assert_eq!(figure(PaperTable::III, "e2e_y", "policy_error_avg"), Some(0.0093));
        assert_eq!(figure(PaperTable::III, "pi_mp", "success_pct"), None);
        let m = grid("x", (0.5, 0.25), 0.0, (0.0, 0.0), 1.0);
        for c in COLUMNS_II.iter().chain(&COLUMNS_III) {
            assert!(metric(&m, c.metric).is_some(), "{} has a value", c.metric);
        }
    }
}
