//! A linear layer `y = x · W + b` (optionally through a ReLU) and its gradients, over the batch
//! in parallel: rows in chunks of [`ROWS`], each chunk one `gemm` call without threads of its
//! own. The weight and bias gradients are summed per chunk, then over the chunks in order, so the
//! results are the same bits for every thread count.

use rayon::prelude::*;

use super::par_filled;
use super::{add_in_order, sum_in_order};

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

/// `len` values to be written by an [`mm`] that does not keep what `dst` holds (`acc == false`:
/// gemm then never reads them), with no time spent zeroing them.
fn unwritten(len: usize) -> Vec<f32> {
    Vec::with_capacity(len)
}

/// The output gradient `g` through a ReLU whose output was `y`: zero where the output was clipped.
fn through_relu(g: &[f32], y: &[f32]) -> Vec<f32> {
    g.iter().zip(y).map(|(&g, &o)| if o > 0.0 { g } else { 0.0 }).collect()
}

/// One chunk's weight and bias gradients, for `m` rows of the layer's `input` `[m, d_in]` and
/// of the gradient `g` `[m, d_out]` behind its ReLU: `inputᵀ · g` `[d_in, d_out]` and `g`'s
/// column sums `[d_out]`.
fn param_grads(d: Dense, m: usize, input: &[f32], g: &[f32]) -> (Vec<f32>, Vec<f32>) {
    assert!(input.len() == m * d.d_in && g.len() == m * d.d_out, "a chunk's rows");
    let mut dw = unwritten(d.d_in * d.d_out);
    // dW (d_in × d_out) = inputᵀ (d_in × m) · g (m × d_out), every value written.
    // SAFETY: the strides describe inputᵀ, g and dw's capacity.
    unsafe {
        mm(
            (d.d_in, d.d_out, m),
            (dw.as_mut_ptr(), d.d_out as isize, 1),
            false,
            (input.as_ptr(), 1, d.d_in as isize),
            (g.as_ptr(), d.d_out as isize, 1),
        );
        dw.set_len(d.d_in * d.d_out);
    };
    let mut db = vec![0.0f32; d.d_out];
    for row in g.chunks_exact(d.d_out) {
        for (s, &v) in db.iter_mut().zip(row) {
            *s += v;
        }
    }
    (dw, db)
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
        let g = if relu { through_relu(dyc, &y[r0 * d.d_out..r1 * d.d_out]) } else { dyc.to_vec() };
        let grads = param_grads(*d, m, &x[r0 * d.d_in..r1 * d.d_in], &g);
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
        grads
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
    add_in_order(&mut bias, 0, parts.iter().map(|(_, db)| db.as_slice()));
    Grads { x: need_x.then_some(dx), weight, bias }
}

/// Linear layers applied one after the other to the same rows (an MLP, or an encoder's last
/// layer and the MLP after it): layer `l` maps `widths[l]` to `widths[l + 1]`, through a ReLU if
/// `relu[l]`. Its passes run every layer on one chunk of [`ROWS`] rows before the next chunk, so
/// the whole chain is one parallel region forward and two backward, where layer by layer it would
/// be one and two per layer; each chunk's matrix products are those of [`forward`] and
/// [`backward`], so the results are the same bits as the layers one at a time.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Chain {
    /// Batch rows.
    pub(crate) rows: usize,
    /// The input width, then each layer's output width.
    pub(crate) widths: Vec<usize>,
    /// Whether each layer's output goes through a ReLU.
    pub(crate) relu: Vec<bool>,
}

impl Chain {
    /// The number of layers.
    pub(crate) fn layers(&self) -> usize {
        self.relu.len()
    }

    /// Layer `l` alone.
    fn dense(&self, l: usize) -> Dense {
        Dense { rows: self.rows, d_in: self.widths[l], d_out: self.widths[l + 1] }
    }
}

/// `len` values of `v`'s spare capacity in pieces of `piece` values (the last one shorter).
fn pieces(v: &mut Vec<f32>, len: usize, piece: usize) -> Vec<&mut [std::mem::MaybeUninit<f32>]> {
    v.clear();
    v.reserve_exact(len);
    v.spare_capacity_mut()[..len].chunks_mut(piece.max(1)).collect()
}

/// Views `c`, whose every value has been written, as initialised values.
///
/// # Safety
/// Every value of `c` must have been written.
unsafe fn assume_init(c: &mut [std::mem::MaybeUninit<f32>]) -> &mut [f32] {
    // SAFETY: forwarded to the caller; MaybeUninit<f32> has f32's layout.
    unsafe { std::slice::from_raw_parts_mut(c.as_mut_ptr().cast::<f32>(), c.len()) }
}

/// Each chunk's pieces of several buffers, chunk by chunk: `per_buffer[b][c]` → `out[c][b]`.
fn by_chunk<T>(per_buffer: Vec<Vec<T>>, chunks: usize) -> Vec<Vec<T>> {
    let mut out: Vec<Vec<T>> = (0..chunks).map(|_| Vec::with_capacity(per_buffer.len())).collect();
    for buffer in per_buffer {
        assert_eq!(buffer.len(), chunks, "one piece per chunk");
        for (c, piece) in buffer.into_iter().enumerate() {
            out[c].push(piece);
        }
    }
    out
}

/// The forward pass of a [`Chain`]: `x` `[rows, widths[0]]`, `w[l]` `[widths[l], widths[l + 1]]`,
/// `b[l]` `[widths[l + 1]]` → every layer's output, `[rows, widths[l + 1]]` for layer `l`.
pub(crate) fn chain_forward(c: &Chain, x: &[f32], w: &[&[f32]], b: &[&[f32]]) -> Vec<Vec<f32>> {
    let layers = c.layers();
    assert_eq!(c.widths.len(), layers + 1, "a width per layer and the input's");
    assert!(w.len() == layers && b.len() == layers, "weights and a bias per layer");
    assert_eq!(x.len(), c.rows * c.widths[0], "input size");
    assert!(c.widths[0] > 0, "the input has columns");
    for l in 0..layers {
        assert_eq!(w[l].len(), c.widths[l] * c.widths[l + 1], "layer {l}'s weight size");
        assert_eq!(b[l].len(), c.widths[l + 1], "layer {l}'s bias size");
        assert!(c.widths[l + 1] > 0, "layer {l} has outputs");
    }
    let chunks = c.rows.div_ceil(ROWS);
    let mut ys: Vec<Vec<f32>> = (0..layers).map(|_| Vec::new()).collect();
    let per_layer: Vec<_> =
        ys.iter_mut().zip(&c.widths[1..]).map(|(y, &d)| pieces(y, c.rows * d, ROWS * d)).collect();
    by_chunk(per_layer, chunks).into_par_iter().enumerate().for_each(|(k, mut outs)| {
        let m = ((k + 1) * ROWS).min(c.rows) - k * ROWS;
        let d0 = c.widths[0];
        let mut input: &[f32] = &x[k * ROWS * d0..][..m * d0];
        for (l, out) in outs.iter_mut().enumerate() {
            let (d_in, d_out) = (c.widths[l], c.widths[l + 1]);
            for row in out.chunks_exact_mut(d_out) {
                for (o, &v) in row.iter_mut().zip(b[l]) {
                    o.write(v);
                }
            }
            // SAFETY: every value was just written with the bias.
            let yc = unsafe { assume_init(out) };
            // SAFETY: yc is m × d_out, input m × d_in and w[l] d_in × d_out, all row-major.
            unsafe {
                mm(
                    (m, d_out, d_in),
                    (yc.as_mut_ptr(), d_out as isize, 1),
                    true,
                    (input.as_ptr(), d_in as isize, 1),
                    (w[l].as_ptr(), d_out as isize, 1),
                )
            };
            if c.relu[l] {
                for v in yc.iter_mut() {
                    *v = v.max(0.0);
                }
            }
            input = yc;
        }
    });
    for (y, &d) in ys.iter_mut().zip(&c.widths[1..]) {
        // SAFETY: the chunks above wrote all rows · d values.
        unsafe { y.set_len(c.rows * d) };
    }
    ys
}

/// The gradients of [`chain_forward`]: those asked for, the others `None`.
pub(crate) struct ChainGrads {
    /// `[rows, widths[0]]`.
    pub(crate) x: Option<Vec<f32>>,
    /// Per layer, `[widths[l], widths[l + 1]]`.
    pub(crate) weights: Vec<Option<Vec<f32>>>,
    /// Per layer, `[widths[l + 1]]`.
    pub(crate) biases: Vec<Option<Vec<f32>>>,
}

/// The backward pass of [`chain_forward`] for the last layer's output gradient `dy`, given its
/// input `x`, the weights and every layer's output `ys`: the weight and bias gradients of the
/// layers with `need[l]`, the input gradient if `need_x`. Layers below the lowest one asked for
/// are not gone through.
#[allow(clippy::too_many_arguments)]
pub(crate) fn chain_backward(
    c: &Chain,
    x: &[f32],
    w: &[&[f32]],
    ys: &[&[f32]],
    dy: &[f32],
    need: &[bool],
    need_x: bool,
) -> ChainGrads {
    let layers = c.layers();
    assert!(w.len() == layers && ys.len() == layers && need.len() == layers, "one per layer");
    assert_eq!(x.len(), c.rows * c.widths[0], "input size");
    for (l, y) in ys.iter().enumerate() {
        assert_eq!(y.len(), c.rows * c.widths[l + 1], "layer {l}'s output size");
    }
    assert_eq!(dy.len(), c.rows * c.widths[layers], "output gradient size");
    // The lowest layer to go through: the first asked for, or 0 for the input gradient.
    let lowest = if need_x { Some(0) } else { need.iter().position(|&n| n) };
    let chunks = c.rows.div_ceil(ROWS);
    let d0 = c.widths[0];
    let mut dx = Vec::new();
    let dx_pieces = if need_x { pieces(&mut dx, c.rows * d0, ROWS * d0.max(1)) } else { Vec::new() };
    let mut dx_pieces = dx_pieces.into_iter().map(Some).collect::<Vec<_>>();
    dx_pieces.resize_with(chunks, || None);
    // Per chunk, per layer: that chunk's weight and bias gradients.
    type Partial = Option<(Vec<f32>, Vec<f32>)>;
    /// An asked-for layer's partial sums in one chunk: its weights' and its bias's.
    fn partial(chunk: &[Partial], l: usize) -> (&[f32], &[f32]) {
        let (dw, db) = chunk[l].as_ref().expect("an asked-for layer's partial sums");
        (dw, db)
    }
    let parts: Vec<Vec<Partial>> = dx_pieces
        .into_par_iter()
        .enumerate()
        .map(|(k, dx_piece)| {
            let (r0, r1) = (k * ROWS, ((k + 1) * ROWS).min(c.rows));
            let m = r1 - r0;
            let mut out: Vec<Partial> = (0..layers).map(|_| None).collect();
            let d_top = c.widths[layers];
            let mut upstream: Vec<f32> = dy[r0 * d_top..r1 * d_top].to_vec();
            let Some(lowest) = lowest else { return out };
            let mut dx_piece = dx_piece;
            for l in (lowest..layers).rev() {
                let d = c.dense(l);
                let (di, dout) = (d.d_in as isize, d.d_out as isize);
                let g = if c.relu[l] {
                    through_relu(&upstream, &ys[l][r0 * d.d_out..r1 * d.d_out])
                } else {
                    upstream
                };
                let input =
                    if l == 0 { &x[r0 * d.d_in..r1 * d.d_in] } else { &ys[l - 1][r0 * d.d_in..r1 * d.d_in] };
                if need[l] {
                    out[l] = Some(param_grads(d, m, input, &g));
                }
                if l == lowest && !need_x {
                    break;
                }
                // dx (m × d_in) = g (m × d_out) · Wᵀ (d_out × d_in), every value written.
                let (dx_rows, owned) = if l == 0 {
                    let piece = dx_piece.take().expect("the input gradient's rows of this chunk");
                    (piece.as_mut_ptr().cast::<f32>(), None)
                } else {
                    let mut v = unwritten(m * d.d_in);
                    (v.as_mut_ptr(), Some(v))
                };
                // SAFETY: the strides describe g, Wᵀ and the m × d_in output (this chunk's rows of
                // the input gradient, or `owned`'s capacity) inside their allocations.
                unsafe {
                    mm(
                        (m, d.d_in, d.d_out),
                        (dx_rows, di, 1),
                        false,
                        (g.as_ptr(), dout, 1),
                        (w[l].as_ptr(), 1, dout),
                    )
                };
                match owned {
                    Some(mut v) => {
                        // SAFETY: the product above wrote every value.
                        unsafe { v.set_len(m * d.d_in) };
                        upstream = v;
                    }
                    None => break,
                }
            }
            out
        })
        .collect();
    if need_x {
        // SAFETY: every chunk wrote its rows of the input gradient above.
        unsafe { dx.set_len(c.rows * d0) };
    }
    // Each asked-for layer's sum over the chunks, in chunk order, all in one parallel region.
    let mut weights: Vec<Option<Vec<f32>>> = (0..layers).map(|l| need[l].then(Vec::new)).collect();
    let block = 1 << 12;
    let mut tasks = Vec::new();
    for (l, wl) in weights.iter_mut().enumerate() {
        if let Some(v) = wl {
            let len = c.widths[l] * c.widths[l + 1];
            tasks.extend(pieces(v, len, block).into_iter().enumerate().map(|(i, p)| (l, i * block, p)));
        }
    }
    tasks.into_par_iter().for_each(|(l, j0, piece)| {
        for v in piece.iter_mut() {
            v.write(0.0);
        }
        // SAFETY: every value was just written.
        let o = unsafe { assume_init(piece) };
        add_in_order(o, j0, parts.iter().map(|chunk| partial(chunk, l).0));
    });
    let mut biases = Vec::with_capacity(layers);
    for (l, wl) in weights.iter_mut().enumerate() {
        if let Some(v) = wl {
            // SAFETY: the tasks above wrote every value.
            unsafe { v.set_len(c.widths[l] * c.widths[l + 1]) };
            let mut bias = vec![0.0f32; c.widths[l + 1]];
            add_in_order(&mut bias, 0, parts.iter().map(|chunk| partial(chunk, l).1));
            biases.push(Some(bias));
        } else {
            biases.push(None);
        }
    }
    ChainGrads { x: need_x.then_some(dx), weights, biases }
}
