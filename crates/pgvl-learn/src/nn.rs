//! The networks of Fig. 1 and 2, built from burn's `Linear`, `Conv2d` and `ConvTranspose2d`.
//! Weights are initialised from our own seeded generator with PyTorch's default bounds
//! (uniform ±1/√fan_in), so a run is repeatable on every backend.

use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::{Device, Tensor, TensorData};
use pgvl_world::SplitMix64;
use serde::{Deserialize, Serialize};

use crate::cpu::{ConvSpec, conv_nhwc, dense_chain, linear as linear_layer};
use crate::weights::{Named, NamedTensor, WeightMap, join, put_conv, put_linear, take_conv, take_linear};
use crate::{LearnError, Result};

// --- initialisation -----------------------------------------------------------------------

fn uniform(rng: &mut SplitMix64, n: usize, bound: f64) -> Vec<f32> {
    (0..n).map(|_| ((rng.uniform() * 2.0 - 1.0) * bound) as f32).collect()
}

/// A `Linear(d_in, d_out)` with weights drawn from `rng`.
fn linear(d_in: usize, d_out: usize, rng: &mut SplitMix64, device: &Device) -> Linear {
    let mut l = LinearConfig::new(d_in, d_out).init(device);
    let b = 1.0 / (d_in as f64).sqrt();
    l.weight = Param::from_data(TensorData::new(uniform(rng, d_in * d_out, b), [d_in, d_out]), device);
    l.bias = Some(Param::from_data(TensorData::new(uniform(rng, d_out, b), [d_out]), device));
    l
}

/// A 3×3, stride-2, padding-1 convolution (halves H and W).
fn conv_down(c_in: usize, c_out: usize, rng: &mut SplitMix64, device: &Device) -> Conv2d {
    let mut c = Conv2dConfig::new([c_in, c_out], [3, 3])
        .with_stride([2, 2])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(device);
    let b = 1.0 / ((c_in * 9) as f64).sqrt();
    c.weight =
        Param::from_data(TensorData::new(uniform(rng, c_out * c_in * 9, b), [c_out, c_in, 3, 3]), device);
    c.bias = Some(Param::from_data(TensorData::new(uniform(rng, c_out, b), [c_out]), device));
    c
}

/// A 4×4, stride-2, padding-1 transposed convolution (doubles H and W).
fn conv_up(c_in: usize, c_out: usize, rng: &mut SplitMix64, device: &Device) -> ConvTranspose2d {
    let mut c = ConvTranspose2dConfig::new([c_in, c_out], [4, 4])
        .with_stride([2, 2])
        .with_padding([1, 1])
        .init(device);
    let b = 1.0 / ((c_out * 16) as f64).sqrt();
    c.weight =
        Param::from_data(TensorData::new(uniform(rng, c_in * c_out * 16, b), [c_in, c_out, 4, 4]), device);
    c.bias = Some(Param::from_data(TensorData::new(uniform(rng, c_out, b), [c_out]), device));
    c
}

/// The encoder's convolutions: 3×3, stride 2, padding 1.
const DOWN: ConvSpec = ConvSpec { transposed: false, k: 3, s: 2, p: 1 };
/// The decoder's transposed convolutions: 4×4, stride 2, padding 1.
const UP: ConvSpec = ConvSpec { transposed: true, k: 4, s: 2, p: 1 };

/// One layer on channels-last activations: `[B, H, W, C_in] → [B, H', W', C_out]`.
fn conv_layer(
    x: Tensor<4>,
    weight: &Param<Tensor<4>>,
    bias: &Option<Param<Tensor<1>>>,
    spec: ConvSpec,
    relu: bool,
) -> Tensor<4> {
    let weight = weight.val();
    let bias = match bias {
        Some(b) => b.val(),
        None => {
            let c_out = weight.dims()[if spec.transposed { 1 } else { 0 }];
            Tensor::zeros([c_out], &weight.device())
        }
    };
    conv_nhwc(x, weight, bias, spec, relu)
}

// --- MLP ---------------------------------------------------------------------------------------

/// A multilayer perceptron: `Linear` layers with ReLU between them and a linear output.
#[derive(Module, Debug)]
pub struct Mlp {
    /// The layers, named `layers.0`, `layers.1`, ... like a PyTorch `nn.ModuleList`.
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// An MLP with layer widths `sizes` (input first, output last).
    pub fn new(sizes: &[usize], rng: &mut SplitMix64, device: &Device) -> Self {
        Self { layers: sizes.windows(2).map(|w| linear(w[0], w[1], rng, device)).collect() }
    }

    /// `[B, sizes[0]] → [B, sizes[last]]`.
    pub fn forward(&self, h: Tensor<2>) -> Tensor<2> {
        let layers: Vec<&Linear> = self.layers.iter().collect();
        dense_chain(h, &layers, &self.relus()) // [B, sizes[0]] → … → [B, sizes[last]]
    }

    /// Each layer's ReLU flag: every layer but the last.
    fn relus(&self) -> Vec<bool> {
        let n = self.layers.len();
        (0..n).map(|i| i + 1 < n).collect()
    }
}

impl Named for Mlp {
    fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
        for (i, l) in self.layers.iter().enumerate() {
            put_linear(out, &join(prefix, &format!("layers.{i}")), l);
        }
    }

    fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()> {
        for (i, l) in self.layers.iter_mut().enumerate() {
            take_linear(src, &join(prefix, &format!("layers.{i}")), l, device)?;
        }
        Ok(())
    }
}

// --- π_mp ----------------------------------------------------------------------------------------

/// How π_mp's output is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Head {
    /// One output per action component, trained with squared error (Eq. 1).
    Regression,
    /// Three logits per action component for {-1, 0, 1}, trained with cross-entropy, as the
    /// paper's reference code did for the grid (discrete actions only).
    Classification,
    /// One softmax over every combination of {-1, 0, 1} for the action components (the grid's
    /// nine moves), trained with cross-entropy (discrete actions only). Unlike `classification`,
    /// which chooses each component on its own, it acts on the most likely whole move.
    Joint,
    /// A mixture of `modes` Gaussians with diagonal covariance over the normalised action,
    /// trained by negative log-likelihood; it acts on the mean of the most likely component, so
    /// where the data go around both sides of an obstacle it picks a side instead of averaging.
    Mixture,
}

/// The most components of a `joint` head's action (3⁶ = 729 logits).
pub(crate) const MAX_JOINT_COMPONENTS: usize = 6;

/// The most components of a `mixture` head.
pub(crate) const MAX_MODES: usize = 64;

/// The smallest standard deviation of a `mixture` component, in normalised action units (it is
/// added to a softplus, so the likelihood stays bounded on repeated actions).
pub(crate) const MIN_STD: f32 = 0.01;

impl Head {
    /// Network outputs for `du` action components (`modes` components for `mixture`): `du`;
    /// `3·du`; `3^du`; `modes·(1 + 2·du)` (logits, then means, then standard deviations before
    /// the softplus, component-major).
    pub fn outputs(self, du: usize, modes: usize) -> usize {
        match self {
            Self::Regression => du,
            Self::Classification => 3 * du,
            Self::Joint => 3usize.saturating_pow(du.min(u32::MAX as usize) as u32),
            Self::Mixture => modes.saturating_mul(1 + 2 * du),
        }
    }

    /// Whether the head works on normalised actions (regression, mixture) rather than on the
    /// raw {-1, 0, 1} of discrete actions.
    pub fn normalises_actions(self) -> bool {
        matches!(self, Self::Regression | Self::Mixture)
    }
}

/// `modes`' default: five components.
fn default_modes() -> usize {
    5
}

/// The architecture of π_mp (and of the policy head of the image-BC baseline).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Output head.
    pub head: Head,
    /// Components of the `mixture` head (read only by it).
    #[serde(default = "default_modes")]
    pub modes: usize,
    /// How y's obstacle slots are read: with no layers (the default), as one flat vector with
    /// the rest of `[x, y]`; with layers, as a set (see [`SetConfig`]), only in worlds whose y
    /// has slots.
    pub obstacles: SetConfig,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            hidden: vec![128, 128],
            head: Head::Classification,
            modes: default_modes(),
            obstacles: SetConfig::default(),
        }
    }
}

/// π_mp's obstacle-set encoder: every slot of y, with the context `[x, goal]` beside it, goes
/// through one shared MLP whose every layer ends in a ReLU, and the slots' features are pooled
/// by their element-wise maximum, so the order of the obstacles in y makes no difference. The
/// pooled features join `[x, goal]` as the input of π_mp's MLP. An empty slot (all zeros) is one
/// constant input, so it adds the same features however many empty slots there are. With no
/// layers (the default) there is no set encoder.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SetConfig {
    /// Widths of the shared MLP's layers; the last is the pooled feature's length. Empty: no
    /// set encoder, y is read whole.
    pub hidden: Vec<usize>,
    /// Whether each slot's input carries the context `[x, goal]` (true) or the slot alone.
    pub context: bool,
}

impl Default for SetConfig {
    fn default() -> Self {
        Self { hidden: Vec::new(), context: true }
    }
}

impl SetConfig {
    /// Whether there is a set encoder (at least one layer).
    pub fn enabled(&self) -> bool {
        !self.hidden.is_empty()
    }
}

/// Where y's obstacle slots lie: `goal_dim` values of goal, then slots of `slot_width` values
/// each (a world's [`pgvl_world::Layout`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SlotLayout {
    /// The goal's length: `y[..goal_dim]`.
    pub goal_dim: usize,
    /// One slot's length (0: y has no slots).
    pub slot_width: usize,
}

impl SlotLayout {
    /// Whether this is the empty layout (no slots recorded).
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// The slots in a y of `dy` values, or `None` when y is not a goal followed by whole slots.
    pub fn slots(self, dy: usize) -> Option<usize> {
        let rest = dy.checked_sub(self.goal_dim)?;
        (self.slot_width > 0 && rest > 0 && rest % self.slot_width == 0).then(|| rest / self.slot_width)
    }
}

impl PolicyConfig {
    /// Layer widths from `d_in` inputs to the head's outputs for `du` action components.
    pub fn sizes(&self, d_in: usize, du: usize) -> Vec<usize> {
        let mut s = vec![d_in];
        s.extend(&self.hidden);
        s.push(self.head.outputs(du, self.modes));
        s
    }
}

/// The shared MLP of [`SetConfig`] on a batch of slots, every layer with its ReLU.
#[derive(Module, Debug)]
pub struct SetEncoder {
    /// The layers, named like [`Mlp`]'s.
    pub mlp: Mlp,
}

impl SetEncoder {
    /// `[R, d_in] → [R, hidden[last]]`, every value ≥ 0.
    pub fn forward(&self, h: Tensor<2>) -> Tensor<2> {
        let layers: Vec<&Linear> = self.mlp.layers.iter().collect();
        let relus = vec![true; layers.len()];
        dense_chain(h, &layers, &relus) // [R, d_in] → … → [R, hidden[last]]
    }
}

/// How [`PolicyNet`] splits `[x, y]` for its set encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct SetShape {
    /// `[x, goal]`'s length.
    context: usize,
    /// Obstacle slots.
    slots: usize,
    /// Values per slot.
    width: usize,
    /// Whether each slot sees the context.
    with_context: bool,
}

/// π_mp(x, y) → u (paper Section II-B): an MLP on the normalised `[x, y]`, or, with
/// [`PolicyConfig::obstacles`], on `[x, goal]` and the pooled features of y's obstacle slots.
#[derive(Module, Debug)]
pub struct PolicyNet {
    /// The MLP.
    pub mlp: Mlp,
    /// The obstacle-set encoder, where the config has one.
    pub obstacles: Option<SetEncoder>,
    #[module(skip)]
    shape: Option<SetShape>,
}

impl PolicyNet {
    /// A fresh π_mp for `dx + dy` inputs and `du` action components; `layout` says where y's
    /// slots lie and is read only when `cfg.obstacles` is set, which needs a y of a goal and at
    /// least one whole slot.
    pub fn new(
        cfg: &PolicyConfig,
        dx: usize,
        dy: usize,
        du: usize,
        layout: SlotLayout,
        rng: &mut SplitMix64,
        device: &Device,
    ) -> Result<Self> {
        let set = &cfg.obstacles;
        if !set.enabled() {
            return Ok(Self {
                mlp: Mlp::new(&cfg.sizes(dx + dy, du), rng, device),
                obstacles: None,
                shape: None,
            });
        }
        let slots = layout.slots(dy).ok_or_else(|| LearnError::InvalidConfig {
            field: "policy.obstacles".into(),
            value: format!(
                "a y of {dy} values with a goal of {} and slots of {}",
                layout.goal_dim, layout.slot_width
            ),
            expected:
                "a world whose y is a goal followed by obstacle slots (leave `obstacles` out otherwise)"
                    .into(),
        })?;
        if set.hidden.contains(&0) {
            return Err(LearnError::InvalidConfig {
                field: "policy.obstacles.hidden".into(),
                value: format!("{:?}", set.hidden),
                expected: "layer widths of at least 1".into(),
            });
        }
        let context = dx + layout.goal_dim;
        let shape = SetShape { context, slots, width: layout.slot_width, with_context: set.context };
        let mut sizes = vec![layout.slot_width + if set.context { context } else { 0 }];
        sizes.extend(&set.hidden);
        let encoder = SetEncoder { mlp: Mlp::new(&sizes, rng, device) };
        let pooled = *set.hidden.last().unwrap_or(&0);
        let mlp = Mlp::new(&cfg.sizes(context + pooled, du), rng, device);
        Ok(Self { mlp, obstacles: Some(encoder), shape: Some(shape) })
    }

    /// `[B, dx + dy]` (normalised x then y) `→ [B, head outputs]`.
    pub fn forward(&self, xy: Tensor<2>) -> Tensor<2> {
        let (Some(set), Some(s)) = (&self.obstacles, self.shape) else {
            return self.mlp.forward(xy);
        };
        let b = xy.dims()[0];
        let ctx = xy.clone().slice([0..b, 0..s.context]); // [B, dx + goal]
        let slots = xy.slice([0..b, s.context..s.context + s.slots * s.width]); // [B, S·w]
        let slots = slots.reshape([b * s.slots, s.width]); // [B·S, w]
        let rows = if s.with_context {
            let repeated = ctx.clone().unsqueeze_dim::<3>(1).repeat_dim(1, s.slots); // [B, S, c]
            Tensor::cat(vec![repeated.reshape([b * s.slots, s.context]), slots], 1) // [B·S, c + w]
        } else {
            slots
        };
        let features = set.forward(rows); // [B·S, h]
        let h = features.dims()[1];
        let pooled = features.reshape([b, s.slots, h]).max_dim(1).reshape([b, h]); // [B, h]
        self.mlp.forward(Tensor::cat(vec![ctx, pooled], 1)) // [B, c + h] → [B, outputs]
    }
}

impl Named for PolicyNet {
    fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
        self.mlp.export(prefix, out);
        if let Some(set) = &self.obstacles {
            set.mlp.export(&join(prefix, "obstacles"), out);
        }
    }
    fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()> {
        self.mlp.import(prefix, src, device)?;
        if let Some(set) = &mut self.obstacles {
            set.mlp.import(&join(prefix, "obstacles"), src, device)?;
        }
        Ok(())
    }
}

// --- autoencoder ------------------------------------------------------------------------------------

/// The autoencoder's architecture (g_enc and g_dec mirror each other).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderConfig {
    /// Channels of the stride-2 convolutions; each halves the image side, so the side must be
    /// divisible by `2^len`.
    pub channels: Vec<usize>,
    /// Size of the latent z.
    pub latent: usize,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self { channels: vec![8, 16, 32], latent: 32 }
    }
}

impl EncoderConfig {
    /// The feature map side after the convolutions, or an error for images the network cannot take.
    pub fn final_side(&self, h: usize, w: usize) -> Result<(usize, usize)> {
        let f =
            1usize.checked_shl(self.channels.len() as u32).filter(|_| self.channels.len() <= 16).unwrap_or(0);
        if f == 0
            || self.channels.is_empty()
            || self.channels.contains(&0)
            || !h.is_multiple_of(f)
            || !w.is_multiple_of(f)
            || h < f
            || w < f
        {
            return Err(LearnError::InvalidConfig {
                field: "encoder.channels".into(),
                value: format!("{:?}", self.channels),
                expected: format!(
                    "1 to 16 stride-2 layers of at least 1 channel whose total downsampling 2^n divides the {h}×{w} image (e.g. 3 layers for 32×32, 4 for 64×64)"
                ),
            });
        }
        if self.latent == 0 {
            return Err(LearnError::InvalidConfig {
                field: "encoder.latent".into(),
                value: "0".into(),
                expected: "at least 1".into(),
            });
        }
        Ok((h / f, w / f))
    }
}

/// g_enc(I) → z (paper Section II-C): stride-2 convolutions with ReLU, then a linear map.
#[derive(Module, Debug)]
pub struct Encoder {
    /// The convolutions, `convs.0`, `convs.1`, ...
    pub convs: Vec<Conv2d>,
    /// Flattened features → z.
    pub fc: Linear,
}

impl Encoder {
    /// A fresh encoder for `h × w` grayscale images.
    pub fn new(
        cfg: &EncoderConfig,
        h: usize,
        w: usize,
        rng: &mut SplitMix64,
        device: &Device,
    ) -> Result<Self> {
        let (fh, fw) = cfg.final_side(h, w)?;
        let mut c_in = 1;
        let mut convs = Vec::new();
        for &c in &cfg.channels {
            convs.push(conv_down(c_in, c, rng, device));
            c_in = c;
        }
        Ok(Self { convs, fc: linear(c_in * fh * fw, cfg.latent, rng, device) })
    }

    /// `[B, 1, H, W]` (pixels scaled to [0, 1]) `→ [B, latent]`.
    pub fn forward(&self, image: Tensor<4>) -> Tensor<2> {
        linear_layer(self.features(image), &self.fc, false) // [B, fh·fw·c] → [B, latent]
    }

    /// The convolutions' output, flattened: `[B, 1, H, W]` → `[B, c·fh·fw]`, `fc`'s input.
    fn features(&self, image: Tensor<4>) -> Tensor<2> {
        let [b, _, h, w] = image.dims();
        // Channels last between the convolutions; one channel is the same memory either way.
        let mut x = image.reshape([b, h, w, 1]);
        for conv in &self.convs {
            x = conv_layer(x, &conv.weight, &conv.bias, DOWN, true); // [B, H/2^i, W/2^i, c]
        }
        // Flattened in PyTorch's (c, h, w) order, as the exported fc weights expect.
        crate::cpu::flatten_chw(x) // [B, fh·fw·c]
    }

    /// `mlp(forward(image))` as one chain of linear layers (`fc`, then `mlp`'s), so that on the
    /// CPU kernels they run as one operation: `[B, 1, H, W]` → `[B, mlp's outputs]`.
    fn forward_into(&self, image: Tensor<4>, mlp: &Mlp) -> Tensor<2> {
        let mut layers = vec![&self.fc];
        layers.extend(&mlp.layers);
        let mut relu = vec![false];
        relu.extend(mlp.relus());
        dense_chain(self.features(image), &layers, &relu)
    }
}

impl Named for Encoder {
    fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
        for (i, c) in self.convs.iter().enumerate() {
            put_conv(out, &join(prefix, &format!("convs.{i}")), &c.weight, &c.bias);
        }
        put_linear(out, &join(prefix, "fc"), &self.fc);
    }
    fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()> {
        for (i, c) in self.convs.iter_mut().enumerate() {
            take_conv(src, &join(prefix, &format!("convs.{i}")), &mut c.weight, &mut c.bias, device)?;
        }
        take_linear(src, &join(prefix, "fc"), &mut self.fc, device)
    }
}

/// g_dec(z) → I (paper Section II-C): a linear map, then stride-2 transposed convolutions with
/// ReLU between them and a linear output (a sigmoid output trained with a squared error
/// collapsed to all-black output on these sparse images, in every framework tried).
#[derive(Module, Debug)]
pub struct Decoder {
    /// z → the first feature map.
    pub fc: Linear,
    /// The transposed convolutions, `deconvs.0`, ...
    pub deconvs: Vec<ConvTranspose2d>,
    /// Channels of the first feature map.
    pub c0: usize,
    /// Height of the first feature map.
    pub h0: usize,
    /// Width of the first feature map.
    pub w0: usize,
}

impl Decoder {
    /// A fresh decoder mirroring [`Encoder::new`].
    pub fn new(
        cfg: &EncoderConfig,
        h: usize,
        w: usize,
        rng: &mut SplitMix64,
        device: &Device,
    ) -> Result<Self> {
        let (h0, w0) = cfg.final_side(h, w)?;
        let c0 = *cfg.channels.last().expect("checked non-empty");
        let fc = linear(cfg.latent, c0 * h0 * w0, rng, device);
        let mut outs: Vec<usize> = cfg.channels.iter().rev().skip(1).copied().collect();
        outs.push(1);
        let mut c_in = c0;
        let mut deconvs = Vec::new();
        for c in outs {
            deconvs.push(conv_up(c_in, c, rng, device));
            c_in = c;
        }
        Ok(Self { fc, deconvs, c0, h0, w0 })
    }

    /// `[B, latent] → [B, 1, H, W]` (reconstructed pixels in [0, 1] scale).
    pub fn forward(&self, z: Tensor<2>) -> Tensor<4> {
        let b = z.dims()[0];
        let h = linear_layer(z, &self.fc, true).reshape([b, self.c0, self.h0, self.w0]); // [B, c0, h0, w0]
        let mut x = h.permute([0, 2, 3, 1]); // [B, h0, w0, c0], channels last
        let last = self.deconvs.len() - 1;
        for (i, d) in self.deconvs.iter().enumerate() {
            x = conv_layer(x, &d.weight, &d.bias, UP, i < last); // side doubles
        }
        let [b, h, w, c] = x.dims();
        if c == 1 {
            x.reshape([b, 1, h, w]) // one channel: the same memory in either layout
        } else {
            x.permute([0, 3, 1, 2]) // [B, C, H, W]
        }
    }
}

impl Named for Decoder {
    fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
        put_linear(out, &join(prefix, "fc"), &self.fc);
        for (i, d) in self.deconvs.iter().enumerate() {
            put_conv(out, &join(prefix, &format!("deconvs.{i}")), &d.weight, &d.bias);
        }
    }
    fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()> {
        take_linear(src, &join(prefix, "fc"), &mut self.fc, device)?;
        for (i, d) in self.deconvs.iter_mut().enumerate() {
            take_conv(src, &join(prefix, &format!("deconvs.{i}")), &mut d.weight, &mut d.bias, device)?;
        }
        Ok(())
    }
}

// --- latent mapping and the visuomotor policy ---------------------------------------------------

/// f_latent(z) → y, or → (x, y) for the /xy variants (paper Section II-D), in π_mp's
/// normalised input space.
#[derive(Module, Debug)]
pub struct LatentMap {
    /// The MLP.
    pub mlp: Mlp,
}

impl LatentMap {
    /// A fresh map from `latent` to `d_out` through `hidden` layers.
    pub fn new(latent: usize, hidden: &[usize], d_out: usize, rng: &mut SplitMix64, device: &Device) -> Self {
        let mut sizes = vec![latent];
        sizes.extend(hidden);
        sizes.push(d_out);
        Self { mlp: Mlp::new(&sizes, rng, device) }
    }

    /// `[B, latent] → [B, d_out]`.
    pub fn forward(&self, z: Tensor<2>) -> Tensor<2> {
        self.mlp.forward(z)
    }
}

/// π_img(x, I) = π_mp(x, f_latent(g_enc(I))) (Eq. 3). In the /xy variants f_latent predicts
/// both x and y from the image, and π_mp takes those predictions: π_mp(f_latent(g_enc(I))).
#[derive(Module, Debug)]
pub struct Visuomotor {
    /// g_enc.
    pub encoder: Encoder,
    /// f_latent.
    pub latent: LatentMap,
    /// π_mp.
    pub policy: PolicyNet,
    /// Whether f_latent predicts (x, y) rather than y.
    #[module(skip)]
    pub xy: bool,
}

impl Visuomotor {
    /// `x`: `[B, dx]` normalised robot state; `z`: `[B, latent]` → `[B, head outputs]`.
    pub fn forward_latent(&self, x: Tensor<2>, z: Tensor<2>) -> Tensor<2> {
        let l = self.latent.forward(z); // [B, dy] or [B, dx + dy]
        let input = if self.xy { l } else { Tensor::cat(vec![x, l], 1) }; // [B, dx + dy]
        self.policy.forward(input)
    }

    /// `x`: `[B, dx]` normalised; `image`: `[B, 1, H, W]` in [0, 1] → `[B, head outputs]`.
    pub fn forward(&self, x: Tensor<2>, image: Tensor<4>) -> Tensor<2> {
        // f_latent(g_enc(I)), g_enc's last layer and f_latent's as one chain.
        let l = self.encoder.forward_into(image, &self.latent.mlp); // [B, dy] or [B, dx + dy]
        let input = if self.xy { l } else { Tensor::cat(vec![x, l], 1) }; // [B, dx + dy]
        self.policy.forward(input)
    }
}

impl Named for Visuomotor {
    fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
        self.encoder.export(&join(prefix, "encoder"), out);
        self.latent.mlp.export(&join(prefix, "latent"), out);
        self.policy.export(&join(prefix, "policy"), out);
    }
    fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()> {
        self.encoder.import(&join(prefix, "encoder"), src, device)?;
        self.latent.mlp.import(&join(prefix, "latent"), src, device)?;
        self.policy.import(&join(prefix, "policy"), src, device)
    }
}

/// `Named` for a network made of `encoder` and `head`, saved as `encoder.*` and `head.*`.
macro_rules! named_encoder_head {
    ($t:ty) => {
        impl Named for $t {
            fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
                self.encoder.export(&join(prefix, "encoder"), out);
                self.head.export(&join(prefix, "head"), out);
            }
            fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()> {
                self.encoder.import(&join(prefix, "encoder"), src, device)?;
                self.head.import(&join(prefix, "head"), src, device)
            }
        }
    };
}

// --- baselines -------------------------------------------------------------------------------------

/// Behavioural cloning from images (baseline of Section III): a conv encoder, its features
/// concatenated with x, then an MLP to the action head.
#[derive(Module, Debug)]
pub struct ImageBc {
    /// The image encoder (same architecture as g_enc, trained from scratch).
    pub encoder: Encoder,
    /// `[z, x]` → head outputs.
    pub head: Mlp,
}

impl ImageBc {
    /// `x`: `[B, dx]` normalised; `image`: `[B, 1, H, W]` → `[B, head outputs]`.
    pub fn forward(&self, x: Tensor<2>, image: Tensor<4>) -> Tensor<2> {
        let z = self.encoder.forward(image); // [B, latent]
        self.head.forward(Tensor::cat(vec![z, x], 1)) // [B, latent + dx] → [B, outputs]
    }
}

named_encoder_head!(ImageBc);

/// The environment decoder (baseline of Section III-A): I → y trained on labelled pairs;
/// its prediction feeds the frozen π_mp.
#[derive(Module, Debug)]
pub struct EnvDecoder {
    /// The image encoder.
    pub encoder: Encoder,
    /// z → normalised y.
    pub head: Mlp,
}

impl EnvDecoder {
    /// `[B, 1, H, W] → [B, dy]` (normalised y).
    pub fn forward(&self, image: Tensor<4>) -> Tensor<2> {
        self.encoder.forward_into(image, &self.head)
    }
}

named_encoder_head!(EnvDecoder);

/// The autoencoder as one module, for Eq. 2.
#[derive(Module, Debug)]
pub(crate) struct Autoencoder {
    pub(crate) encoder: Encoder,
    pub(crate) decoder: Decoder,
}

impl Autoencoder {
    /// `[B, 1, H, W] → [B, 1, H, W]`.
    pub(crate) fn forward(&self, image: Tensor<4>) -> Tensor<4> {
        self.decoder.forward(self.encoder.forward(image))
    }
}

impl Named for Autoencoder {
    fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
        self.encoder.export(&join(prefix, "encoder"), out);
        self.decoder.export(&join(prefix, "decoder"), out);
    }
    fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()> {
        self.encoder.import(&join(prefix, "encoder"), src, device)?;
        self.decoder.import(&join(prefix, "decoder"), src, device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAYOUT: SlotLayout = SlotLayout { goal_dim: 2, slot_width: 3 };
    /// dx, and dy for four slots.
    const DX: usize = 2;
    const DY: usize = 2 + 4 * 3;

    fn set_net(context: bool, device: &Device) -> PolicyNet {
        let cfg = PolicyConfig {
            hidden: vec![16],
            head: Head::Regression,
            obstacles: SetConfig { hidden: vec![8, 8], context },
            ..PolicyConfig::default()
        };
        PolicyNet::new(&cfg, DX, DY, 2, LAYOUT, &mut SplitMix64::new(3), device).unwrap()
    }

    fn run(net: &PolicyNet, rows: &[Vec<f32>], device: &Device) -> Vec<f32> {
        let flat: Vec<f32> = rows.concat();
        let t = Tensor::from_data(TensorData::new(flat, [rows.len(), DX + DY]), device);
        net.forward(t).into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
    }

    /// `[x, goal, slots…]` with the slots in the order `order`.
    fn row(order: [usize; 4]) -> Vec<f32> {
        let slots = [[0.5, -1.0, 2.0], [1.5, 0.25, -0.75], [0.0, 0.0, 0.0], [-2.0, 1.0, 0.5]];
        let mut r = vec![0.3, -0.7, 1.1, 0.2];
        for i in order {
            r.extend(slots[i]);
        }
        r
    }

    #[test]
    fn the_set_encoder_ignores_the_order_of_the_slots_but_reads_them() {
        let device = crate::device().inner();
        for context in [true, false] {
            let net = set_net(context, &device);
            let out = run(&net, &[row([0, 1, 2, 3]), row([3, 2, 1, 0]), row([2, 0, 3, 1])], &device);
            for k in 0..2 {
                for b in 1..3 {
                    let (a, o) = (out[k], out[b * 2 + k]);
                    assert!((a - o).abs() <= 1e-6 * a.abs().max(1.0), "context {context}: {a} vs {o}");
                }
            }
            let mut moved = row([0, 1, 2, 3]);
            moved[DX + LAYOUT.goal_dim] += 1.0; // the first slot's first value
            let other = run(&net, &[moved], &device);
            assert!(other.iter().zip(&out).any(|(a, b)| a != b), "context {context}: a slot changed nothing");
        }
    }

    #[test]
    fn the_set_encoder_round_trips_its_weights_by_name() {
        let device = crate::device().inner();
        let net = set_net(true, &device);
        let mut named = Vec::new();
        net.export("policy", &mut named);
        let names: Vec<&str> = named.iter().map(|t| t.name.as_str()).collect();
        assert!(names.contains(&"policy.obstacles.layers.1.weight"), "{names:?}");
        assert!(names.contains(&"policy.layers.0.weight"), "{names:?}");
        let map = WeightMap::from_tensors(named);
        let mut fresh = PolicyNet::new(
            &PolicyConfig {
                hidden: vec![16],
                head: Head::Regression,
                obstacles: SetConfig { hidden: vec![8, 8], context: true },
                ..PolicyConfig::default()
            },
            DX,
            DY,
            2,
            LAYOUT,
            &mut SplitMix64::new(99),
            &device,
        )
        .unwrap();
        let rows = [row([0, 1, 2, 3])];
        assert_ne!(run(&fresh, &rows, &device), run(&net, &rows, &device));
        fresh.import("policy", &map, &device).unwrap();
        assert_eq!(run(&fresh, &rows, &device), run(&net, &rows, &device));
    }

    #[test]
    fn a_set_encoder_needs_a_y_of_whole_slots() {
        let device = crate::device().inner();
        let cfg = PolicyConfig {
            obstacles: SetConfig { hidden: vec![4], context: true },
            ..PolicyConfig::default()
        };
        for layout in [SlotLayout::default(), SlotLayout { goal_dim: 2, slot_width: 5 }] {
            let err = PolicyNet::new(&cfg, DX, DY, 2, layout, &mut SplitMix64::new(0), &device).unwrap_err();
            assert!(err.to_string().contains("policy.obstacles"), "{err}");
        }
        assert_eq!(LAYOUT.slots(DY), Some(4));
        assert_eq!(LAYOUT.slots(2), None, "a goal alone has no slots");
    }
}
