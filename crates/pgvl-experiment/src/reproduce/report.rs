//! The report of `pgvl reproduce`: the paper's Tables II and III, `results.csv` and
//! `report.md`, each method set beside the paper's figures.

use super::paper;
use super::*;
use crate::settings::PaperTable;

/// The paper's figures for `name` in `table`, in its column order, or `-`.
fn paper_figures(table: PaperTable, name: &str) -> String {
    paper::row(table, name)
        .map(|r| r.iter().map(|(_, v)| v.to_string()).collect::<Vec<_>>().join(" / "))
        .unwrap_or_else(|| "-".into())
}

pub(super) fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map(|v| format!("{:.*}", digits, v * scale)).unwrap_or_else(|| "-".into())
}

/// Whether the methods carry the successes without a collision (worlds with obstacles).
fn has_clean(methods: &[&MethodSummary]) -> bool {
    methods.iter().any(|m| m.clean_success_rate.is_some())
}

/// Whether the methods carry the hand's error (a world with a hand: the Panda).
fn has_hand(methods: &[&MethodSummary]) -> bool {
    methods.iter().any(|m| m.hand_error_avg.is_some())
}

pub(super) fn csv(methods: &[MethodSummary]) -> String {
    let hand = has_hand(&methods.iter().collect::<Vec<_>>());
    let mut s = String::from(
        "name,rollout,success_rate,goal_deviation_avg,goal_deviation_worst,trajectory_error_avg,policy_error_avg,policy_accuracy_avg,policy_accuracy_worst,collision_rate",
    );
    let clean = has_clean(&methods.iter().collect::<Vec<_>>());
    s += if clean { ",clean_success_rate" } else { "" };
    s += if hand { ",hand_error_avg,hand_error_worst,path_ratio_avg,steps_to_goal_avg\n" } else { "\n" };
    for m in methods {
        let kind = m.rollout.name();
        let _ = write!(
            s,
            "{},{kind},{},{},{},{},{},{},{},{}",
            m.name,
            m.success_rate,
            m.goal_deviation_avg,
            m.goal_deviation_worst,
            m.trajectory_error_avg,
            m.policy_error_avg,
            opt(m.policy_accuracy_avg, 1.0, 6).replace('-', ""),
            opt(m.policy_accuracy_worst, 1.0, 6).replace('-', ""),
            m.collision_rate
        );
        let v = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
        if clean {
            let _ = write!(s, ",{}", v(m.clean_success_rate));
        }
        if hand {
            let _ = write!(
                s,
                ",{},{},{},{}",
                v(m.hand_error_avg),
                v(m.hand_error_worst),
                v(m.path_ratio_avg),
                v(m.steps_to_goal_avg)
            );
        }
        let _ = writeln!(s);
    }
    s
}

/// The reacher's table, shaped like the paper's Table III, with the collision rate.
/// `paper`: whether to compare with Table III (not for the reacher among obstacles).
/// In worlds with a hand ([`MethodSummary::hand_error_avg`]) four more columns: the hand's error
/// at the end, in centimetres, the path's length against the planner's and the steps to the goal.
pub(super) fn table_iii<'a>(s: &mut String, methods: impl Iterator<Item = &'a MethodSummary>, paper: bool) {
    let methods: Vec<&MethodSummary> = methods.collect();
    let hand = has_hand(&methods);
    let theirs = if paper {
        " paper: goal avg / worst / trajectory / policy / success % | vs paper (every figure) |"
    } else {
        ""
    };
    let clean = has_clean(&methods);
    let hand_head = if hand {
        " hand error avg (cm) | hand error worst (cm) | path / planner's | steps to goal |"
    } else {
        ""
    };
    let clean_head = if clean { " success without collision % |" } else { "" };
    let _ = writeln!(
        s,
        "| method | goal loss avg | goal loss worst | trajectory loss avg | policy loss avg | success % | collision % |{clean_head}{hand_head}{theirs}"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|{}{}{}",
        if clean { "---|" } else { "" },
        if hand { "---|---|---|---|" } else { "" },
        if paper { "---|---|" } else { "" }
    );
    for m in methods {
        let _ = write!(
            s,
            "| {} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {:.1} | {:.1} |",
            m.name,
            m.goal_deviation_avg,
            m.goal_deviation_worst,
            m.trajectory_error_avg,
            m.policy_error_avg,
            m.success_rate * 100.0,
            m.collision_rate * 100.0,
        );
        if clean {
            let _ = write!(s, " {} |", opt(m.clean_success_rate, 100.0, 1));
        }
        if hand {
            let _ = write!(
                s,
                " {} | {} | {} | {} |",
                opt(m.hand_error_avg, 100.0, 2),
                opt(m.hand_error_worst, 100.0, 2),
                opt(m.path_ratio_avg, 1.0, 2),
                opt(m.steps_to_goal_avg, 1.0, 1)
            );
        }
        if paper {
            let _ = write!(
                s,
                " {} | {} |",
                paper_figures(PaperTable::III, &m.name),
                paper::versus(PaperTable::III, m)
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s);
}

pub(super) fn report<D: WorldEntry>(
    r: &Results,
    cfg: &ReproduceConfig<D>,
    seconds: f64,
    jobs: usize,
    best: &str,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# pgvl reproduce {} ({:?} scale)\n", D::NAME, r.scale);
    let reused = r.stages.iter().filter(|s| s.reused).count();
    let splits = cfg.data.dataset().splits;
    let expert = match pgvl_data::Expert::<pgvl_world::AnyWorld>::name(&cfg.data.expert()) {
        "lattice" => "a cost-to-go on a joint-space lattice, descended from every state",
        "rrt-connect" => "RRT-Connect with shortcutting",
        "a-star" => "A* (eight-connected paths, no corner cutting)",
        other => other,
    };
    let paper = D::report_intro(expert);
    let _ = writeln!(
        s,
        "{paper}. {} planner and {} demonstration trajectories, {} autoencoder images, {} test trajectories. \
         This run took {seconds:.0} s of wall time{}; its stages' own times add up to {:.0} s (training {jobs} stages at a time{}).\n",
        splits.plan.episodes,
        splits.demo.episodes,
        splits.auto.images,
        splits.test.episodes,
        r.peak_memory_bytes
            .map(|b| format!(" and a peak of {:.0} MB of memory", b as f64 / 1e6))
            .unwrap_or_default(),
        r.stages.iter().map(|s| s.seconds).sum::<f64>(),
        if reused > 0 { format!("; {reused} stages reused from an earlier run") } else { String::new() }
    );
    for kind in [RolloutKind::Exact, RolloutKind::Horizon] {
        let title = if kind == RolloutKind::Exact {
            "exactly the ground-truth length T"
        } else {
            "the fixed horizon H"
        };
        let _ = writeln!(s, "## Rollouts of {title}\n");
        if D::CONTINUOUS {
            table_iii(
                &mut s,
                r.methods.iter().filter(|m| m.rollout == kind),
                D::PAPER == Some(PaperTable::III),
            );
            continue;
        }
        let paper = D::PAPER == Some(PaperTable::II);
        let theirs = if paper {
            " paper: accuracy % avg / worst / trajectory loss / goal dev avg / worst / success % | vs paper (every figure) |"
        } else {
            ""
        };
        let clean = has_clean(&r.methods.iter().collect::<Vec<_>>());
        let _ = writeln!(
            s,
            "| method | accuracy % avg | accuracy % worst | trajectory error avg | goal deviation avg | goal deviation worst | success % | collision % |{}{theirs}",
            if clean { " success without collision % |" } else { "" }
        );
        let _ = writeln!(
            s,
            "|---|---|---|---|---|---|---|---|{}{}",
            if clean { "---|" } else { "" },
            if paper { "---|---|" } else { "" }
        );
        for m in r.methods.iter().filter(|m| m.rollout == kind) {
            let _ = write!(
                s,
                "| {} | {} | {} | {:.4} | {:.4} | {:.2} | {:.1} | {:.1} |",
                m.name,
                opt(m.policy_accuracy_avg, 100.0, 2),
                opt(m.policy_accuracy_worst, 100.0, 1),
                m.trajectory_error_avg,
                m.goal_deviation_avg,
                m.goal_deviation_worst,
                m.success_rate * 100.0,
                m.collision_rate * 100.0,
            );
            if clean {
                let _ = write!(s, " {} |", opt(m.clean_success_rate, 100.0, 1));
            }
            if paper {
                let _ = write!(
                    s,
                    " {} | {} |",
                    paper_figures(PaperTable::II, &m.name),
                    paper::versus(PaperTable::II, m)
                );
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "The paper does not say which rollout length its table used; both are shown.\n");
    if !r.dagger.is_empty() {
        dagger_section(&mut s, r, cfg);
    }
    let _ = writeln!(s, "![goal deviation per method](goal_deviation.png)\n");
    if D::CONTINUOUS {
        let _ = writeln!(s, "![goal deviation per method, log scale](goal_deviation_log.png)\n");
    }
    let _ = writeln!(s, "![goal deviation per method, horizon](goal_deviation_horizon.png)\n");
    let _ = writeln!(s, "![training losses](loss_curves.png)\n");
    let _ = writeln!(
        s,
        "The best image policy by exact-length success, `{best}`, on its best and worst test trajectories \
         (fixed-horizon rollouts; planner's path in green, the policy's in red):\n\n\
         ![best rollout](rollout_best.gif) ![worst rollout](rollout_worst.gif)\n"
    );
    let _ = writeln!(s, "## Stages\n\n| stage | seconds | reused |\n|---|---|---|");
    for st in &r.stages {
        let _ = writeln!(s, "| {} | {:.1} | {} |", st.name, st.seconds, if st.reused { "yes" } else { "" });
    }
    let _ =
        writeln!(s, "\n## Config\n\n```json\n{}\n```", serde_json::to_string_pretty(cfg).unwrap_or_default());
    s
}

/// The DAgger section: what was run and one row per method and round.
fn dagger_section<D>(s: &mut String, r: &Results, cfg: &ReproduceConfig<D>) {
    let d = &cfg.dagger;
    let _ = writeln!(
        s,
        "## DAgger\n\n`{}_dagger` and `image_bc_dagger` start from `{}` and `image_bc` (round 0) and run {} rounds \
         of the same budget: in round r, {} rollouts of the last round's policy from starts and layouts of the \
         planner split, each step taking the expert's action with probability β^r (β = {}); the expert labels \
         every visited state, the world renders its image, and the method is trained afresh on the \
         demonstrations and everything gathered so far. `rollouts collided` is the share of a round's own \
         rollouts that touched an obstacle; the other columns score the round's policy on the test split.\n",
        d.variant.name().replace('/', "_"),
        d.variant.name().replace('/', "_"),
        d.rounds,
        d.episodes,
        d.beta
    );
    let _ = writeln!(
        s,
        "| method | round | rows | added | refused | rollouts collided % | success % exact | collision % exact | \
         success % horizon | collision % horizon | goal deviation avg horizon | seconds |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for m in &r.dagger {
        for round in &m.rounds {
            let of = |kind: RolloutKind| round.methods.iter().find(|x| x.rollout == kind);
            let cell = |kind: RolloutKind, f: fn(&MethodSummary) -> f64| {
                of(kind).map(|x| format!("{:.1}", f(x) * 100.0)).unwrap_or_else(|| "-".into())
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.1} | {} | {} | {} | {} | {} | {:.0} |",
                m.name,
                round.round,
                round.rows,
                round.added,
                round.refused,
                round.rollout_collision_rate * 100.0,
                cell(RolloutKind::Exact, |x| x.success_rate),
                cell(RolloutKind::Exact, |x| x.collision_rate),
                cell(RolloutKind::Horizon, |x| x.success_rate),
                cell(RolloutKind::Horizon, |x| x.collision_rate),
                of(RolloutKind::Horizon)
                    .map(|x| format!("{:.4}", x.goal_deviation_avg))
                    .unwrap_or_else(|| "-".into()),
                round.seconds
            );
        }
    }
    let _ = writeln!(s);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(name: &str, acc: f64, dev: f64, worst: f64, success: f64) -> MethodSummary {
        MethodSummary {
            name: name.into(),
            rollout: RolloutKind::Exact,
            success_rate: success,
            goal_deviation_avg: dev,
            goal_deviation_worst: worst,
            trajectory_error_avg: 0.0,
            policy_error_avg: 0.0,
            policy_accuracy_avg: Some(acc),
            policy_accuracy_worst: Some(0.0),
            collision_rate: 0.0,
            clean_success_rate: None,
            hand_error_avg: None,
            hand_error_worst: None,
            path_ratio_avg: None,
            steps_to_goal_avg: None,
        }
    }

    #[test]
    fn a_world_with_a_hand_gets_its_error_in_centimetres_its_path_and_obstacles_their_clean_successes() {
        let plain = summary("pi_mp", 0.0, 0.1, 0.2, 0.9);
        let with_hand = MethodSummary {
            hand_error_avg: Some(0.015),
            hand_error_worst: Some(0.04),
            path_ratio_avg: Some(1.234),
            steps_to_goal_avg: Some(31.25),
            clean_success_rate: Some(0.25),
            ..plain.clone()
        };
        let mut s = String::new();
        table_iii(&mut s, [&with_hand].into_iter(), false);
        assert!(
            s.contains(
                "| success without collision % | hand error avg (cm) | hand error worst (cm) | path / planner's | steps to goal |"
            ) && s.contains("| 25.0 | 1.50 | 4.00 | 1.23 | 31.2 |"),
            "{s}"
        );
        let mut s = String::new();
        table_iii(&mut s, [&plain].into_iter(), false);
        assert!(!s.contains("hand"), "{s}");
        assert!(
            csv(std::slice::from_ref(&with_hand))
                .lines()
                .next()
                .unwrap()
                .ends_with(",collision_rate,clean_success_rate,hand_error_avg,hand_error_worst,path_ratio_avg,steps_to_goal_avg")
        );
        assert!(!csv(std::slice::from_ref(&plain)).contains("hand"));
        assert!(!csv(&[plain]).contains("clean"));
    }
}
