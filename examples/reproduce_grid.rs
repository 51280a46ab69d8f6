//! The paper's whole grid experiment (Table II) from Rust: the `quick` preset made smaller
//! still, run by `pgvl_experiment::reproduce::run` into a folder, then each method's success
//! rate printed. The same pipeline as `pgvl reproduce grid --scale quick`.
//!
//! `cargo run --release -p pgvl-examples --example reproduce_grid [OUT_DIR]`

use pgvl_experiment::reproduce::{self, Scale};
use pgvl_experiment::{GridGenerateConfig, WorldEntry};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir =
        std::env::args().nth(1).map_or_else(|| std::env::temp_dir().join("pgvl-reproduce-grid"), Into::into);

    // The quick preset with less data and fewer epochs for the image networks: a seconds' run
    // whose π_mp succeeds and whose image policies have barely started.
    let mut cfg = GridGenerateConfig::reproduce_defaults(Scale::Quick);
    let splits = &mut cfg.data.splits;
    splits.demo.episodes = 100;
    splits.auto.images = 500;
    splits.test.episodes = 20;
    for fit in [&mut cfg.autoencoder.fit, &mut cfg.baseline.fit, &mut cfg.visuomotor.e2e] {
        fit.epochs = 1;
    }
    cfg.visuomotor.latent.epochs = 2;
    cfg.validate()?;

    // `()` observes nothing; the CLI passes progress bars here.
    let results = reproduce::run(&cfg, Scale::Quick, &dir, None, &())?;
    for m in results.methods.iter().filter(|m| m.rollout == pgvl_eval::RolloutKind::Exact) {
        println!("{:<12} success {:5.1} %", m.name, 100.0 * m.success_rate);
    }
    println!("report: {}", dir.join("report.md").display());
    Ok(())
}
