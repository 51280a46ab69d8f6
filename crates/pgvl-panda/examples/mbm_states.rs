//! How many of MotionBenchMaker's Panda problems (as `scripts/mbm_to_json.py` converts VAMP's
//! copy of them) start and end in configurations that `PandaChecker` calls valid, per set: a
//! planner on the model cannot solve a problem whose start or goal it calls invalid.
//!
//! `cargo run --release -p pgvl-panda --example mbm_states -- MBM.json [OPENING]`, OPENING each
//! finger's distance from the middle (default 0.065 m, as the problems' requests hold them).

use pgvl_panda::PandaChecker;
use pgvl_plan::ValidityChecker;

#[path = "common/mbm.rs"]
mod mbm;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: mbm_states MBM.json [OPENING] (MBM.json from scripts/mbm_to_json.py)")?;
    let opening: f64 = std::env::args().nth(2).map_or(Ok(0.065), |a| a.parse())?;
    let file = mbm::read(&path)?;
    println!(
        "| set | problems | start valid | goal valid | start: limits / obstacle / itself | goal: limits / obstacle / itself |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, problems) in &file.sets {
        let (mut ok, mut why) = ([0usize; 2], [[0usize; 3]; 2]);
        for p in problems {
            let checker = PandaChecker::with_hand(&p.obstacles, 0.0, opening)?;
            for (k, q) in [p.start, p.goal].iter().enumerate() {
                if checker.is_valid(q) {
                    ok[k] += 1;
                } else {
                    let reasons = [
                        !pgvl_panda::kinematics::within_limits(q),
                        checker.hits_obstacle(q),
                        checker.hits_itself(q),
                    ];
                    for (w, r) in why[k].iter_mut().zip(reasons) {
                        *w += usize::from(r);
                    }
                }
            }
        }
        let fmt = |w: [usize; 3]| format!("{} / {} / {}", w[0], w[1], w[2]);
        println!(
            "| {name} | {} | {} | {} | {} | {} |",
            problems.len(),
            ok[0],
            ok[1],
            fmt(why[0]),
            fmt(why[1])
        );
    }
    Ok(())
}
