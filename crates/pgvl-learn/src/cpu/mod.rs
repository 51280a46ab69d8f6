//! The networks' layers on pgvl's own CPU kernels.
//!
//! [`conv_nhwc`] is one convolution or transposed convolution with bias and an optional ReLU on
//! channels-last (NHWC) activations, [`linear`] a linear layer with an optional ReLU, [`mse`] the
//! autoencoder's mean squared error, [`adam`] the optimiser. On
//! burn-flex (the CPU backend) they run pgvl's kernels ([`conv`], [`dense`], `loss`), parallel over the
//! batch with results that do not depend on the thread count, with their own backward passes
//! ([`op`], a burn backend extension); on every other backend they are burn's own ops, so the
//! networks are the same code everywhere.

use burn::nn::Linear;
use burn::optim::{Adam, AdamConfig, AdamState, LearningRate, ModuleOptimizer, Optimizer};
use burn::tensor::activation::relu as relu_op;
use burn::tensor::module::{conv_transpose2d, conv2d};
use burn::tensor::ops::{ConvOptions, ConvTransposeOptions};
use burn::tensor::{Device, Tensor};
use rayon::prelude::*;

#[cfg(feature = "flex")]
mod adam;
#[cfg(feature = "flex")]
pub(crate) mod conv;
#[cfg(feature = "flex")]
pub(crate) mod dense;
#[cfg(feature = "flex")]
mod layout;
#[cfg(feature = "flex")]
mod loss;
#[cfg(feature = "flex")]
mod op;
#[cfg(feature = "flex")]
mod simd;

/// Makes `v` `len` values long, zeroing and then filling each chunk of `chunk` values with
/// `f(chunk index, chunk)` in parallel (the zeroing too: a large buffer zeroed up front would be
/// one thread's work); returns what `f` returned for each chunk, in order.
pub(crate) fn par_filled<T: Send>(
    v: &mut Vec<f32>,
    len: usize,
    chunk: usize,
    f: impl Fn(usize, &mut [f32]) -> T + Sync,
) -> Vec<T> {
    v.clear();
    v.reserve_exact(len);
    let out = v.spare_capacity_mut()[..len]
        .par_chunks_mut(chunk.max(1))
        .enumerate()
        .map(|(i, c)| {
            for x in c.iter_mut() {
                x.write(0.0);
            }
            // SAFETY: every value of `c` was just initialised; MaybeUninit<f32> has f32's layout.
            let c = unsafe { std::slice::from_raw_parts_mut(c.as_mut_ptr().cast::<f32>(), c.len()) };
            f(i, c)
        })
        .collect();
    // SAFETY: the chunks cover the first `len` values, each initialised above.
    unsafe { v.set_len(len) };
    out
}

/// `Σ parts[i][j]` for every j, each sum from 0 in the parts' order (so the bits of a serial
/// loop), in parallel over j; every part at least `len` long.
#[cfg(feature = "flex")]
pub(crate) fn sum_in_order(parts: &[&[f32]], len: usize) -> Vec<f32> {
    let mut out = Vec::new();
    par_filled(&mut out, len, 1 << 12, |c, o| add_in_order(o, c << 12, parts.iter().copied()));
    out
}

/// Adds to `o` each of `parts`' values from `j0` on (as many as `o` holds), one part after the
/// other in their order.
#[cfg(feature = "flex")]
pub(crate) fn add_in_order<'a>(o: &mut [f32], j0: usize, parts: impl IntoIterator<Item = &'a [f32]>) {
    let n = o.len();
    for p in parts {
        for (a, v) in o.iter_mut().zip(&p[j0..j0 + n]) {
            *a += v;
        }
    }
}

/// A square convolution's shape: kernel side, stride and padding on both axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ConvSpec {
    /// A transposed convolution (weights `[c_in, c_out, k, k]`) rather than a convolution
    /// (weights `[c_out, c_in, k, k]`).
    pub(crate) transposed: bool,
    /// Kernel side.
    pub(crate) k: usize,
    /// Stride.
    pub(crate) s: usize,
    /// Zero padding.
    pub(crate) p: usize,
}

/// Whether `t` lives on burn-flex (with or without autodiff).
#[cfg(feature = "flex")]
fn on_flex<const D: usize>(t: &Tensor<D>) -> bool {
    use burn::backend::DispatchDevice;
    match t.device().as_dispatch() {
        DispatchDevice::Flex(_) => true,
        DispatchDevice::Autodiff(inner) => matches!(**inner, DispatchDevice::Flex(_)),
        #[allow(unreachable_patterns)]
        _ => false,
    }
}

/// `x` `[B, H, W, C_in]` → `[B, H', W', C_out]` through the convolution `spec` with `weight` in
/// PyTorch's layout and `bias` `[C_out]`, then a ReLU if `relu`.
pub(crate) fn conv_nhwc(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Tensor<1>,
    spec: ConvSpec,
    relu: bool,
) -> Tensor<4> {
    #[cfg(feature = "flex")]
    if on_flex(&x) && conv_supported(&x, &weight, &bias, spec) {
        use burn::backend::Dispatch;
        use op::CpuKernels;
        let ConvSpec { transposed, k, s, p } = spec;
        return Tensor::from_dispatch(<Dispatch as CpuKernels>::conv_nhwc(
            x.into_dispatch(),
            weight.into_dispatch(),
            bias.into_dispatch(),
            transposed,
            k,
            s,
            p,
            relu,
        ));
    }
    stock(x, weight, bias, spec, relu)
}

/// Whether pgvl's kernels take these shapes: a square kernel of side `spec.k` whose channels
/// match `x`'s, a bias per output channel, stride ≥ 1, padding < kernel side, a non-empty output.
/// Anything else goes to burn's own op, which reports what is wrong with it.
#[cfg(feature = "flex")]
fn conv_supported(x: &Tensor<4>, weight: &Tensor<4>, bias: &Tensor<1>, spec: ConvSpec) -> bool {
    let [_, h, w, c] = x.dims();
    let [a, b, kh, kw] = weight.dims();
    let (c_in, c_out) = if spec.transposed { (a, b) } else { (b, a) };
    let layer = conv::Layer {
        g: conv::Geometry { transposed: spec.transposed, k: spec.k, s: spec.s, p: spec.p },
        n: 1,
        h,
        w,
        ci: c_in,
        co: c_out,
    };
    c == c_in
        && c_out > 0
        && kh == spec.k
        && kw == spec.k
        && bias.dims()[0] == c_out
        && spec.s > 0
        && spec.p < spec.k
        && layer.out_side(h).is_some()
        && layer.out_side(w).is_some()
}

/// `x` `[B, d_in]` → `x · W + b` `[B, d_out]` through `layer` (burn's `Linear`, weights
/// `[d_in, d_out]`), then a ReLU if `relu`.
pub(crate) fn linear(x: Tensor<2>, layer: &Linear, relu: bool) -> Tensor<2> {
    #[cfg(feature = "flex")]
    if on_flex(&x) {
        use burn::backend::Dispatch;
        use op::CpuKernels;
        let weight = layer.weight.val();
        let [d_in, d_out] = weight.dims();
        let bias_fits = layer.bias.as_ref().is_none_or(|b| b.val().dims()[0] == d_out);
        if d_in > 0 && d_out > 0 && x.dims()[1] == d_in && bias_fits {
            let bias = match &layer.bias {
                Some(b) => b.val(),
                None => Tensor::zeros([d_out], &weight.device()),
            };
            return Tensor::from_dispatch(<Dispatch as CpuKernels>::linear_fused(
                x.into_dispatch(),
                weight.into_dispatch(),
                bias.into_dispatch(),
                relu,
            ));
        }
    }
    let y = layer.forward(x);
    if relu { relu_op(y) } else { y }
}

/// `x` `[B, d_0]` through `layers` one after the other (burn's `Linear`, layer `l`'s weights
/// `[d_l, d_{l+1}]`), each through a ReLU where `relu[l]` → `[B, d_last]`: [`linear`] layer by
/// layer, with the same bits, but on burn-flex in pieces of up to four layers that each run as one
/// operation (`dense::Chain`: one parallel region forward, two backward, one autodiff node).
pub(crate) fn dense_chain(mut x: Tensor<2>, layers: &[&Linear], relu: &[bool]) -> Tensor<2> {
    assert_eq!(layers.len(), relu.len(), "a ReLU flag per layer");
    for (piece, flags) in layers.chunks(4).zip(relu.chunks(4)) {
        x = chain_piece(x, piece, flags);
    }
    x
}

/// Up to four layers of [`dense_chain`].
fn chain_piece(x: Tensor<2>, layers: &[&Linear], relu: &[bool]) -> Tensor<2> {
    #[cfg(feature = "flex")]
    if layers.len() >= 2 && on_flex(&x) && chain_fits(&x, layers) {
        use burn::backend::Dispatch;
        use op::CpuKernels;
        let mut t = vec![x.into_dispatch()];
        for layer in layers {
            let weight = layer.weight.val();
            let bias = match &layer.bias {
                Some(b) => b.val(),
                None => Tensor::zeros([weight.dims()[1]], &weight.device()),
            };
            t.push(weight.into_dispatch());
            t.push(bias.into_dispatch());
        }
        let mut flags = [false; 4];
        flags[..relu.len()].copy_from_slice(relu);
        let chain = op::Chain::new(t).expect("pieces of two to four layers");
        let y = <Dispatch as CpuKernels>::dense_chain(chain, flags);
        return Tensor::from_dispatch(y);
    }
    let mut x = x;
    for (layer, &r) in layers.iter().zip(relu) {
        x = linear(x, layer, r);
    }
    x
}

/// Whether `layers` chain from `x`'s width on, each with a bias of its width, and `x` has rows:
/// otherwise [`linear`] goes layer by layer (and burn's op reports a mismatch).
#[cfg(feature = "flex")]
fn chain_fits(x: &Tensor<2>, layers: &[&Linear]) -> bool {
    let [rows, mut width] = x.dims();
    rows > 0
        && layers.iter().all(|layer| {
            let [d_in, d_out] = layer.weight.val().dims();
            let fits = d_in == width
                && d_in > 0
                && d_out > 0
                && layer.bias.as_ref().is_none_or(|b| b.val().dims()[0] == d_out);
            width = d_out;
            fits
        })
}

/// `x` `[B, H, W, C]` → `[B, C·H·W]` in PyTorch's `(c, h, w)` order (a permute and a reshape).
pub(crate) fn flatten_chw(x: Tensor<4>) -> Tensor<2> {
    let [b, h, w, c] = x.dims();
    #[cfg(feature = "flex")]
    if on_flex(&x) {
        use burn::backend::Dispatch;
        use op::CpuKernels;
        return Tensor::from_dispatch(<Dispatch as CpuKernels>::flatten_chw(x.into_dispatch()));
    }
    x.permute([0, 3, 1, 2]).reshape([b, c * h * w])
}

/// `mean((pred − target)²)` over every element → `[1]`.
pub(crate) fn mse<const D: usize>(pred: Tensor<D>, target: Tensor<D>) -> Tensor<1> {
    #[cfg(feature = "flex")]
    if on_flex(&pred) && pred.dims() == target.dims() {
        use burn::backend::Dispatch;
        use op::CpuKernels;
        return Tensor::from_dispatch(<Dispatch as CpuKernels>::mse_loss(
            pred.into_dispatch(),
            target.into_dispatch(),
        ));
    }
    let diff = pred - target;
    (diff.clone() * diff).mean()
}

/// Adam with PyTorch's defaults (β = 0.9, 0.999; ε = 10⁻⁸): burn's `Adam`, on burn-flex as one
/// parallel pass per parameter tensor with the same bits ([`FusedAdam`]). Its saved state is
/// burn's `AdamState`, so either reads the other's.
pub(crate) fn adam() -> ModuleOptimizer {
    let (beta_1, beta_2, epsilon) = (0.9, 0.999, 1e-8);
    let stock = AdamConfig::new().with_beta_1(beta_1).with_beta_2(beta_2).with_epsilon(epsilon).build();
    ModuleOptimizer::from(FusedAdam { beta_1, beta_2, epsilon, stock })
}

/// Adam whose step on burn-flex is pgvl's kernel; burn's `Adam` on every other backend.
#[derive(Clone)]
#[cfg_attr(not(feature = "flex"), allow(dead_code))] // β and ε are read by the flex kernel only
pub(crate) struct FusedAdam {
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    stock: Adam,
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    /// `tensor`, `grad` and the moments: the parameter's shape.
    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<AdamState<D>>,
    ) -> (Tensor<D>, Option<AdamState<D>>) {
        #[cfg(feature = "flex")]
        if on_flex(&tensor)
            && grad.dims() == tensor.dims()
            && state.as_ref().is_none_or(|s| {
                s.momentum.max_moment_2.is_none()
                    && s.momentum.moment_1.dims() == tensor.dims()
                    && s.momentum.moment_2.dims() == tensor.dims()
            })
        {
            use burn::backend::Dispatch;
            use burn::optim::AdaptiveMomentumState;
            use op::CpuKernels;
            let (time, m1, m2) = match state {
                Some(s) => (s.momentum.time + 1, s.momentum.moment_1, s.momentum.moment_2),
                // The first step reads no moments.
                None => (1, tensor.zeros_like(), tensor.zeros_like()),
            };
            let (p, m1, m2) = <Dispatch as CpuKernels>::adam_step(
                tensor.into_dispatch(),
                grad.into_dispatch(),
                m1.into_dispatch(),
                m2.into_dispatch(),
                self.beta_1,
                self.beta_2,
                self.epsilon,
                time,
                lr as f32,
            );
            let momentum =
                AdaptiveMomentumState::new(time, Tensor::from_dispatch(m1), Tensor::from_dispatch(m2));
            return (Tensor::from_dispatch(p), Some(AdamState::new(momentum)));
        }
        self.stock.step(lr, tensor, grad, state)
    }

    fn to_device<const D: usize>(state: AdamState<D>, device: &Device) -> AdamState<D> {
        Adam::to_device(state, device)
    }
}

/// [`conv_nhwc`] with burn's own ops.
fn stock(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>, spec: ConvSpec, relu: bool) -> Tensor<4> {
    let nchw = x.permute([0, 3, 1, 2]);
    let (s, p) = ([spec.s; 2], [spec.p; 2]);
    let y = if spec.transposed {
        conv_transpose2d(nchw, weight, Some(bias), ConvTransposeOptions::new(s, p, [0, 0], [1, 1], 1))
    } else {
        conv2d(nchw, weight, Some(bias), ConvOptions::new(s, p, [1, 1], 1))
    };
    let y = if relu { relu_op(y) } else { y };
    y.permute([0, 2, 3, 1])
}

#[cfg(all(test, feature = "flex"))]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};
    use pgvl_world::SplitMix64;

    fn random<const D: usize>(shape: [usize; D], rng: &mut SplitMix64, device: &Device) -> Tensor<D> {
        let n = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    fn vals<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| (x - y).abs() / (1.0 + y.abs())).fold(0.0, f32::max)
    }

    /// The output and the gradients of `Σ y · r` for x, the weights and the bias.
    fn run(
        f: fn(Tensor<4>, Tensor<4>, Tensor<1>, ConvSpec, bool) -> Tensor<4>,
        x: &Tensor<4>,
        w: &Tensor<4>,
        b: &Tensor<1>,
        r: &Tensor<4>,
        spec: ConvSpec,
        relu: bool,
    ) -> [Vec<f32>; 4] {
        let (x, w, b) = (x.clone().require_grad(), w.clone().require_grad(), b.clone().require_grad());
        let y = f(x.clone(), w.clone(), b.clone(), spec, relu);
        let grads = (y.clone() * r.clone()).sum().backward();
        [vals(y), vals(x.grad(&grads).unwrap()), vals(w.grad(&grads).unwrap()), vals(b.grad(&grads).unwrap())]
    }

    #[test]
    fn matches_burns_own_convolutions_and_their_gradients() {
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(3);
        // (transposed, k, s, p, batch, h, w, c_in, c_out)
        let cases = [
            (false, 3, 2, 1, 3, 9, 7, 3, 4),
            (false, 3, 2, 1, 1, 32, 32, 1, 8),
            (false, 3, 2, 1, 2, 16, 16, 8, 16),
            (false, 3, 2, 1, 9, 8, 8, 16, 32),
            (false, 3, 1, 1, 2, 5, 6, 3, 9),
            (false, 5, 3, 2, 2, 11, 10, 2, 12),
            (false, 1, 1, 0, 2, 4, 3, 9, 1),
            (true, 4, 2, 1, 2, 4, 5, 8, 1),
            (true, 4, 2, 1, 1, 3, 3, 3, 9),
            (true, 4, 2, 1, 10, 4, 4, 32, 16),
            (true, 4, 2, 1, 2, 16, 16, 8, 1),
            (true, 3, 1, 1, 2, 5, 5, 8, 3),
            (true, 5, 3, 1, 2, 4, 3, 9, 10),
        ];
        for (transposed, k, s, p, n, h, w, ci, co) in cases {
            let spec = ConvSpec { transposed, k, s, p };
            let x = random([n, h, w, ci], &mut rng, &device);
            assert!(on_flex(&x), "the test runs pgvl's kernels");
            let wshape = if transposed { [ci, co, k, k] } else { [co, ci, k, k] };
            let wt = random(wshape, &mut rng, &device);
            let b = random([co], &mut rng, &device);
            for relu in [false, true] {
                let y_dims = stock(x.clone(), wt.clone(), b.clone(), spec, relu).dims();
                let r = random(y_dims, &mut rng, &device);
                let ours = run(conv_nhwc, &x, &wt, &b, &r, spec, relu);
                let theirs = run(stock, &x, &wt, &b, &r, spec, relu);
                for (what, a, e) in [("y", 0, 1e-5), ("dx", 1, 1e-5), ("dw", 2, 1e-4), ("db", 3, 1e-4)] {
                    let d = max_diff(&ours[a], &theirs[a]);
                    assert!(d < e, "{spec:?} n{n} {h}x{w} {ci}->{co} relu {relu}: {what} differs by {d}");
                }
            }
        }
    }

    /// One random convolution of [`random_convolutions_match_burns_on_both_paths`].
    #[derive(Debug, Clone, Copy)]
    struct ConvCase {
        spec: ConvSpec,
        n: usize,
        h: usize,
        w: usize,
        ci: usize,
        co: usize,
        relu: bool,
        /// Whether x wants a gradient (the first layer of an encoder does not).
        need_x: bool,
        /// x as a strided view (a permuted NCHW tensor) rather than a contiguous one.
        strided: bool,
        threads: usize,
    }

    impl ConvCase {
        fn draw(rng: &mut SplitMix64) -> Self {
            let mut pick = |lo: usize, hi: usize| lo + rng.below((hi - lo + 1) as u64) as usize;
            let transposed = pick(0, 1) == 1;
            let k = pick(1, 5);
            let spec = ConvSpec { transposed, k, s: pick(1, 4), p: pick(0, k - 1) };
            Self {
                spec,
                n: pick(1, 4),
                h: pick(1, 12),
                w: pick(1, 12),
                ci: pick(1, 9),
                co: pick(1, 9),
                relu: pick(0, 1) == 1,
                need_x: pick(0, 3) > 0,
                strided: pick(0, 2) == 0,
                threads: pick(1, 4),
            }
        }
    }

    /// The output and the gradients of `Σ y · r` for x (`None` where it wants none), the weights
    /// and the bias, with `f` on `threads` threads.
    #[allow(clippy::too_many_arguments)]
    fn conv_grads(
        f: fn(Tensor<4>, Tensor<4>, Tensor<1>, ConvSpec, bool) -> Tensor<4>,
        c: &ConvCase,
        x: &Tensor<4>,
        w: &Tensor<4>,
        b: &Tensor<1>,
        r: &Tensor<4>,
    ) -> [Option<Vec<f32>>; 4] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(c.threads).build().unwrap();
        pool.install(|| {
            let x = if c.need_x { x.clone().require_grad() } else { x.clone() };
            let (w, b) = (w.clone().require_grad(), b.clone().require_grad());
            let y = f(x.clone(), w.clone(), b.clone(), c.spec, c.relu);
            let grads = (y.clone() * r.clone()).sum().backward();
            [Some(vals(y)), x.grad(&grads).map(vals), w.grad(&grads).map(vals), b.grad(&grads).map(vals)]
        })
    }

    /// A property test over random geometries: kernel 1-5, stride 1-4 (larger than the kernel
    /// too), every padding below the kernel, convolutions and transposed ones, 1-4 images of
    /// 1-12 pixels a side, 1-9 channels in and out, with and without ReLU, with and without x's
    /// gradient, contiguous and strided inputs, 1-4 threads. The output and every gradient must
    /// match burn's generic ops under autodiff on the AVX2 path (where the CPU has it) and on
    /// the portable path forced on the same machine, with the same bits on both paths and on any
    /// thread count; a shape the kernels decline runs through burn's op with burn's result.
    #[test]
    fn random_convolutions_match_burns_on_both_paths() {
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(20);
        let (mut taken, mut declined) = (0, 0);
        for case in 0..300 {
            let c = ConvCase::draw(&mut rng);
            let ConvSpec { transposed, k, .. } = c.spec;
            let shape = if c.strided { [c.n, c.ci, c.h, c.w] } else { [c.n, c.h, c.w, c.ci] };
            let x = random(shape, &mut rng, &device);
            let x = if c.strided { x.permute([0, 2, 3, 1]) } else { x };
            let wshape = if transposed { [c.ci, c.co, k, k] } else { [c.co, c.ci, k, k] };
            let (w, b) = (random(wshape, &mut rng, &device), random([c.co], &mut rng, &device));
            let what = format!("case {case}: {c:?}");
            if !conv_supported(&x, &w, &b, c.spec) {
                // Burn's op decides (it computes an empty output or refuses): the same either way.
                let theirs =
                    std::panic::catch_unwind(|| vals(stock(x.clone(), w.clone(), b.clone(), c.spec, c.relu)));
                let ours = std::panic::catch_unwind(|| {
                    vals(conv_nhwc(x.clone(), w.clone(), b.clone(), c.spec, c.relu))
                });
                assert_eq!(ours.ok(), theirs.ok(), "{what}: a declined shape");
                declined += 1;
                continue;
            }
            taken += 1;
            let r = random(stock(x.clone(), w.clone(), b.clone(), c.spec, c.relu).dims(), &mut rng, &device);
            let theirs = conv_grads(stock, &c, &x, &w, &b, &r);
            let fast = conv_grads(conv_nhwc, &c, &x, &w, &b, &r);
            let portable = conv::with_portable(|| conv_grads(conv_nhwc, &c, &x, &w, &b, &r));
            let one = conv_grads(conv_nhwc, &ConvCase { threads: 1, ..c }, &x, &w, &b, &r);
            assert_eq!(fast[1].is_some(), c.need_x, "{what}: x's gradient");
            for (name, i, tol) in [("y", 0, 1e-5), ("dx", 1, 1e-5), ("dw", 2, 1e-4), ("db", 3, 1e-4)] {
                let (Some(t), Some(f)) = (&theirs[i], &fast[i]) else { continue };
                let d = max_diff(f, t);
                assert!(d < tol, "{what}: {name} differs from burn's by {d}");
                assert_eq!(portable[i].as_ref(), Some(f), "{what}: {name} on the portable path");
                assert_eq!(one[i].as_ref(), Some(f), "{what}: {name} on one thread");
            }
        }
        // The draw must exercise both sides.
        assert!(taken > 150 && declined > 10, "{taken} cases taken, {declined} declined");
    }

    #[test]
    fn linear_layers_match_burns_own_and_repeat_on_any_thread_count() {
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(9);
        for (rows, d_in, d_out) in [(1, 3, 5), (64, 8, 8), (130, 32, 256), (257, 256, 3), (7, 1, 1)] {
            let mut layer = burn::nn::LinearConfig::new(d_in, d_out).init(&device);
            layer.weight = burn::module::Param::from_tensor(random([d_in, d_out], &mut rng, &device));
            layer.bias = Some(burn::module::Param::from_tensor(random([d_out], &mut rng, &device)));
            let x = random([rows, d_in], &mut rng, &device);
            let r = random([rows, d_out], &mut rng, &device);
            for relu in [false, true] {
                let run = |fast: bool| {
                    let x = x.clone().require_grad();
                    let y = if fast {
                        linear(x.clone(), &layer, relu)
                    } else {
                        let y = layer.forward(x.clone());
                        if relu { relu_op(y) } else { y }
                    };
                    let grads = (y.clone() * r.clone()).sum().backward();
                    let w = layer.weight.val().grad(&grads).unwrap();
                    let b = layer.bias.as_ref().unwrap().val().grad(&grads).unwrap();
                    [vals(y), vals(x.grad(&grads).unwrap()), vals(w), vals(b)]
                };
                let (ours, theirs) = (run(true), run(false));
                for (what, i) in [("y", 0), ("dx", 1), ("dw", 2), ("db", 3)] {
                    let d = max_diff(&ours[i], &theirs[i]);
                    assert!(d < 1e-4, "{rows}×{d_in}→{d_out} relu {relu}: {what} differs by {d}");
                }
                assert_eq!(
                    conv::with_portable(|| run(true)),
                    ours,
                    "{rows}×{d_in}→{d_out}: the portable path"
                );
                let on =
                    |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap().install(|| run(true));
                assert_eq!(on(1), on(2), "{rows}×{d_in}→{d_out}: the same bits on one and two threads");
            }
        }
    }

    #[test]
    fn dense_chains_give_the_layers_bits_and_gradients_on_any_thread_count() {
        use burn::module::Module;
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(13);
        // (rows, widths): two to six layers (five and six run as a piece of four and one of one
        // or two), one chunk, several, a short last one.
        let cases: [(usize, &[usize]); 6] = [
            (1, &[3, 5, 2]),
            (64, &[8, 16, 8, 4]),
            (130, &[32, 256, 256, 7]),
            (257, &[12, 32, 64, 64, 3]),
            (7, &[1, 1, 1, 1, 1, 1]),
            (65, &[5, 9, 9, 9, 9, 9, 4]),
        ];
        for (rows, widths) in cases {
            let layers: Vec<Linear> = widths
                .windows(2)
                .map(|w| {
                    let mut layer = burn::nn::LinearConfig::new(w[0], w[1]).init(&device);
                    layer.weight = burn::module::Param::from_tensor(random([w[0], w[1]], &mut rng, &device));
                    layer.bias = Some(burn::module::Param::from_tensor(random([w[1]], &mut rng, &device)));
                    layer
                })
                .collect();
            let n = layers.len();
            let x = random([rows, widths[0]], &mut rng, &device);
            let r = random([rows, widths[n]], &mut rng, &device);
            // Which layers are frozen, whether x wants a gradient, the ReLU flags.
            let setups: [(Vec<bool>, bool, Vec<bool>); 4] = [
                (vec![false; n], true, (0..n).map(|i| i + 1 < n).collect()),
                (vec![false; n], false, (0..n).map(|i| i % 2 == 0).collect()),
                ((0..n).map(|i| i == 0).collect(), false, vec![true; n]),
                ((0..n).map(|i| i + 1 < n).collect(), false, vec![false; n]),
            ];
            for (frozen, x_grad, relu) in setups {
                let run = |chained: bool| {
                    let layers: Vec<Linear> = layers
                        .iter()
                        .zip(&frozen)
                        .map(|(l, &f)| if f { l.clone().no_grad() } else { l.clone() })
                        .collect();
                    let x = if x_grad { x.clone().require_grad() } else { x.clone() };
                    let y = if chained {
                        dense_chain(x.clone(), &layers.iter().collect::<Vec<_>>(), &relu)
                    } else {
                        layers.iter().zip(&relu).fold(x.clone(), |h, (l, &f)| linear(h, l, f))
                    };
                    let grads = (y.clone() * r.clone()).sum().backward();
                    let mut out = vec![Some(vals(y)), x.grad(&grads).map(vals)];
                    for l in &layers {
                        out.push(l.weight.val().grad(&grads).map(vals));
                        out.push(l.bias.as_ref().unwrap().val().grad(&grads).map(vals));
                    }
                    out
                };
                let ours = run(true);
                let what = format!("{rows} rows, widths {widths:?}, frozen {frozen:?}, relu {relu:?}");
                assert_eq!(ours, run(false), "{what}: the layers' bits");
                assert_eq!(conv::with_portable(|| run(true)), ours, "{what}: the portable path");
                assert_eq!(ours[1].is_some(), x_grad, "{what}: x's gradient");
                for (l, &f) in frozen.iter().enumerate() {
                    assert_eq!(ours[2 + 2 * l].is_none(), f, "{what}: layer {l}'s gradient");
                }
                let on =
                    |t| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| run(true));
                assert_eq!(on(1), on(2), "{what}: the same bits on one and two threads");
            }
        }
    }

    #[test]
    fn fused_adam_gives_burns_bits_on_any_thread_count_and_reads_its_state() {
        use burn::optim::GradientsParams;
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(11);
        // 40,000 weights: several parallel chunks and a short last one.
        let start = burn::nn::LinearConfig::new(200, 200).init(&device);
        let x = random([7, 200], &mut rng, &device);
        let r = random([7, 200], &mut rng, &device);
        // Steps `steps` (the learning rate falls with the step's number).
        let train = |mut optim: ModuleOptimizer, mut layer: Linear, steps: std::ops::Range<usize>| {
            for step in steps {
                let y = linear(x.clone(), &layer, true);
                let grads = GradientsParams::from_grads((y * r.clone()).sum().backward(), &layer);
                layer = optim.step(1e-2 / (1 + step) as f64, layer, grads);
            }
            (optim, layer)
        };
        let weights = |l: &Linear| [vals(l.weight.val()), vals(l.bias.as_ref().unwrap().val())];
        let burns = || ModuleOptimizer::from(AdamConfig::new().with_epsilon(1e-8).build());
        let (_, theirs) = train(burns(), start.clone(), 0..5);
        let on = |n| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
            pool.install(|| weights(&train(adam(), start.clone(), 0..5).1))
        };
        let ours = on(1);
        assert_ne!(ours, weights(&start), "the steps moved the weights");
        assert_eq!(ours, weights(&theirs), "burn's bits");
        assert_eq!(on(2), ours, "the same bits on two threads");
        // Three steps with one optimiser, its state through bytes, two with the other.
        let (optim, mid) = train(adam(), start.clone(), 0..3);
        let (_, resumed) = train(burns().from_bytes(optim.into_bytes().unwrap()).unwrap(), mid, 3..5);
        assert_eq!(weights(&resumed), ours, "burn's Adam resumes from our state");
        let (optim, mid) = train(burns(), start.clone(), 0..3);
        let (_, resumed) = train(adam().from_bytes(optim.into_bytes().unwrap()).unwrap(), mid, 3..5);
        assert_eq!(weights(&resumed), ours, "ours resumes from burn's");
    }

    #[test]
    fn flatten_chw_is_burns_permute_and_reshape_with_its_gradient() {
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(6);
        for shape in [[3, 4, 5, 6], [1, 1, 1, 1], [9, 4, 4, 32], [2, 3, 1, 7]] {
            let x = random(shape, &mut rng, &device);
            let [b, h, w, c] = shape;
            let r = random([b, c * h * w], &mut rng, &device);
            let run = |fast: bool| {
                let x = x.clone().require_grad();
                let y = if fast {
                    flatten_chw(x.clone())
                } else {
                    x.clone().permute([0, 3, 1, 2]).reshape([b, c * h * w])
                };
                let grads = (y.clone() * r.clone()).sum().backward();
                [vals(y), vals(x.grad(&grads).unwrap())]
            };
            assert_eq!(run(true), run(false), "{shape:?}");
        }
    }

    #[test]
    fn mse_matches_burns_and_repeats_on_any_thread_count() {
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(4);
        let p = random([3, 1, 70, 90], &mut rng, &device);
        let t = random([3, 1, 70, 90], &mut rng, &device);
        // The gradient with respect to the prediction, and to the target where it wants one.
        let run = |fast: bool, target_grad: bool| {
            let p = p.clone().require_grad();
            let t = if target_grad { t.clone().require_grad() } else { t.clone() };
            let l = if fast {
                mse(p.clone(), t.clone())
            } else {
                let d = p.clone() - t.clone();
                (d.clone() * d).mean()
            };
            let grads = (l.clone() * 3.0).backward();
            [Some(vals(l)), p.grad(&grads).map(vals), t.grad(&grads).map(vals)]
        };
        for target_grad in [false, true] {
            let (ours, theirs) = (run(true, target_grad), run(false, target_grad));
            assert_eq!(ours[2].is_some(), target_grad, "the target's gradient");
            for (what, i) in [("loss", 0), ("d pred", 1), ("d target", 2)] {
                let (Some(a), Some(b)) = (&ours[i], &theirs[i]) else { continue };
                assert!(max_diff(a, b) < 1e-6, "{what}: {a:?} vs {b:?}");
            }
        }
        let run = |fast| run(fast, true);
        let on = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap().install(|| run(true));
        assert_eq!(on(1), on(2));
    }

    #[test]
    fn shapes_the_kernels_do_not_take_go_to_burns_ops() {
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(2);
        let x = random([2, 6, 6, 3], &mut rng, &device);
        let b = random([4], &mut rng, &device);
        // A 3 × 3 kernel with padding 3: burn's op computes it, ours declines.
        let spec = ConvSpec { transposed: false, k: 3, s: 1, p: 3 };
        let w = random([4, 3, 3, 3], &mut rng, &device);
        assert!(!conv_supported(&x, &w, &b, spec));
        let ours = vals(conv_nhwc(x.clone(), w.clone(), b.clone(), spec, false));
        assert_eq!(ours, vals(stock(x.clone(), w, b.clone(), spec, false)));
        // Weights for 5 input channels on a 3-channel image: declined, and burn's op refuses it
        // as it refuses it called directly.
        let w5 = random([4, 5, 3, 3], &mut rng, &device);
        let spec = ConvSpec { p: 1, ..spec };
        assert!(!conv_supported(&x, &w5, &b, spec));
        let theirs = std::panic::catch_unwind(|| vals(stock(x.clone(), w5.clone(), b.clone(), spec, false)));
        let ours =
            std::panic::catch_unwind(|| vals(conv_nhwc(x.clone(), w5.clone(), b.clone(), spec, false)));
        assert!(theirs.is_err() && ours.is_err(), "burn's op refuses the shape");
    }

    #[test]
    fn gradients_match_finite_differences() {
        let device = Device::default().autodiff();
        let mut rng = SplitMix64::new(5);
        // (transposed, k, s, p, ci, co): the encoders' and decoders' layers, a 1×1, a stride
        // above the kernel, no padding, the widest padding.
        for (transposed, k, s, p, ci, co) in [
            (false, 3, 2, 1, 3, 9),
            (true, 4, 2, 1, 9, 3),
            (false, 1, 1, 0, 4, 2),
            (false, 2, 3, 0, 2, 3),
            (false, 5, 2, 4, 2, 2),
            (true, 3, 1, 0, 3, 2),
            (true, 2, 3, 1, 2, 4),
        ] {
            let spec = ConvSpec { transposed, k, s, p };
            let x = random([2, 5, 6, ci], &mut rng, &device);
            let wshape = if transposed { [ci, co, k, k] } else { [co, ci, k, k] };
            let w = random(wshape, &mut rng, &device);
            let b = random([co], &mut rng, &device);
            assert!(conv_supported(&x, &w, &b, spec), "{spec:?}: pgvl's kernels take it");
            let r = random(conv_nhwc(x.clone(), w.clone(), b.clone(), spec, false).dims(), &mut rng, &device);
            let [_, dx, dw, _] = run(conv_nhwc, &x, &w, &b, &r, spec, false);
            // Σ y·r in f64 from the f32 outputs, at shifted inputs.
            let loss = |x: &Tensor<4>, w: &Tensor<4>| -> f64 {
                let y = vals(conv_nhwc(x.clone(), w.clone(), b.clone(), spec, false));
                y.iter().zip(vals(r.clone())).map(|(&a, b)| f64::from(a) * f64::from(b)).sum()
            };
            let eps = 1e-2f32;
            let shifted = |t: &Tensor<4>, i: usize, d: f32| {
                let mut v = vals(t.clone());
                v[i] += d;
                Tensor::<4>::from_data(TensorData::new(v, t.dims()), &device)
            };
            for i in (0..dx.len()).step_by(7) {
                let fd = (loss(&shifted(&x, i, eps), &w) - loss(&shifted(&x, i, -eps), &w))
                    / (2.0 * f64::from(eps));
                assert!((fd - f64::from(dx[i])).abs() < 2e-3, "dx[{i}]: {} vs {fd}", dx[i]);
            }
            for i in (0..dw.len()).step_by(5) {
                let fd = (loss(&x, &shifted(&w, i, eps)) - loss(&x, &shifted(&w, i, -eps)))
                    / (2.0 * f64::from(eps));
                assert!((fd - f64::from(dw[i])).abs() < 2e-3, "dw[{i}]: {} vs {fd}", dw[i]);
            }
        }
    }
}
