//! `pgvl-line`: the `pgvl` command line with the line world (`line.rs`) added beside the
//! built-in ones (`pgvl-line worlds`, `pgvl-line generate line --out DIR`, ...).

fn main() -> std::process::ExitCode {
    if let Err(e) = pgvl_examples::line::register() {
        eprintln!("error: {e}");
        return std::process::ExitCode::from(2);
    }
    pgvl::main()
}
