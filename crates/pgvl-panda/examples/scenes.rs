//! Scenes of every family and a problem in each, or a problem in a scene file.
//!
//! ```sh
//! cargo run --release -p pgvl-panda --example scenes -- OUT_DIR [SEED]   # OUT_DIR/<family>.json and <family>.problem.json
//! cargo run --release -p pgvl-panda --example scenes -- --scene FILE [SEED]   # a problem in FILE, printed as JSON
//! ```
//!
//! A scene file that does not read, or whose target no valid goal reaches, is refused with the
//! field named and exit status 2.

use std::path::PathBuf;
use std::process::ExitCode;

use pgvl_panda::scene::DrawConfig;
use pgvl_panda::{Family, PandaChecker, draw_problem, read_scene};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, message)) => {
            eprintln!("error: {message}");
            ExitCode::from(code)
        }
    }
}

fn run() -> Result<(), (u8, String)> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = || (2, "usage: scenes OUT_DIR [SEED] | scenes --scene FILE [SEED]".to_string());
    let seed = |i: usize| -> Result<u64, (u8, String)> {
        args.get(i)
            .map_or(Ok(0), |s| s.parse().map_err(|_| (2, format!("SEED = {s:?}: expected a whole number"))))
    };
    let cfg = DrawConfig::default();
    if args.first().map(String::as_str) == Some("--scene") {
        let file = PathBuf::from(args.get(1).ok_or_else(usage)?);
        let scene = read_scene(&file).map_err(|e| (2, e.to_string()))?;
        let checker = PandaChecker::with_hand(&scene.obstacles, 0.0, 0.04).map_err(|e| (2, e.to_string()))?;
        let problem = draw_problem(&scene, &checker, seed(2)?, &cfg)
            .map_err(|e| (2, format!("{}: {e}", file.display())))?;
        println!("{}", serde_json::to_string(&problem).map_err(|e| (1, e.to_string()))?);
        return Ok(());
    }
    let dir = PathBuf::from(args.first().ok_or_else(usage)?);
    let seed = seed(1)?;
    std::fs::create_dir_all(&dir).map_err(|e| (1, format!("{}: {e}", dir.display())))?;
    for f in Family::ALL {
        let scene = f.generate(seed);
        let checker = PandaChecker::with_hand(&scene.obstacles, 0.0, 0.04).map_err(|e| (1, e.to_string()))?;
        let problem =
            draw_problem(&scene, &checker, seed, &cfg).map_err(|e| (1, format!("{}: {e}", f.name())))?;
        let write = |name: String, text: String| {
            let path = dir.join(name);
            std::fs::write(&path, text).map_err(|e| (1, format!("{}: {e}", path.display())))
        };
        write(format!("{}.json", f.name()), scene.to_json())?;
        write(
            format!("{}.problem.json", f.name()),
            serde_json::to_string_pretty(&problem).unwrap_or_default(),
        )?;
        println!(
            "{}: {} obstacles, start {:?}, goal {:?}",
            f.name(),
            scene.obstacles.len(),
            problem.start,
            problem.goal
        );
    }
    Ok(())
}
