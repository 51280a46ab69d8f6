//! Per-layer timings of pgvl's convolution kernels, outside burn: the forward pass and the whole
//! backward pass (weight and bias gradients, and the input gradient except for a first layer)
//! of every encoder and decoder layer of the grid's and the reacher's autoencoders at batch 128,
//! on one thread and on `THREADS` (default 2), the best of `REPS` (default 5) timings of 5 calls.
//!
//! ```sh
//! cargo bench -p pgvl-learn --bench conv_layers
//! ```

use std::time::Instant;

use pgvl_learn::kernels::{Geometry, Layer, backward, forward};

fn random(n: usize, seed: &mut u64) -> Vec<f32> {
    (0..n)
        .map(|_| {
            *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (*seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        })
        .collect()
}

/// The best of `reps` timings of five calls of `f`, in milliseconds per call.
fn best_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..5 {
                f();
            }
            t.elapsed().as_secs_f64() * 1e3 / 5.0
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let env = |k: &str, d: usize| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let (reps, threads) = (env("REPS", 5), env("THREADS", 2));
    let down = Geometry { transposed: false, k: 3, s: 2, p: 1 };
    let up = Geometry { transposed: true, k: 4, s: 2, p: 1 };
    let n = 128;
    // (name, layer, whether its input gradient is computed)
    let layers = [
        ("grid conv 1→8, 32 px", Layer { g: down, n, h: 32, w: 32, ci: 1, co: 8 }, false),
        ("grid conv 8→16, 16 px", Layer { g: down, n, h: 16, w: 16, ci: 8, co: 16 }, true),
        ("grid conv 16→32, 8 px", Layer { g: down, n, h: 8, w: 8, ci: 16, co: 32 }, true),
        ("grid deconv 32→16, 4 px", Layer { g: up, n, h: 4, w: 4, ci: 32, co: 16 }, true),
        ("grid deconv 16→8, 8 px", Layer { g: up, n, h: 8, w: 8, ci: 16, co: 8 }, true),
        ("grid deconv 8→1, 16 px", Layer { g: up, n, h: 16, w: 16, ci: 8, co: 1 }, true),
        ("reacher conv 1→8, 64 px", Layer { g: down, n, h: 64, w: 64, ci: 1, co: 8 }, false),
        ("reacher conv 8→16, 32 px", Layer { g: down, n, h: 32, w: 32, ci: 8, co: 16 }, true),
        ("reacher conv 16→32, 16 px", Layer { g: down, n, h: 16, w: 16, ci: 16, co: 32 }, true),
        ("reacher conv 32→32, 8 px", Layer { g: down, n, h: 8, w: 8, ci: 32, co: 32 }, true),
        ("reacher deconv 32→32, 4 px", Layer { g: up, n, h: 4, w: 4, ci: 32, co: 32 }, true),
        ("reacher deconv 32→16, 8 px", Layer { g: up, n, h: 8, w: 8, ci: 32, co: 16 }, true),
        ("reacher deconv 16→8, 16 px", Layer { g: up, n, h: 16, w: 16, ci: 16, co: 8 }, true),
        ("reacher deconv 8→1, 32 px", Layer { g: up, n, h: 32, w: 32, ci: 8, co: 1 }, true),
    ];
    println!(
        "| layer, batch {n} | forward ms (GFLOP/s), 1 thread | backward ms (GFLOP/s), 1 thread | forward + backward, {threads} threads / 1 |"
    );
    println!("|---|---|---|---|");
    let mut seed = 1;
    for (name, l, need_x) in layers {
        let x = random(l.n * l.h * l.w * l.ci, &mut seed);
        let w = random(l.ci * l.co * l.g.k * l.g.k, &mut seed);
        let b = random(l.co, &mut seed);
        let y = forward(&l, &x, &w, Some(&b), true);
        let dy = random(y.len(), &mut seed);
        let taps = l.g.k * l.g.k;
        let pixels = if l.g.transposed { l.h * l.w } else { l.oh() * l.ow() };
        let macs = (l.n * pixels * l.ci * l.co * taps) as f64;
        let time = |t: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().expect("a thread pool");
            pool.install(|| {
                let f = best_ms(reps, || drop(std::hint::black_box(forward(&l, &x, &w, Some(&b), true))));
                let bw =
                    best_ms(reps, || drop(std::hint::black_box(backward(&l, &x, &w, &y, &dy, true, need_x))));
                (f, bw)
            })
        };
        let (f1, b1) = time(1);
        let (f2, b2) = time(threads);
        let gflops = |ms: f64, passes: f64| 2.0 * macs * passes / (ms * 1e6);
        println!(
            "| {name} | {f1:.3} ({:.0}) | {b1:.3} ({:.0}) | {:.2}× |",
            gflops(f1, 1.0),
            gflops(b1, if need_x { 2.0 } else { 1.0 }),
            (f1 + b1) / (f2 + b2)
        );
    }
}
