//! pgvl's CPU kernels as a burn backend extension on burn-flex: the channels-last convolution and
//! the linear layer, each with its own backward pass under autodiff.

use burn::backend::autodiff::checkpoint::{base::Checkpointer, strategy::CheckpointStrategy};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{
    Autodiff, AutodiffBackend, Backend, ExtensionType, Flex, TensorMetadata, backend_extension,
};
use burn::tensor::TensorData;

use super::adam;
use super::conv::{self as kernel, Geometry, Layer};
use super::dense::{self, Dense};
use super::layout;
use super::loss;

/// The input of [`CpuKernels::dense_chain`]: `x`, then each layer's weight and bias. One variant
/// per length, as burn's backend extensions take a fixed number of tensors per argument.
#[derive(ExtensionType)]
pub(crate) enum Chain<B: Backend> {
    /// Two layers.
    Two(FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>),
    /// Three layers.
    #[rustfmt::skip]
    Three(FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>),
    /// Four layers.
    #[rustfmt::skip]
    Four(FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>),
}

impl<B: Backend> Chain<B> {
    /// `inputs` (`[x, weight_0, bias_0, ...]`, two to four layers) as a chain; `None` for
    /// another length.
    pub(crate) fn new(inputs: Vec<FloatTensor<B>>) -> Option<Self> {
        let n = inputs.len();
        let mut t = inputs.into_iter();
        let mut next = || t.next().expect("counted");
        Some(match n {
            5 => Self::Two(next(), next(), next(), next(), next()),
            7 => Self::Three(next(), next(), next(), next(), next(), next(), next()),
            9 => Self::Four(next(), next(), next(), next(), next(), next(), next(), next(), next()),
            _ => return None,
        })
    }

    /// The tensors in order, and the number of layers.
    fn into_tensors(self) -> (Vec<FloatTensor<B>>, usize) {
        match self {
            Self::Two(x, w0, b0, w1, b1) => (vec![x, w0, b0, w1, b1], 2),
            Self::Three(x, w0, b0, w1, b1, w2, b2) => (vec![x, w0, b0, w1, b1, w2, b2], 3),
            Self::Four(x, w0, b0, w1, b1, w2, b2, w3, b3) => (vec![x, w0, b0, w1, b1, w2, b2, w3, b3], 4),
        }
    }
}

/// pgvl's own kernels for burn-flex.
#[backend_extension(Flex, Autodiff)]
pub(crate) trait CpuKernels: Backend {
    /// A channels-last (NHWC) convolution or transposed convolution with bias and an optional
    /// ReLU: `x` `[n, h, w, ci]`, `weight` in PyTorch's layout, `bias` `[co]` → `[n, oh, ow, co]`.
    #[allow(clippy::too_many_arguments)]
    fn conv_nhwc(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        transposed: bool,
        k: usize,
        s: usize,
        p: usize,
        relu: bool,
    ) -> FloatTensor<Self>;

    /// `x` `[rows, d_in]`, `weight` `[d_in, d_out]`, `bias` `[d_out]` → `x · weight + bias`
    /// `[rows, d_out]`, through a ReLU if `relu`.
    fn linear_fused(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        relu: bool,
    ) -> FloatTensor<Self>;

    /// `x` `[rows, d_0]` through two to four linear layers (a [`Chain`]), layer `l` with
    /// `weight_l` `[d_l, d_{l+1}]` and `bias_l` `[d_{l+1}]`, then a ReLU where `relu[l]` →
    /// `[rows, d_L]` (a [`dense::Chain`]); `relu` past the chain's layers is not read.
    fn dense_chain(#[extension_type] chain: Chain<Self>, relu: [bool; 4]) -> FloatTensor<Self>;

    /// `mean((pred − target)²)` over every element, `[1]`.
    fn mse_loss(pred: FloatTensor<Self>, target: FloatTensor<Self>) -> FloatTensor<Self>;

    /// `x` `[n, h, w, c]` → `[n, c·h·w]`, each image's values in `(c, h, w)` order (PyTorch's
    /// flattening of NCHW features).
    fn flatten_chw(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// One Adam step (`time` counts from 1; the moments' values are not read on the first) →
    /// `(param, moment_1, moment_2)`, all of `param`'s shape.
    #[allow(clippy::too_many_arguments)]
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        beta_1: f32,
        beta_2: f32,
        epsilon: f32,
        time: usize,
        lr: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

/// The f32 values of a flex tensor, borrowed, or from a contiguous copy if it is a strided view.
enum Values<'a> {
    Borrowed(&'a [f32]),
    Copied(FlexTensor),
}

impl std::ops::Deref for Values<'_> {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        match self {
            Self::Borrowed(s) => s,
            Self::Copied(t) => t.as_slice::<f32>().expect("a contiguous f32 tensor"),
        }
    }
}

fn values(t: &FlexTensor) -> Values<'_> {
    match t.as_slice::<f32>() {
        Some(s) => Values::Borrowed(s),
        None => Values::Copied(t.to_contiguous()),
    }
}

/// `t`'s values as an owned contiguous tensor that can be written in place: `t` itself when it
/// owns them alone, from offset 0, else a copy.
fn owned(t: FlexTensor) -> FlexTensor {
    let mut t = if t.is_contiguous() && t.layout().start_offset() == 0 { t } else { t.to_contiguous() };
    let len = t.shape().iter().product::<usize>();
    if t.try_storage_mut::<f32>().is_some_and(|s| s.len() == len) {
        t
    } else {
        tensor(values(&t).to_vec(), t.shape().to_vec())
    }
}

/// The values of an [`owned`] tensor, to write.
fn values_mut(t: &mut FlexTensor) -> &mut [f32] {
    t.try_storage_mut::<f32>().expect("an owned f32 tensor")
}

fn tensor(v: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(v, shape))
}

/// The layer that `x` and `weight` describe.
fn layer(x: &FlexTensor, weight: &FlexTensor, g: Geometry) -> Layer {
    let xs = x.shape();
    let ws = weight.shape();
    let (ci, co) = if g.transposed { (ws[0], ws[1]) } else { (ws[1], ws[0]) };
    Layer { g, n: xs[0], h: xs[1], w: xs[2], ci, co }
}

fn forward(x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor, g: Geometry, relu: bool) -> FlexTensor {
    let l = layer(x, weight, g);
    let y = kernel::forward(&l, &values(x), &values(weight), Some(&values(bias)), relu);
    tensor(y, vec![l.n, l.oh(), l.ow(), l.co])
}

/// The linear layer that `x` and `weight` describe.
fn dense_of(x: &FlexTensor, weight: &FlexTensor) -> Dense {
    let (xs, ws) = (x.shape(), weight.shape());
    Dense { rows: xs[0], d_in: ws[0], d_out: ws[1] }
}

fn linear_forward(x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor, relu: bool) -> FlexTensor {
    let d = dense_of(x, weight);
    let y = dense::forward(&d, &values(x), &values(weight), &values(bias), relu);
    tensor(y, vec![d.rows, d.d_out])
}

/// [`values`] of each of `tensors`.
fn all_values(tensors: &[FlexTensor]) -> Vec<Values<'_>> {
    tensors.iter().map(values).collect()
}

/// Each of `values` as a slice.
fn slices<'a>(values: &'a [Values<'_>]) -> Vec<&'a [f32]> {
    values.iter().map(|v| &**v).collect()
}

/// The chain of linear layers that `x` and `weights` describe.
fn chain_of(x: &FlexTensor, weights: &[FlexTensor], relu: &[bool]) -> dense::Chain {
    let mut widths = vec![x.shape()[1]];
    widths.extend(weights.iter().map(|w| w.shape()[1]));
    dense::Chain { rows: x.shape()[0], widths, relu: relu.to_vec() }
}

/// Every layer's output of the chain `x`, `weights`, `biases`, `relu`.
fn chain_forward(
    x: &FlexTensor,
    weights: &[FlexTensor],
    biases: &[FlexTensor],
    relu: &[bool],
) -> Vec<FlexTensor> {
    let c = chain_of(x, weights, relu);
    let (w, b) = (all_values(weights), all_values(biases));
    let ys = dense::chain_forward(&c, &values(x), &slices(&w), &slices(&b));
    ys.into_iter().zip(&c.widths[1..]).map(|(y, &d)| tensor(y, vec![c.rows, d])).collect()
}

/// `inputs` = `[x, weight_0, bias_0, weight_1, ...]` split into x, the weights and the biases.
fn split_chain<T: Clone>(inputs: &[T]) -> (T, Vec<T>, Vec<T>) {
    let weights = inputs[1..].iter().step_by(2).cloned().collect();
    let biases = inputs[2..].iter().step_by(2).cloned().collect();
    (inputs[0].clone(), weights, biases)
}

/// The last layer's output of the chain `inputs` (`[x, weight_0, bias_0, ...]`).
fn chain_output(inputs: &[FlexTensor], relu: &[bool]) -> FlexTensor {
    let (x, weights, biases) = split_chain(inputs);
    chain_forward(&x, &weights, &biases, relu).pop().expect("a chain has layers")
}

impl CpuKernels for Flex {
    fn dense_chain(chain: Chain<Self>, relu: [bool; 4]) -> FlexTensor {
        let (inputs, layers) = chain.into_tensors();
        chain_output(&inputs, &relu[..layers])
    }

    fn conv_nhwc(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        transposed: bool,
        k: usize,
        s: usize,
        p: usize,
        relu: bool,
    ) -> FlexTensor {
        forward(&x, &weight, &bias, Geometry { transposed, k, s, p }, relu)
    }

    fn linear_fused(x: FlexTensor, weight: FlexTensor, bias: FlexTensor, relu: bool) -> FlexTensor {
        linear_forward(&x, &weight, &bias, relu)
    }

    fn mse_loss(pred: FlexTensor, target: FlexTensor) -> FlexTensor {
        tensor(vec![loss::mse(&values(&pred), &values(&target))], vec![1])
    }

    fn flatten_chw(x: FlexTensor) -> FlexTensor {
        let [n, h, w, c] = dims4(&x);
        tensor(layout::to_chw(&values(&x), n, h * w, c), vec![n, c * h * w])
    }

    fn adam_step(
        param: FlexTensor,
        grad: FlexTensor,
        moment_1: FlexTensor,
        moment_2: FlexTensor,
        beta_1: f32,
        beta_2: f32,
        epsilon: f32,
        time: usize,
        lr: f32,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let (mut p, mut m1, mut m2) = (owned(param), owned(moment_1), owned(moment_2));
        let step = adam::Step { beta_1, beta_2, epsilon, time, lr };
        adam::update(&step, values_mut(&mut p), &values(&grad), values_mut(&mut m1), values_mut(&mut m2));
        (p, m1, m2)
    }
}

/// A rank-4 tensor's shape.
fn dims4(t: &FlexTensor) -> [usize; 4] {
    let s = t.shape();
    [s[0], s[1], s[2], s[3]]
}

#[derive(Debug)]
struct FlattenChwBackward;

impl Backward<Flex, 1> for FlattenChwBackward {
    /// The input's shape `[n, h, w, c]`.
    type State = [usize; 4];

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let [n, h, w, c] = ops.state;
        if let Some(node) = node {
            grads.register::<Flex>(
                node.id,
                tensor(layout::from_chw(&values(&dy), n, h * w, c), vec![n, h, w, c]),
            );
        }
    }
}

/// What the backward pass keeps of the forward one.
#[derive(Debug, Clone)]
struct State {
    x: FlexTensor,
    weight: FlexTensor,
    /// The output, for the ReLU's mask.
    y: Option<FlexTensor>,
    g: Geometry,
}

#[derive(Debug)]
struct ConvNhwcBackward;

impl Backward<Flex, 3> for ConvNhwcBackward {
    type State = State;

    fn backward(self, ops: Ops<State, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let State { x, weight, y, g } = ops.state;
        let l = layer(&x, &weight, g);
        let ys = y.as_ref().map(values);
        let relu = ys.is_some();
        let r = kernel::backward(
            &l,
            &values(&x),
            &values(&weight),
            ys.as_deref().unwrap_or_default(),
            &values(&dy),
            relu,
            node_x.is_some(),
        );
        if let (Some(node), Some(dx)) = (node_x, r.x) {
            grads.register::<Flex>(node.id, tensor(dx, vec![l.n, l.h, l.w, l.ci]));
        }
        if let Some(node) = node_w {
            grads.register::<Flex>(node.id, tensor(r.weight, weight.shape().to_vec()));
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, tensor(r.bias, vec![l.co]));
        }
    }
}

/// What the linear layer's backward pass keeps of the forward one.
#[derive(Debug, Clone)]
struct LinearState {
    x: FlexTensor,
    weight: FlexTensor,
    /// The output, for the ReLU's mask.
    y: Option<FlexTensor>,
}

#[derive(Debug)]
struct LinearBackward;

impl Backward<Flex, 3> for LinearBackward {
    type State = LinearState;

    fn backward(self, ops: Ops<LinearState, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let LinearState { x, weight, y } = ops.state;
        let d = dense_of(&x, &weight);
        let ys = y.as_ref().map(values);
        let r = dense::backward(
            &d,
            &values(&x),
            &values(&weight),
            ys.as_deref().unwrap_or_default(),
            &values(&dy),
            ys.is_some(),
            node_x.is_some(),
        );
        if let (Some(node), Some(dx)) = (node_x, r.x) {
            grads.register::<Flex>(node.id, tensor(dx, vec![d.rows, d.d_in]));
        }
        if let Some(node) = node_w {
            grads.register::<Flex>(node.id, tensor(r.weight, vec![d.d_in, d.d_out]));
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, tensor(r.bias, vec![d.d_out]));
        }
    }
}

/// What a chain's backward pass keeps of the forward one.
#[derive(Debug, Clone)]
struct ChainState {
    x: FlexTensor,
    weights: Vec<FlexTensor>,
    /// Every layer's output: the next layer's input, and the ReLU's mask.
    ys: Vec<FlexTensor>,
    relu: Vec<bool>,
}

/// The backward pass of a chain of `(N − 1) / 2` linear layers, parents `[x, weight_0, bias_0,
/// weight_1, ...]`.
#[derive(Debug)]
struct ChainBackward;

impl<const N: usize> Backward<Flex, N> for ChainBackward {
    type State = ChainState;

    fn backward(self, ops: Ops<ChainState, N>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let dy = grads.consume::<Flex>(&ops.node);
        let ChainState { x, weights, ys, relu } = ops.state;
        let parents = ops.parents;
        let layers = relu.len();
        let need: Vec<bool> =
            (0..layers).map(|l| parents[1 + 2 * l].is_some() || parents[2 + 2 * l].is_some()).collect();
        let c = chain_of(&x, &weights, &relu);
        let (w, y) = (all_values(&weights), all_values(&ys));
        let (w, y) = (slices(&w), slices(&y));
        let r = dense::chain_backward(&c, &values(&x), &w, &y, &values(&dy), &need, parents[0].is_some());
        let [node_x, rest @ ..] = parents.as_slice() else { unreachable!("a chain has an input") };
        if let (Some(node), Some(dx)) = (node_x, r.x) {
            grads.register::<Flex>(node.id, tensor(dx, vec![c.rows, c.widths[0]]));
        }
        for (l, ((dw, db), nodes)) in
            r.weights.into_iter().zip(r.biases).zip(rest.chunks_exact(2)).enumerate()
        {
            if let (Some(node), Some(dw)) = (&nodes[0], dw) {
                grads.register::<Flex>(node.id, tensor(dw, vec![c.widths[l], c.widths[l + 1]]));
            }
            if let (Some(node), Some(db)) = (&nodes[1], db) {
                grads.register::<Flex>(node.id, tensor(db, vec![c.widths[l + 1]]));
            }
        }
    }
}

/// A chain under autodiff: `inputs` `[x, weight_0, bias_0, weight_1, ...]`.
fn chain_tracked<C: CheckpointStrategy, const N: usize>(
    inputs: [FloatTensor<Autodiff<Flex, C>>; N],
    relu: &[bool],
) -> FloatTensor<Autodiff<Flex, C>> {
    let primitives: Vec<FlexTensor> = inputs.iter().map(|t| t.primitive().clone()).collect();
    match ChainBackward.prepare::<C>(inputs.each_ref().map(|t| t.node())).compute_bound().stateful() {
        OpsKind::Tracked(prep) => {
            let (x, weights, biases) = split_chain(&primitives);
            let ys = chain_forward(&x, &weights, &biases, relu);
            let out = ys.last().expect("a chain has layers").clone();
            prep.finish(ChainState { x, weights, ys, relu: relu.to_vec() }, out)
        }
        OpsKind::UnTracked(prep) => prep.finish(chain_output(&primitives, relu)),
    }
}

#[derive(Debug)]
struct MseBackward;

impl Backward<Flex, 2> for MseBackward {
    /// The prediction and the target.
    type State = (FlexTensor, FlexTensor);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node_p, node_t] = ops.parents;
        let g = values(&grads.consume::<Flex>(&ops.node))[0];
        let (p, t) = ops.state;
        let shape = p.shape().to_vec();
        let dp = loss::mse_grad(&values(&p), &values(&t), g);
        if let Some(node) = node_t {
            let dt = dp.iter().map(|v| -v).collect();
            grads.register::<Flex>(node.id, tensor(dt, shape.clone()));
        }
        if let Some(node) = node_p {
            grads.register::<Flex>(node.id, tensor(dp, shape));
        }
    }
}

impl<C: CheckpointStrategy> CpuKernels for Autodiff<Flex, C> {
    fn dense_chain(chain: Chain<Self>, relu: [bool; 4]) -> FloatTensor<Self> {
        // Under autodiff a chain is one op of as many parents as it has tensors.
        match chain {
            Chain::Two(x, w0, b0, w1, b1) => chain_tracked::<C, 5>([x, w0, b0, w1, b1], &relu[..2]),
            Chain::Three(x, w0, b0, w1, b1, w2, b2) => {
                chain_tracked::<C, 7>([x, w0, b0, w1, b1, w2, b2], &relu[..3])
            }
            Chain::Four(x, w0, b0, w1, b1, w2, b2, w3, b3) => {
                chain_tracked::<C, 9>([x, w0, b0, w1, b1, w2, b2, w3, b3], &relu[..4])
            }
        }
    }

    fn flatten_chw(x: FloatTensor<Self>) -> FloatTensor<Self> {
        match FlattenChwBackward.prepare::<C>([x.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let shape = dims4(x.primitive());
                prep.finish(shape, <Flex as CpuKernels>::flatten_chw(x.primitive().clone()))
            }
            OpsKind::UnTracked(prep) => prep.finish(<Flex as CpuKernels>::flatten_chw(x.primitive().clone())),
        }
    }

    /// Untracked: an optimiser step is outside the graph.
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        beta_1: f32,
        beta_2: f32,
        epsilon: f32,
        time: usize,
        lr: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let inner = |t: FloatTensor<Self>| Self::inner(t);
        let (p, m1, m2) = <Flex as CpuKernels>::adam_step(
            inner(param),
            inner(grad),
            inner(moment_1),
            inner(moment_2),
            beta_1,
            beta_2,
            epsilon,
            time,
            lr,
        );
        (Self::from_inner(p), Self::from_inner(m1), Self::from_inner(m2))
    }

    fn mse_loss(pred: FloatTensor<Self>, target: FloatTensor<Self>) -> FloatTensor<Self> {
        let value = |p: &FlexTensor, t: &FlexTensor| tensor(vec![loss::mse(&values(p), &values(t))], vec![1]);
        match MseBackward.prepare::<C>([pred.node(), target.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (p, t) = (pred.primitive().clone(), target.primitive().clone());
                let out = value(&p, &t);
                prep.finish((p, t), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(value(pred.primitive(), target.primitive())),
        }
    }

    fn linear_fused(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        relu: bool,
    ) -> FloatTensor<Self> {
        match LinearBackward.prepare::<C>([x.node(), weight.node(), bias.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (xp, wp) = (x.primitive().clone(), weight.primitive().clone());
                let y = linear_forward(&xp, &wp, bias.primitive(), relu);
                let state = LinearState { x: xp, weight: wp, y: relu.then(|| y.clone()) };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(linear_forward(x.primitive(), weight.primitive(), bias.primitive(), relu))
            }
        }
    }

    fn conv_nhwc(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        transposed: bool,
        k: usize,
        s: usize,
        p: usize,
        relu: bool,
    ) -> FloatTensor<Self> {
        let g = Geometry { transposed, k, s, p };
        match ConvNhwcBackward.prepare::<C>([x.node(), weight.node(), bias.node()]).compute_bound().stateful()
        {
            OpsKind::Tracked(prep) => {
                let (xp, wp) = (x.primitive().clone(), weight.primitive().clone());
                let y = forward(&xp, &wp, bias.primitive(), g, relu);
                let state = State { x: xp, weight: wp, y: relu.then(|| y.clone()), g };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(forward(x.primitive(), weight.primitive(), bias.primitive(), g, relu))
            }
        }
    }
}
