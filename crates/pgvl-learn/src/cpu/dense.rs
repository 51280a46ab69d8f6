//! A linear layer `y = x · W + b` (optionally through a ReLU) and its gradients, over the batch
//! in parallel: rows in chunks of [`ROWS`], each chunk one `gemm` call without threads of its
//! own. The weight and bias gradients are summed per chunk, then over the chunks in order, so the
//! results are the same bits for every thread count.

use rayon::prelude::*;

use super::conv::sum_in_order;
use super::par_filled;

/// Batch rows per unit of parallel work and per partial weight-gradient sum.
pub(crate) const ROWS: usize = 64;

/// A linear layer applied to `rows` rows: weights `[d_in, d_out]` (burn's layout).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Dense {
    /// Batch rows.
    pub(crate) rows: usize,
    /// Input width.
    pub(crate) d_in: usize,
    /// Output width.
    pub(crate) d_out: usize,
}

/// `dst (m × n) = [dst +] a (m × k) · b (k × n)`, each matrix given by its row and column
/// strides; `acc` keeps what `dst` holds.
///
/// # Safety
/// Every pointer must be valid for the strided matrix it describes.
#[allow(clippy::too_many_arguments)]
unsafe fn mm(
    (m, n, k): (usize, usize, usize),
    dst: (*mut f32, isize, isize),
    acc: bool,
    a: (*const f32, isize, isize),
    b: (*const f32, isize, isize),
) {
    // SAFETY: forwarded to the caller.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.0,
            dst.2,
            dst.1,
            acc,
            a.0,
            a.2,
            a.1,
            b.0,
            b.2,
            b.1,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// The forward pass: `x` `[rows, d_in]`, `w` `[d_in, d_out]`, `b` `[d_out]` → `[rows, d_out]`.
pub(crate) fn forward(d: &Dense, x: &[f32], w: &[f32], b: &[f32], relu: bool) -> Vec<f32> {
    assert_eq!(x.len(), d.rows * d.d_in, "input size");
    assert_eq!(w.len(), d.d_in * d.d_out, "weight size");
    assert_eq!(b.len(), d.d_out, "bias size");
    let mut y = Vec::new();
    par_filled(&mut y, d.rows * d.d_out, ROWS * d.d_out.max(1), |c, yc| {
        let m = yc.len() / d.d_out.max(1);
        let xc = &x[c * ROWS * d.d_in..][..m * d.d_in];
        for row in yc.chunks_exact_mut(d.d_out) {
            row.copy_from_slice(b);
        }
        let (di, dout) = (d.d_in as isize, d.d_out as isize);
        // SAFETY: yc is m × d_out, xc m × d_in and w d_in × d_out, all row-major.
        unsafe {
            mm(
                (m, d.d_out, d.d_in),
                (yc.as_mut_ptr(), dout, 1),
                true,
                (xc.as_ptr(), di, 1),
                (w.as_ptr(), dout, 1),
            )
        };
        if relu {
            for v in yc.iter_mut() {
                *v = v.max(0.0);
            }
        }
    });
    y
}

/// The gradients of [`forward`].
pub(crate) struct Grads {
    /// `[rows, d_in]`, if asked for.
    pub(crate) x: Option<Vec<f32>>,
    /// `[d_in, d_out]`.
    pub(crate) weight: Vec<f32>,
    /// `[d_out]`.
    pub(crate) bias: Vec<f32>,
}

/// The backward pass of [`forward`] for the output gradient `dy`, given the forward's output `y`
/// (read only with `relu`); the input gradient only if `need_x`.
pub(crate) fn backward(
    d: &Dense,
    x: &[f32],
    w: &[f32],
    y: &[f32],
    dy: &[f32],
    relu: bool,
    need_x: bool,
) -> Grads {
    assert_eq!(x.len(), d.rows * d.d_in, "input size");
    assert_eq!(dy.len(), d.rows * d.d_out, "output gradient size");
    assert!(!relu || y.len() == dy.len(), "output size");
    let (di, dout) = (d.d_in as isize, d.d_out as isize);
    let chunks = d.rows.div_ceil(ROWS);
    let run = |c: usize, dxc: &mut [f32]| {
        let (r0, r1) = (c * ROWS, ((c + 1) * ROWS).min(d.rows));
        let m = r1 - r0;
        let dyc = &dy[r0 * d.d_out..r1 * d.d_out];
        // dy through the ReLU: zero where the output was clipped.
        let g: Vec<f32> = if relu {
            dyc.iter()
                .zip(&y[r0 * d.d_out..r1 * d.d_out])
                .map(|(&g, &o)| if o > 0.0 { g } else { 0.0 })
                .collect()
        } else {
            dyc.to_vec()
        };
        let xc = &x[r0 * d.d_in..r1 * d.d_in];
        let mut dw = vec![0.0f32; d.d_in * d.d_out];
        // dW (d_in × d_out) = xcᵀ (d_in × m) · g (m × d_out).
        // SAFETY: the strides describe xcᵀ, g and dw inside their slices.
        unsafe {
            mm(
                (d.d_in, d.d_out, m),
                (dw.as_mut_ptr(), dout, 1),
                false,
                (xc.as_ptr(), 1, di),
                (g.as_ptr(), dout, 1),
            )
        };
        if need_x {
            // dx (m × d_in) = g (m × d_out) · Wᵀ (d_out × d_in).
            // SAFETY: the strides describe g, Wᵀ and dxc inside their slices.
            unsafe {
                mm(
                    (m, d.d_in, d.d_out),
                    (dxc.as_mut_ptr(), di, 1),
                    false,
                    (g.as_ptr(), dout, 1),
                    (w.as_ptr(), 1, dout),
                )
            };
        }
        let mut db = vec![0.0f32; d.d_out];
        for row in g.chunks_exact(d.d_out) {
            for (s, &v) in db.iter_mut().zip(row) {
                *s += v;
            }
        }
        (dw, db)
    };
    let mut dx = Vec::new();
    let parts: Vec<(Vec<f32>, Vec<f32>)> = if need_x {
        par_filled(&mut dx, d.rows * d.d_in, ROWS * d.d_in.max(1), run)
    } else {
        (0..chunks).into_par_iter().map(|c| run(c, &mut [])).collect()
    };
    // The chunks' sums, in chunk order.
    let dws: Vec<&[f32]> = parts.iter().map(|(dw, _)| dw.as_slice()).collect();
    let weight = sum_in_order(&dws, d.d_in * d.d_out);
    let mut bias = vec![0.0f32; d.d_out];
    for (_, db) in &parts {
        for (a, v) in bias.iter_mut().zip(db) {
            *a += v;
        }
    }
    Grads { x: need_x.then_some(dx), weight, bias }
}
