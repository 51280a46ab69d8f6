//! The mean squared error of two equally long arrays, and its gradient, in parallel over fixed
//! chunks: each chunk's sum in f64, the chunks' sums added in order, so the result is the same
//! bits on any thread count.

use rayon::prelude::*;

use super::par_filled;

/// Values per unit of parallel work.
const CHUNK: usize = 1 << 14;

/// `mean((p − t)²)`.
pub(crate) fn mse(p: &[f32], t: &[f32]) -> f32 {
    assert_eq!(p.len(), t.len(), "equal lengths");
    let parts: Vec<f64> = p
        .par_chunks(CHUNK)
        .zip(t.par_chunks(CHUNK))
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(&x, &y)| {
                    let d = f64::from(x - y);
                    d * d
                })
                .sum::<f64>()
        })
        .collect();
    (parts.iter().sum::<f64>() / p.len().max(1) as f64) as f32
}

/// `g · ∂ mean((p − t)²) / ∂p = g · 2 (p − t) / n`.
pub(crate) fn mse_grad(p: &[f32], t: &[f32], g: f32) -> Vec<f32> {
    assert_eq!(p.len(), t.len(), "equal lengths");
    let scale = g * 2.0 / p.len().max(1) as f32;
    let mut out = Vec::new();
    par_filled(&mut out, p.len(), CHUNK, |i, o| {
        let r = i * CHUNK..i * CHUNK + o.len();
        for ((o, &x), &y) in o.iter_mut().zip(&p[r.clone()]).zip(&t[r]) {
            *o = scale * (x - y);
        }
    });
    out
}
