//! Times the Panda world's reset and its depth image (one thread).
use pgvl_panda::{PandaConfig, PandaWorld};
use pgvl_world::World;
fn main() {
    let mut w = PandaWorld::new(PandaConfig::default()).unwrap();
    let n = 200;
    let t = std::time::Instant::now();
    for s in 0..n {
        w.reset(s).unwrap();
    }
    let reset = t.elapsed().as_secs_f64() / n as f64;
    let mut image = vec![0u8; w.spec().image_len()];
    let t = std::time::Instant::now();
    for s in 0..n {
        w.reset(s).unwrap();
        w.render(&mut image).unwrap();
    }
    let render = t.elapsed().as_secs_f64() / n as f64 - reset;
    println!("reset {:.1} µs, image {:.1} µs", reset * 1e6, render * 1e6);
}
