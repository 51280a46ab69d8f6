//! With the `mujoco` feature, bakes the directory of `libmujoco.so` into this package's tests and
//! examples as an rpath, so they run without `LD_LIBRARY_PATH` (mujoco-rs links the library but
//! adds no rpath, and link arguments do not propagate to dependents). Without it, does nothing.

use std::env;
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    if env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let Some(dir) = env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from) else {
        println!(
            "cargo::warning=MUJOCO_DYNAMIC_LINK_DIR is not set: tests and examples get no rpath \
             and need libmujoco.so on the loader's path"
        );
        return;
    };
    let lib = dir.join("libmujoco.so");
    println!("cargo::rerun-if-changed={}", lib.display());
    if !lib.exists() {
        println!(
            "cargo::error=MUJOCO_DYNAMIC_LINK_DIR={} holds no libmujoco.so: run `cargo setup-mujoco` \
             first (it puts MuJoCo 3.17.0 into the workspace's .mujoco/)",
            dir.display()
        );
        return;
    }
    let dir = dir.canonicalize().unwrap_or(dir);
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
