//! The `pgvl` program: the command line of the `pgvl` library on the built-in worlds.

fn main() -> std::process::ExitCode {
    pgvl::main()
}
