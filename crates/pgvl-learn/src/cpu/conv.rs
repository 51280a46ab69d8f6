//! Direct 2-D convolution and transposed convolution on channels-last (NHWC) f32 images:
//! forward, input gradient and weight and bias gradients, for square kernels with the same
//! stride and padding on both axes, with an optional ReLU fused on the output.
//!
//! Every pass is one of three loops over a grid of pixels `m`, each pixel a vector of channels,
//! `t = (ky, kx)` a kernel tap and `src` a zero-padded copy of the source image:
//!
//! - *strided gather*, `out[m][n] = bias[n] + Σ_t Σ_k src[s·m + t][k] · w[t][k][n]`: a
//!   convolution's forward pass (src = x) and a transposed convolution's input gradient (src = dy);
//! - *fractional gather*, `out[m][n] = bias[n] + Σ_{t ≡ m + p (mod s)} Σ_k src[(m + p − t) / s][k]
//!   · w[t][k][n]`: a transposed convolution's forward pass (src = x) and a convolution's input
//!   gradient (src = dy);
//! - *strided correlation*, `dw[t][k][n] += Σ_m src[s·m + t][k] · d[m][n]`: a convolution's
//!   weight gradient (src = x, d = dy) and a transposed convolution's (src = dy, d = x).
//!
//! Channels are computed eight at a time (`[f32; 8]` lanes), several pixels (or weight rows) at
//! once so that each vector loaded serves several fused multiply-adds; with fewer than eight output
//! channels a gather takes dot products over the source channels instead. The x86-64 build uses
//! AVX2 and FMA when the CPU has them and the same operations lane by lane otherwise (`mul_add` is
//! one rounding, as FMA is), and every sum runs in a fixed order, so the results are the same bits
//! on every machine and thread count. Work is split over the batch in chunks of [`CHUNK`] images;
//! the weight gradients are summed within a chunk, then over chunks in order.

// Register blocks are indexed `[pixel][vector]` by small constant ranges: indexed loops say
// which accumulator each multiply-add goes to more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use super::simd::Avx2;
#[cfg(test)]
pub(crate) use super::simd::with_portable;
use super::simd::{L, Portable, Simd, has_avx2_fma};
use super::{par_filled, sum_in_order};

/// Images per unit of parallel work.
pub(crate) const CHUNK: usize = 8;

/// A convolution's geometry: square kernel `k`, stride `s` and zero padding `p` on both axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Geometry {
    /// A transposed convolution (weights `[c_in, c_out, k, k]`) rather than a convolution
    /// (weights `[c_out, c_in, k, k]`).
    pub transposed: bool,
    /// Kernel side.
    pub k: usize,
    /// Stride.
    pub s: usize,
    /// Padding.
    pub p: usize,
}

/// One layer applied to a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layer {
    /// The geometry.
    pub g: Geometry,
    /// Images in the batch.
    pub n: usize,
    /// Input height.
    pub h: usize,
    /// Input width.
    pub w: usize,
    /// Input channels.
    pub ci: usize,
    /// Output channels.
    pub co: usize,
}

impl Layer {
    /// The output side for input side `x`, or `None` if the layer cannot take it.
    pub fn out_side(&self, x: usize) -> Option<usize> {
        let Geometry { transposed, k, s, p } = self.g;
        if x == 0 || k == 0 || s == 0 {
            return None;
        }
        if transposed {
            ((x - 1) * s + k).checked_sub(2 * p).filter(|&o| o > 0)
        } else {
            (x + 2 * p).checked_sub(k).map(|d| d / s + 1)
        }
    }
    /// Output height.
    pub fn oh(&self) -> usize {
        self.out_side(self.h).expect("validated")
    }
    /// Output width.
    pub fn ow(&self) -> usize {
        self.out_side(self.w).expect("validated")
    }
    fn in_len(&self) -> usize {
        self.h * self.w * self.ci
    }
    fn out_len(&self) -> usize {
        self.oh() * self.ow() * self.co
    }
}

// --- padded images ------------------------------------------------------------------------------

/// A zero-padded copy of an image: `top` rows and `left` columns of zeros before it, `rows ×
/// cols` pixels in all.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Pad {
    top: usize,
    left: usize,
    rows: usize,
    cols: usize,
}

/// A buffer for zero-padded images: its border stays zero from one image to the next of the same
/// layout, so that only the interior is copied.
#[derive(Default)]
struct PadBuf {
    data: Vec<f32>,
    /// The layout the buffer holds: the padding, the image's height, width and channels.
    layout: Option<(Pad, usize, usize, usize)>,
}

impl PadBuf {
    /// Holds the `h × w × c` image `src` with padding `pad`.
    fn fill(&mut self, src: &[f32], h: usize, w: usize, c: usize, pad: Pad) -> Padded<'_> {
        if self.layout != Some((pad, h, w, c)) {
            self.data.clear();
            self.data.resize(pad.rows * pad.cols * c, 0.0);
            self.layout = Some((pad, h, w, c));
        }
        let rows = h.min(pad.rows - pad.top);
        let cols = w.min(pad.cols - pad.left);
        for y in 0..rows {
            let d = ((y + pad.top) * pad.cols + pad.left) * c;
            self.data[d..d + cols * c].copy_from_slice(&src[y * w * c..(y * w + cols) * c]);
        }
        Padded { data: &self.data, pad, c }
    }
}

/// The padding of an `h × w` source for a strided gather of an `m_h × m_w` grid.
fn strided_pad(g: Geometry, h: usize, w: usize, m_h: usize, m_w: usize) -> Pad {
    let need = |m: usize| (m - 1) * g.s + g.k;
    Pad { top: g.p, left: g.p, rows: need(m_h).max(h + g.p), cols: need(m_w).max(w + g.p) }
}

/// The padding of an `h × w` source for a fractional gather of an `m_h × m_w` grid: source rows
/// `(m + p − t) / s` run from `−top` to `(m_h − 1 + p) / s`.
fn fractional_pad(g: Geometry, h: usize, w: usize, m_h: usize, m_w: usize) -> Pad {
    let lo = (g.k - 1).saturating_sub(g.p).div_ceil(g.s);
    let hi = |m: usize| (m - 1 + g.p) / g.s + 1;
    Pad { top: lo, left: lo, rows: (lo + hi(m_h)).max(lo + h), cols: (lo + hi(m_w)).max(lo + w) }
}

// --- gathers ------------------------------------------------------------------------------------

/// The pixels of a gather that share their taps: an `rows × cols` grid whose pixel `(a, b)`
/// reads `src[s0 + a·srow + b·scol + off]` for each tap's offset and writes
/// `out[o0 + a·orow + b·ocol ..][..n]`.
struct Seg<'a> {
    src: &'a [f32],
    kc: usize,
    /// `(source offset, weight offset)` of each tap.
    taps: &'a [(usize, usize)],
    rows: usize,
    cols: usize,
    s0: usize,
    srow: usize,
    scol: usize,
    o0: usize,
    orow: usize,
    ocol: usize,
}

impl Seg<'_> {
    /// The source and output offsets of pixel `(a, b)`.
    #[inline(always)]
    fn at(&self, (a, b): (usize, usize)) -> (usize, usize) {
        (self.s0 + a * self.srow + b * self.scol, self.o0 + a * self.orow + b * self.ocol)
    }
    /// The pixel after `(a, b)` in row-major order.
    #[inline(always)]
    fn next(&self, (a, b): (usize, usize)) -> (usize, usize) {
        if b + 1 == self.cols { (a + 1, 0) } else { (a, b + 1) }
    }
    fn len(&self) -> usize {
        self.rows * self.cols
    }
}

/// A gather's weights and what it writes.
#[derive(Clone, Copy)]
struct GatherOut<'a> {
    /// `[tap][kc][npad]`, or `[n][tap][kc]` when `n < 8` (see [`gather_weights`]).
    wt: &'a [f32],
    npad: usize,
    /// In the narrow layout, the distance between two output channels' weights.
    chan_stride: usize,
    /// `npad` values (zero past `n`).
    bias: &'a [f32],
    n: usize,
    relu: bool,
}

/// `R` pixels from index `j0` of `seg`, output vectors `v0 .. v0 + V`.
///
/// # Safety
/// `seg`, `o` and `out` must describe reads and writes inside their slices (checked by
/// [`check_gather`]).
#[inline(always)]
unsafe fn gather_block<S: Simd, const R: usize, const V: usize>(
    seg: &Seg<'_>,
    o: &GatherOut<'_>,
    out: *mut f32,
    first: (usize, usize),
    v0: usize,
) {
    unsafe {
        let mut src = [seg.src.as_ptr(); R];
        let mut dst = [out; R];
        let mut px = first;
        for r in 0..R {
            let (so, oo) = seg.at(px);
            src[r] = src[r].add(so);
            dst[r] = dst[r].add(oo);
            px = seg.next(px);
        }
        let mut acc = [[S::zero(); V]; R];
        for v in 0..V {
            let b = S::load(o.bias.as_ptr().add((v0 + v) * L));
            for r in 0..R {
                acc[r][v] = b;
            }
        }
        for &(so, wo) in seg.taps {
            let w = o.wt.as_ptr().add(wo + v0 * L);
            for kk in 0..seg.kc {
                let mut wv = [S::zero(); V];
                for v in 0..V {
                    wv[v] = S::load(w.add(kk * o.npad + v * L));
                }
                for r in 0..R {
                    let a = S::bcast(src[r].add(so + kk));
                    for v in 0..V {
                        acc[r][v] = S::fma(a, wv[v], acc[r][v]);
                    }
                }
            }
        }
        for r in 0..R {
            for v in 0..V {
                let a = if o.relu { S::max0(acc[r][v]) } else { acc[r][v] };
                let c0 = (v0 + v) * L;
                if c0 + L <= o.n {
                    S::store(dst[r].add(c0), a);
                } else {
                    let mut tmp = [0.0f32; L];
                    S::store(tmp.as_mut_ptr(), a);
                    for (l, &t) in tmp.iter().enumerate().take(o.n - c0) {
                        *dst[r].add(c0 + l) = t;
                    }
                }
            }
        }
    }
}

/// Every pixel and output channel of `seg`.
#[inline(always)]
unsafe fn gather<S: Simd>(seg: &Seg<'_>, o: &GatherOut<'_>, out: *mut f32) {
    if o.n < L {
        return unsafe { gather_narrow::<S>(seg, o, out) };
    }
    let len = seg.len();
    let nv = o.npad / L;
    let mut v0 = 0;
    while v0 < nv {
        let vb = (nv - v0).min(3);
        // Blocks of R pixels, then what is left in blocks of 4, 2 and 1.
        macro_rules! run {
            ($v:literal, $r:literal) => {{
                let mut j = 0;
                let mut px = (0, 0);
                macro_rules! step {
                    ($rr:literal) => {{
                        // SAFETY: forwarded.
                        unsafe { gather_block::<S, $rr, $v>(seg, o, out, px, v0) };
                        j += $rr;
                        for _ in 0..$rr {
                            px = seg.next(px);
                        }
                    }};
                }
                while j + $r <= len {
                    step!($r);
                }
                if $r > 4 && j + 4 <= len {
                    step!(4);
                }
                if j + 2 <= len {
                    step!(2);
                }
                if j < len {
                    step!(1);
                }
                debug_assert_eq!(j, len);
            }};
        }
        match vb {
            1 => run!(1, 8),
            2 => run!(2, 4),
            _ => run!(3, 3),
        }
        v0 += vb;
    }
}

/// `R` pixels from `first` of a gather with fewer than eight output channels: each output a dot
/// product over the source channels, eight at a time (the rest one by one); `o.wt` is
/// `[n][tap][kc]`. The eight-lane sums are reduced together ([`Simd::hsum8`]).
///
/// # Safety
/// As [`gather_block`].
#[inline(always)]
unsafe fn narrow_block<S: Simd, const R: usize, const KV: usize>(
    seg: &Seg<'_>,
    o: &GatherOut<'_>,
    out: *mut f32,
    first: (usize, usize),
) {
    // KV > 0: exactly KV vectors of source channels, a loop of constant length and no tail.
    let kv = if KV > 0 { KV } else { seg.kc / L };
    let tail_from = if KV > 0 { seg.kc } else { kv * L };
    unsafe {
        let mut src = [seg.src.as_ptr(); R];
        let mut dst = [out; R];
        let mut px = first;
        for r in 0..R {
            let (so, oo) = seg.at(px);
            src[r] = src[r].add(so);
            dst[r] = dst[r].add(oo);
            px = seg.next(px);
        }
        for c in 0..o.n {
            let w = o.wt.as_ptr().add(c * o.chan_stride);
            let mut acc = [S::zero(); L];
            let mut tail = [0.0f32; R];
            for &(so, wo) in seg.taps {
                let wt = w.add(wo);
                for b in 0..kv {
                    let wv = S::load(wt.add(b * L));
                    for r in 0..R {
                        acc[r] = S::fma(S::load(src[r].add(so + b * L)), wv, acc[r]);
                    }
                }
                for kk in tail_from..seg.kc {
                    for r in 0..R {
                        tail[r] = (*src[r].add(so + kk)).mul_add(*wt.add(kk), tail[r]);
                    }
                }
            }
            let mut sums = [0.0f32; L];
            S::store(sums.as_mut_ptr(), S::hsum8(&acc));
            for r in 0..R {
                let v = sums[r] + tail[r] + o.bias[c];
                *dst[r].add(c) = if o.relu { v.max(0.0) } else { v };
            }
        }
    }
}

/// Every pixel of a gather with fewer than eight output channels, eight at a time.
#[inline(always)]
unsafe fn gather_narrow<S: Simd>(seg: &Seg<'_>, o: &GatherOut<'_>, out: *mut f32) {
    // SAFETY: forwarded.
    unsafe {
        match seg.kc {
            8 => narrow_pixels::<S, 1>(seg, o, out),
            16 => narrow_pixels::<S, 2>(seg, o, out),
            32 => narrow_pixels::<S, 4>(seg, o, out),
            _ => narrow_pixels::<S, 0>(seg, o, out),
        }
    }
}

#[inline(always)]
unsafe fn narrow_pixels<S: Simd, const KV: usize>(seg: &Seg<'_>, o: &GatherOut<'_>, out: *mut f32) {
    let len = seg.len();
    let mut j = 0;
    let mut px = (0, 0);
    macro_rules! step {
        ($r:literal) => {{
            // SAFETY: forwarded.
            unsafe { narrow_block::<S, $r, KV>(seg, o, out, px) };
            j += $r;
            for _ in 0..$r {
                px = seg.next(px);
            }
        }};
    }
    while j + L <= len {
        step!(8);
    }
    if j + 4 <= len {
        step!(4);
    }
    if j + 2 <= len {
        step!(2);
    }
    if j < len {
        step!(1);
    }
    debug_assert_eq!(j, len);
}

/// Panics unless every read and write of a gather over `seg` stays inside its slice.
fn check_gather(o: &GatherOut<'_>, wt_extent: usize, seg: &Seg<'_>, out_len: usize) {
    if seg.len() == 0 {
        return;
    }
    let (last_s, last_o) = seg.at((seg.rows - 1, seg.cols - 1));
    let max_so = seg.taps.iter().map(|t| t.0).max().unwrap_or(0);
    assert!(last_s + max_so + seg.kc <= seg.src.len(), "gather reads past its source");
    let max_wo = seg.taps.iter().map(|t| t.1).max().unwrap_or(0);
    assert!(max_wo + wt_extent <= o.wt.len(), "gather reads past its weights");
    assert!(last_o + o.n <= out_len, "gather writes past its output");
    assert!(o.bias.len() >= o.npad.max(o.n), "gather bias too short");
}

/// The weights of a gather, from PyTorch's `[a][b][k][k]`, where `a` is the gather's source
/// channel when `k_first` (else `b` is): `[tap][kc][npad]` with `npad` the output channels
/// rounded up to eight, or `[n][tap][kc]` (and `npad = n`) for fewer than eight outputs.
fn gather_weights(w: &[f32], a: usize, b: usize, taps: usize, k_first: bool) -> (Vec<f32>, usize) {
    let (kc, n) = if k_first { (a, b) } else { (b, a) };
    let at = |kk: usize, c: usize, t: usize| {
        let (i, j) = if k_first { (kk, c) } else { (c, kk) };
        w[(i * b + j) * taps + t]
    };
    if n < L {
        let mut out = vec![0.0; n * taps * kc];
        for c in 0..n {
            for t in 0..taps {
                for kk in 0..kc {
                    out[(c * taps + t) * kc + kk] = at(kk, c, t);
                }
            }
        }
        (out, n)
    } else {
        let npad = n.div_ceil(L) * L;
        let mut out = vec![0.0; taps * kc * npad];
        for t in 0..taps {
            for kk in 0..kc {
                for c in 0..n {
                    out[(t * kc + kk) * npad + c] = at(kk, c, t);
                }
            }
        }
        (out, npad)
    }
}

/// `bias` (or zeros) padded with zeros to a multiple of eight.
fn padded_bias(bias: Option<&[f32]>, n: usize) -> Vec<f32> {
    let mut b = vec![0.0; n.div_ceil(L) * L];
    if let Some(bias) = bias {
        b[..n].copy_from_slice(bias);
    }
    b
}

/// A zero-padded image: `c` channels per pixel, laid out as `pad` says.
#[derive(Clone, Copy)]
struct Padded<'a> {
    data: &'a [f32],
    pad: Pad,
    c: usize,
}

/// A gather of one image into the `grid = (rows, cols)` pixels of `out`: strided (every tap) or
/// fractional (the taps of each pixel's residue class).
#[inline(always)]
unsafe fn gather_image<S: Simd>(
    g: Geometry,
    fractional: bool,
    src: Padded<'_>,
    grid: (usize, usize),
    o: &GatherOut<'_>,
    out: &mut [f32],
    taps: &mut Vec<(usize, usize)>,
) {
    let (m_h, m_w) = grid;
    let (kc, cols) = (src.c, src.pad.cols);
    // Tap t's weights start at `t·kc·npad` in the wide layout and at `t·kc` within a channel's
    // block in the narrow one; `extent` is how far past that start a gather reads.
    let wrow = if o.n < L { kc } else { kc * o.npad };
    let extent = if o.n < L { (o.n - 1) * o.chan_stride + kc } else { kc * o.npad };
    if !fractional {
        taps.clear();
        taps.extend((0..g.k * g.k).map(|t| (((t / g.k) * cols + t % g.k) * kc, t * wrow)));
        let seg = Seg {
            src: src.data,
            kc,
            taps,
            rows: m_h,
            cols: m_w,
            s0: 0,
            srow: g.s * cols * kc,
            scol: g.s * kc,
            o0: 0,
            orow: m_w * o.n,
            ocol: o.n,
        };
        check_gather(o, extent, &seg, out.len());
        // SAFETY: checked just above.
        unsafe { gather::<S>(&seg, o, out.as_mut_ptr()) };
        return;
    }
    // One residue class (ry, rx) of output pixels at a time: they share their taps.
    for ry in 0..g.s.min(m_h) {
        for rx in 0..g.s.min(m_w) {
            taps.clear();
            for ky in (0..g.k).filter(|ky| (ry + g.p) % g.s == ky % g.s) {
                let sy = (ry + g.p + src.pad.top * g.s - ky) / g.s;
                for kx in (0..g.k).filter(|kx| (rx + g.p) % g.s == kx % g.s) {
                    let sx = (rx + g.p + src.pad.left * g.s - kx) / g.s;
                    taps.push(((sy * cols + sx) * kc, (ky * g.k + kx) * wrow));
                }
            }
            let seg = Seg {
                src: src.data,
                kc,
                taps,
                rows: (m_h - ry).div_ceil(g.s),
                cols: (m_w - rx).div_ceil(g.s),
                s0: 0,
                srow: cols * kc,
                scol: kc,
                o0: (ry * m_w + rx) * o.n,
                orow: g.s * m_w * o.n,
                ocol: g.s * o.n,
            };
            check_gather(o, extent, &seg, out.len());
            // SAFETY: checked just above.
            unsafe { gather::<S>(&seg, o, out.as_mut_ptr()) };
        }
    }
}

// --- correlation ------------------------------------------------------------------------------------

/// `acc[t][kc][npad] += Σ_m src[s·m + t][kc] · d[m][..npad]` over the `grid` pixels `m` of one
/// image, `d` with `npad` channels (a multiple of eight).
#[inline(always)]
unsafe fn correlate<S: Simd>(
    g: Geometry,
    src: Padded<'_>,
    d: &[f32],
    grid: (usize, usize),
    npad: usize,
    acc: &mut [f32],
) {
    let ((m_h, m_w), kc, cols) = (grid, src.c, src.pad.cols);
    let rows = g.k * g.k * kc;
    let nv = npad / L;
    assert!(d.len() >= m_h * m_w * npad && acc.len() >= rows * npad, "correlation buffers too short");
    assert!((m_h - 1) * g.s + g.k <= src.pad.rows && (m_w - 1) * g.s + g.k <= cols, "source too small");
    assert!(src.data.len() >= src.pad.rows * cols * kc, "source too short");
    // Source offset of correlation row (tap, channel).
    let off = |row: usize| {
        let (t, kk) = (row / kc, row % kc);
        ((t / g.k) * cols + t % g.k) * kc + kk
    };
    // R rows by V vectors of d, accumulated over every pixel, then added to `acc`.
    macro_rules! block {
        ($r:literal, $v:literal, $row0:expr, $v0:expr) => {{
            let mut offs = [0usize; $r];
            for (i, o) in offs.iter_mut().enumerate() {
                *o = off($row0 + i);
            }
            // SAFETY: the asserts above bound every offset read and written.
            unsafe {
                let mut a = [[S::zero(); $v]; $r];
                for my in 0..m_h {
                    let s_row = src.data.as_ptr().add(my * g.s * cols * kc);
                    let d_row = d.as_ptr().add(my * m_w * npad + $v0 * L);
                    for mx in 0..m_w {
                        let s = s_row.add(mx * g.s * kc);
                        let dp = d_row.add(mx * npad);
                        let mut dv = [S::zero(); $v];
                        for v in 0..$v {
                            dv[v] = S::load(dp.add(v * L));
                        }
                        for r in 0..$r {
                            let x = S::bcast(s.add(offs[r]));
                            for v in 0..$v {
                                a[r][v] = S::fma(x, dv[v], a[r][v]);
                            }
                        }
                    }
                }
                for r in 0..$r {
                    for v in 0..$v {
                        let o = acc.as_mut_ptr().add(($row0 + r) * npad + ($v0 + v) * L);
                        S::store(o, S::add(S::load(o), a[r][v]));
                    }
                }
            }
        }};
    }
    let mut v0 = 0;
    while v0 < nv {
        let vb = (nv - v0).min(2);
        let mut row = 0;
        if vb == 1 && rows.is_multiple_of(9) {
            // A 3 × 3 kernel's rows come in nines.
            while row < rows {
                block!(9, 1, row, v0);
                row += 9;
            }
        } else if vb == 1 {
            while row + 8 <= rows {
                block!(8, 1, row, v0);
                row += 8;
            }
            while row < rows {
                block!(1, 1, row, v0);
                row += 1;
            }
        } else {
            while row + 4 <= rows {
                block!(4, 2, row, v0);
                row += 4;
            }
            while row < rows {
                block!(1, 2, row, v0);
                row += 1;
            }
        }
        v0 += vb;
    }
}

// --- passes -------------------------------------------------------------------------------------------

/// Per-thread buffers, reused from call to call.
#[derive(Default)]
struct Scratch {
    /// A padded source image (x, or dy for a transposed convolution's gradients).
    padded: PadBuf,
    /// dy padded for a convolution's input gradient.
    padded_dy: PadBuf,
    /// One image's output gradient through the ReLU.
    dy: Vec<f32>,
    /// The correlation's `d` with its channels padded to a multiple of eight.
    wide: Vec<f32>,
    taps: Vec<(usize, usize)>,
    /// Partial sums of [`channel_sums`].
    bias_part: Vec<f32>,
}

/// Adds to `sums` (`c` values) the sum over the pixels of `v` (pixels of `c` channels), in a
/// fixed order: pixel `p` goes to row `p mod K` of `K ≥ 32 / c` rows of partial sums (so that
/// the additions are independent and vectorise), then the rows one after another.
#[inline(always)]
fn channel_sums(v: &[f32], c: usize, sums: &mut [f32], part: &mut Vec<f32>) {
    let rows = 32usize.div_ceil(c);
    let width = rows * c;
    part.clear();
    part.resize(width, 0.0);
    let mut blocks = v.chunks_exact(width);
    for b in &mut blocks {
        for (p, &x) in part.iter_mut().zip(b) {
            *p += x;
        }
    }
    for (p, &x) in part.iter_mut().zip(blocks.remainder()) {
        *p += x;
    }
    for row in part.chunks_exact(c) {
        for (s, &x) in sums.iter_mut().zip(row) {
            *s += x;
        }
    }
}

thread_local! {
    static SCRATCH: std::cell::Cell<Scratch> = std::cell::Cell::new(Scratch::default());
}

/// Runs `f` with this thread's scratch buffers.
fn with_scratch<T>(f: impl FnOnce(&mut Scratch) -> T) -> T {
    let mut s = SCRATCH.take();
    let r = f(&mut s);
    SCRATCH.set(s);
    r
}

/// Runs `$body` (an expression over the type parameter `S`) with the AVX2 + FMA lanes when the
/// CPU has them, else the portable ones.
macro_rules! with_simd {
    (fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $imp:ident) => {
        fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn fast($($arg: $ty),*) {
                    // SAFETY: as for the portable call below.
                    unsafe { $imp::<Avx2>($($arg),*) }
                }
                if has_avx2_fma() {
                    // SAFETY: the CPU has the features `fast` is compiled for.
                    return unsafe { fast($($arg),*) };
                }
            }
            // SAFETY: the kernels check their slices' bounds before reading them unchecked.
            unsafe { $imp::<Portable>($($arg),*) }
        }
    };
}

/// The forward pass of the images of `x` into `y`.
#[inline(always)]
unsafe fn forward_images<S: Simd>(l: &Layer, x: &[f32], o: &GatherOut<'_>, y: &mut [f32], s: &mut Scratch) {
    let grid = (l.oh(), l.ow());
    let pad = if l.g.transposed {
        fractional_pad(l.g, l.h, l.w, grid.0, grid.1)
    } else {
        strided_pad(l.g, l.h, l.w, grid.0, grid.1)
    };
    for (xb, yb) in x.chunks_exact(l.in_len()).zip(y.chunks_exact_mut(l.out_len())) {
        let src = s.padded.fill(xb, l.h, l.w, l.ci, pad);
        // SAFETY: forwarded.
        unsafe { gather_image::<S>(l.g, l.g.transposed, src, grid, o, yb, &mut s.taps) };
    }
}

with_simd!(fn forward_chunk(l: &Layer, x: &[f32], o: &GatherOut<'_>, y: &mut [f32], s: &mut Scratch) => forward_images);

/// The forward pass: `x` `[n, h, w, ci]` and `weight` in PyTorch's layout (`[co, ci, k, k]`,
/// or `[ci, co, k, k]` transposed) → `[n, oh, ow, co]`, through a ReLU if `relu`.
pub fn forward(l: &Layer, x: &[f32], weight: &[f32], bias: Option<&[f32]>, relu: bool) -> Vec<f32> {
    assert_eq!(x.len(), l.n * l.in_len(), "input size");
    assert_eq!(weight.len(), l.ci * l.co * l.g.k * l.g.k, "weight size");
    let taps = l.g.k * l.g.k;
    // The forward gather reads x (ci channels) into co channels.
    let (wt, npad) = if l.g.transposed {
        gather_weights(weight, l.ci, l.co, taps, true)
    } else {
        gather_weights(weight, l.co, l.ci, taps, false)
    };
    let b = padded_bias(bias, l.co);
    let o = GatherOut { wt: &wt, npad, chan_stride: taps * l.ci, bias: &b, n: l.co, relu };
    let mut y = Vec::new();
    par_filled(&mut y, l.n * l.out_len(), CHUNK * l.out_len(), |c, yc| {
        let xc = &x[c * CHUNK * l.in_len()..][..yc.len() / l.out_len() * l.in_len()];
        with_scratch(|s| forward_chunk(l, xc, &o, yc, s));
    });
    y
}

/// The gradients of [`forward`].
pub struct Grads {
    /// `[n, h, w, ci]`, if asked for.
    pub x: Option<Vec<f32>>,
    /// In PyTorch's layout.
    pub weight: Vec<f32>,
    /// `[co]`.
    pub bias: Vec<f32>,
}

/// What the backward pass of a chunk of images reads.
#[derive(Clone, Copy)]
struct BackIn<'a> {
    l: Layer,
    x: &'a [f32],
    /// The forward's output, read for the ReLU's mask (empty without one).
    y: &'a [f32],
    dy: &'a [f32],
    relu: bool,
    /// The input gradient's gather, if asked for.
    dx: Option<GatherOut<'a>>,
    /// Channels of the correlation's `d`, padded to a multiple of eight.
    npad: usize,
}

/// The chunk's part of every gradient: `dx` written, `dw` (`[tap][kc][npad]`) and `db` added to.
#[inline(always)]
unsafe fn backward_images<S: Simd>(
    b: &BackIn<'_>,
    dx: &mut [f32],
    dw: &mut [f32],
    db: &mut [f32],
    s: &mut Scratch,
) {
    let l = &b.l;
    let (oh, ow) = (l.oh(), l.ow());
    let Scratch { padded, padded_dy, dy, wide, taps, bias_part } = s;
    let widen = |v: &[f32], c: usize, out: &mut Vec<f32>| {
        out.clear();
        out.resize(v.len() / c * b.npad, 0.0);
        for (o, i) in out.chunks_exact_mut(b.npad).zip(v.chunks_exact(c)) {
            o[..c].copy_from_slice(i);
        }
    };
    for i in 0..b.x.len() / l.in_len() {
        let xb = &b.x[i * l.in_len()..][..l.in_len()];
        let dyb = &b.dy[i * l.out_len()..][..l.out_len()];
        // dy through the ReLU: zero where the output was clipped.
        dy.clear();
        if b.relu {
            let yb = &b.y[i * l.out_len()..][..l.out_len()];
            dy.extend(dyb.iter().zip(yb).map(|(&g, &o)| if o > 0.0 { g } else { 0.0 }));
        } else {
            dy.extend_from_slice(dyb);
        }
        channel_sums(dy, l.co, db, bias_part);
        if l.g.transposed {
            // dW[ci][co][t] = Σ_i x[i][ci] · dy[s·i + t − p][co]: the source is dy, d is x;
            // dx[i] = Σ_t dy[s·i + t − p] · W[·][·][t] is a strided gather of the same source.
            let src = padded.fill(dy, oh, ow, l.co, strided_pad(l.g, oh, ow, l.h, l.w));
            let d = if b.npad == l.ci {
                xb
            } else {
                widen(xb, l.ci, wide);
                &wide[..]
            };
            // SAFETY: forwarded.
            unsafe { correlate::<S>(l.g, src, d, (l.h, l.w), b.npad, dw) };
            if let Some(o) = &b.dx {
                let dxb = &mut dx[i * l.in_len()..][..l.in_len()];
                // SAFETY: forwarded.
                unsafe { gather_image::<S>(l.g, false, src, (l.h, l.w), o, dxb, taps) };
            }
        } else {
            // dW[co][ci][t] = Σ_m dy[m][co] · x[s·m + t − p][ci]: the source is x, d is dy;
            // dx is a fractional gather of dy.
            let src = padded.fill(xb, l.h, l.w, l.ci, strided_pad(l.g, l.h, l.w, oh, ow));
            let d = if b.npad == l.co {
                &dy[..]
            } else {
                widen(dy, l.co, wide);
                &wide[..]
            };
            // SAFETY: forwarded.
            unsafe { correlate::<S>(l.g, src, d, (oh, ow), b.npad, dw) };
            if let Some(o) = &b.dx {
                let src = padded_dy.fill(dy, oh, ow, l.co, fractional_pad(l.g, oh, ow, l.h, l.w));
                let dxb = &mut dx[i * l.in_len()..][..l.in_len()];
                // SAFETY: forwarded.
                unsafe { gather_image::<S>(l.g, true, src, (l.h, l.w), o, dxb, taps) };
            }
        }
    }
}

with_simd!(fn backward_chunk(b: &BackIn<'_>, dx: &mut [f32], dw: &mut [f32], db: &mut [f32], s: &mut Scratch) => backward_images);

/// The backward pass of [`forward`] for the output gradient `dy`, given the forward's output `y`
/// (read only with `relu`); the input gradient only if `need_x`.
pub fn backward(
    l: &Layer,
    x: &[f32],
    weight: &[f32],
    y: &[f32],
    dy: &[f32],
    relu: bool,
    need_x: bool,
) -> Grads {
    assert_eq!(x.len(), l.n * l.in_len(), "input size");
    assert_eq!(dy.len(), l.n * l.out_len(), "output gradient size");
    assert!(!relu || y.len() == dy.len(), "output size");
    let taps = l.g.k * l.g.k;
    // The input gradient gathers dy (co channels) into ci channels.
    let wt_dx = need_x.then(|| {
        if l.g.transposed {
            gather_weights(weight, l.ci, l.co, taps, false)
        } else {
            gather_weights(weight, l.co, l.ci, taps, true)
        }
    });
    let zero_bias = padded_bias(None, l.ci);
    // The correlation's rows are (tap, source channel), its columns d's channels.
    let (kc, nd) = if l.g.transposed { (l.co, l.ci) } else { (l.ci, l.co) };
    let npad = nd.div_ceil(L) * L;
    let back = BackIn {
        l: *l,
        x,
        y,
        dy,
        relu,
        dx: wt_dx.as_ref().map(|(wt, npad)| GatherOut {
            wt,
            npad: *npad,
            chan_stride: taps * l.co,
            bias: &zero_bias,
            n: l.ci,
            relu: false,
        }),
        npad,
    };
    let chunks = l.n.div_ceil(CHUNK);
    // One chunk's (weight, bias) gradient sums, its part of dx written into `dxc`.
    let run = |c: usize, dxc: &mut [f32]| {
        let (i0, i1) = (c * CHUNK, ((c + 1) * CHUNK).min(l.n));
        let part = BackIn {
            x: &x[i0 * l.in_len()..i1 * l.in_len()],
            y: if relu { &y[i0 * l.out_len()..i1 * l.out_len()] } else { &[] },
            dy: &dy[i0 * l.out_len()..i1 * l.out_len()],
            ..back
        };
        let (mut dw, mut db) = (vec![0.0f32; taps * kc * npad], vec![0.0f32; l.co]);
        with_scratch(|s| backward_chunk(&part, dxc, &mut dw, &mut db, s));
        (dw, db)
    };
    let mut dx = Vec::new();
    let parts: Vec<(Vec<f32>, Vec<f32>)> = if need_x {
        par_filled(&mut dx, l.n * l.in_len(), CHUNK * l.in_len(), run)
    } else {
        (0..chunks).into_par_iter().map(|c| run(c, &mut [])).collect()
    };
    // The chunks' sums, in chunk order.
    let dws: Vec<&[f32]> = parts.iter().map(|(dw, _)| dw.as_slice()).collect();
    let acc = sum_in_order(&dws, taps * kc * npad);
    let mut bias = vec![0.0f32; l.co];
    for (_, db) in &parts {
        for (a, v) in bias.iter_mut().zip(db) {
            *a += v;
        }
    }
    // acc[t][kc][nd] → [co][ci][t] (kc = ci) or, transposed, [ci][co][t] (kc = co).
    let mut weight_grad = vec![0.0f32; weight.len()];
    for t in 0..taps {
        for kk in 0..kc {
            for c in 0..nd {
                weight_grad[(c * kc + kk) * taps + t] = acc[(t * kc + kk) * npad + c];
            }
        }
    }
    Grads { x: need_x.then_some(dx), weight: weight_grad, bias }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pgvl_world::SplitMix64;

    fn random(n: usize, rng: &mut SplitMix64) -> Vec<f32> {
        (0..n).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect()
    }

    /// The layers of the project's encoders and decoders, and a few odd ones.
    fn layers() -> Vec<Layer> {
        let down = Geometry { transposed: false, k: 3, s: 2, p: 1 };
        let up = Geometry { transposed: true, k: 4, s: 2, p: 1 };
        vec![
            Layer { g: down, n: 11, h: 32, w: 32, ci: 1, co: 8 },
            Layer { g: down, n: 11, h: 16, w: 16, ci: 8, co: 16 },
            Layer { g: down, n: 3, h: 9, w: 7, ci: 3, co: 20 },
            Layer { g: up, n: 11, h: 4, w: 4, ci: 32, co: 16 },
            Layer { g: up, n: 11, h: 16, w: 16, ci: 8, co: 1 },
            Layer { g: up, n: 2, h: 5, w: 3, ci: 13, co: 3 },
        ]
    }

    #[test]
    fn the_same_bits_on_any_thread_count_and_with_or_without_avx2() {
        let mut rng = SplitMix64::new(11);
        for l in layers() {
            let x = random(l.n * l.in_len(), &mut rng);
            let w = random(l.ci * l.co * l.g.k * l.g.k, &mut rng);
            let b = random(l.co, &mut rng);
            let pool = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
            let (y1, g1) = pool(1).install(|| {
                let y = forward(&l, &x, &w, Some(&b), true);
                let dy = y.iter().map(|v| v * 0.5 - 0.1).collect::<Vec<_>>();
                let g = backward(&l, &x, &w, &y, &dy, true, true);
                (y, g)
            });
            let (y2, g2) = pool(2).install(|| {
                let y = forward(&l, &x, &w, Some(&b), true);
                let dy = y.iter().map(|v| v * 0.5 - 0.1).collect::<Vec<_>>();
                (y.clone(), backward(&l, &x, &w, &y, &dy, true, true))
            });
            assert_eq!(y1, y2, "{l:?}");
            assert_eq!((&g1.x, &g1.weight, &g1.bias), (&g2.x, &g2.weight, &g2.bias), "{l:?}");

            // The portable lanes, called directly, give the bits of the build this CPU runs.
            let taps = l.g.k * l.g.k;
            let (wt, npad) = if l.g.transposed {
                gather_weights(&w, l.ci, l.co, taps, true)
            } else {
                gather_weights(&w, l.co, l.ci, taps, false)
            };
            let pb = padded_bias(Some(&b), l.co);
            let o = GatherOut { wt: &wt, npad, chan_stride: taps * l.ci, bias: &pb, n: l.co, relu: true };
            let mut yp = vec![0.0; y1.len()];
            let mut s = Scratch::default();
            // SAFETY: the kernels check their bounds.
            unsafe { forward_images::<Portable>(&l, &x, &o, &mut yp, &mut s) };
            assert_eq!(yp, y1, "portable forward {l:?}");
        }
    }
}
