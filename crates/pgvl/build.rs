//! With the `mujoco` feature, bakes the folder of `libmujoco.so` (from `cargo setup-mujoco`) into
//! the `pgvl` binary and its tests as an rpath: mujoco-rs links the library but adds no rpath,
//! and link arguments do not propagate from dependencies. Without the feature, does nothing.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(std::path::PathBuf::from) else {
        println!(
            "cargo::warning=MUJOCO_DYNAMIC_LINK_DIR is not set: pgvl needs libmujoco.so on the loader's path"
        );
        return;
    };
    let dir = dir.canonicalize().unwrap_or(dir);
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
