//! Channels-last images to PyTorch's channel-major flattening and back, in parallel over the
//! images: copies, so the same bits on any thread count.

use super::par_filled;

/// `x` `[n, hw, c]` → `[n, c, hw]`.
pub(crate) fn to_chw(x: &[f32], n: usize, hw: usize, c: usize) -> Vec<f32> {
    let len = hw * c;
    assert_eq!(x.len(), n * len, "x is [n, hw, c]");
    let mut y = Vec::new();
    if len > 0 {
        par_filled(&mut y, x.len(), len, |i, yb| {
            for (p, px) in x[i * len..(i + 1) * len].chunks_exact(c).enumerate() {
                for (ch, &v) in px.iter().enumerate() {
                    yb[ch * hw + p] = v;
                }
            }
        });
    }
    y
}

/// `y` `[n, c, hw]` → `[n, hw, c]`, the inverse of [`to_chw`].
pub(crate) fn from_chw(y: &[f32], n: usize, hw: usize, c: usize) -> Vec<f32> {
    let len = hw * c;
    assert_eq!(y.len(), n * len, "y is [n, c, hw]");
    let mut x = Vec::new();
    if len > 0 {
        par_filled(&mut x, y.len(), len, |i, xb| {
            let yb = &y[i * len..(i + 1) * len];
            for (p, px) in xb.chunks_exact_mut(c).enumerate() {
                for (ch, v) in px.iter_mut().enumerate() {
                    *v = yb[ch * hw + p];
                }
            }
        });
    }
    x
}
