//! The DSSD-inspired completion network (paper §IV-B, DESIGN §3): a ResNet backbone, extra
//! layers, a deconvolution stream with convolutional skip connections, SSD box heads on four
//! decoder scales, and the completion branch (decoder maps upsampled to one size, concatenated,
//! mapped to 2 channels: drill mask and completion) that is cropped by a box and resized.

use burn::config::Config;
use burn::module::{Module, Param, RunningState};
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor, TensorData};

use crate::boxes::{BOXES_PER_CELL, NormBox, default_boxes};
use crate::cpu;

/// The network's shape. Saved beside the weights as `model.json`.
#[derive(Config, Debug, PartialEq)]
pub struct CompletionNetConfig {
    /// ResNet depth: 18 or 34 (basic blocks) or 50 (bottlenecks).
    #[config(default = 18)]
    pub depth: usize,
    /// Channels of the first stage (ResNet's 64); later stages double it.
    #[config(default = 16)]
    pub width: usize,
    /// Side of the square network input, pixels; a multiple of 64 (the extra layer's stride).
    #[config(default = 192)]
    pub input_px: usize,
    /// Channels of the deconvolution stream (half of it at stride 2).
    #[config(default = 32)]
    pub decoder_channels: usize,
    /// Side of the cropped 2-channel output.
    #[config(default = 128)]
    pub target_px: usize,
    /// Stride of the completion branch's full map: 2, or 1 (one more deconvolution step, with
    /// the input image as its skip, so the groove's edges are drawn at the input's resolution).
    #[config(default = 1)]
    pub map_stride: usize,
    /// Channels of the completion branch's refinement: a residual pair of 3×3 convolutions on
    /// the 128² crop of the fused maps and of the input image, so the groove's edges are drawn
    /// on the crop's own pixels rather than resampled from the map's. `None`: no refinement
    /// (also what a `model.json` written before this field means). Needs `map_stride` 1.
    pub refine_channels: Option<usize>,
    /// What image the refinement reads. `Some(k)`: the camera frame itself under the box,
    /// sampled at `k`·`target_px` per side and folded to 3k² channels at `target_px` (each
    /// crop pixel's k×k sub-pixels as channels), so the refinement sees the frame's own
    /// resolution: a 300-px frame has about 200 pixels across the drilling area where the
    /// 192-px input has 130 and the crop 128. `None`: the crop of the network's input image
    /// (also what a `model.json` written before this field means). Needs `refine_channels`.
    pub refine_detail: Option<usize>,
}

/// Why a configuration cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A field is out of range.
    #[error("model config: {field} = {value}: {why}")]
    Field {
        /// Field name.
        field: &'static str,
        /// Its value.
        value: usize,
        /// What it must be.
        why: &'static str,
    },
}

impl CompletionNetConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, value, why| Err(ConfigError::Field { field, value, why });
        if ![18, 34, 50].contains(&self.depth) {
            return bad("depth", self.depth, "must be 18, 34 or 50");
        }
        if self.width == 0 || self.width > 256 {
            return bad("width", self.width, "must be in 1..=256");
        }
        if self.input_px < 64 || !self.input_px.is_multiple_of(64) || self.input_px > 1024 {
            return bad(
                "input_px",
                self.input_px,
                "must be a multiple of 64 in 64..=1024",
            );
        }
        if self.decoder_channels < 2 || !self.decoder_channels.is_multiple_of(2) {
            return bad(
                "decoder_channels",
                self.decoder_channels,
                "must be even, ≥ 2",
            );
        }
        if self.map_stride != 1 && self.map_stride != 2 {
            return bad("map_stride", self.map_stride, "must be 1 or 2");
        }
        if self.map_stride == 1 && !self.decoder_channels.is_multiple_of(4) {
            return bad(
                "decoder_channels",
                self.decoder_channels,
                "must be a multiple of 4 with map_stride 1",
            );
        }
        if let Some(c) = self.refine_channels {
            if c == 0 || c > 256 {
                return bad("refine_channels", c, "must be in 1..=256");
            }
            if self.map_stride != 1 {
                return bad(
                    "map_stride",
                    self.map_stride,
                    "must be 1 with refine_channels",
                );
            }
        }
        if let Some(k) = self.refine_detail {
            if !(1..=4).contains(&k) {
                return bad("refine_detail", k, "must be in 1..=4");
            }
            if self.refine_channels.is_none() {
                return bad("refine_detail", k, "needs refine_channels");
            }
        }
        if self.target_px == 0 || self.target_px > 512 {
            return bad("target_px", self.target_px, "must be in 1..=512");
        }
        Ok(())
    }

    /// Sides of the four feature maps the box heads read (strides 8, 16, 32, 64).
    pub fn head_sides(&self) -> [usize; 4] {
        [8, 16, 32, 64].map(|s| self.input_px / s)
    }

    /// SSD's scales s_k = 0.2 + 0.7 k / 3 of the image side, one per head.
    pub fn head_scales(&self) -> [f32; 4] {
        [0, 1, 2, 3].map(|k| 0.2 + 0.7 * k as f32 / 3.0)
    }

    /// The default boxes, in the order of the heads' outputs.
    pub fn default_boxes(&self) -> Vec<NormBox> {
        default_boxes(&self.head_sides(), &self.head_scales())
    }

    /// Side of the frame crop the refinement reads (`refine_detail`·`target_px`), if it reads
    /// one: see [`crate::data::detail_crop`] and [`crate::data::detail_tensor`].
    pub fn detail_px(&self) -> Option<usize> {
        self.refine_detail.map(|k| k * self.target_px)
    }

    /// Side of the completion branch's full map.
    pub fn map_px(&self) -> usize {
        self.input_px / self.map_stride
    }

    /// The network, freshly initialised on `device`.
    pub fn init(&self, device: &Device) -> Result<CompletionNet, ConfigError> {
        self.validate()?;
        let w = self.width;
        let bottleneck = self.depth == 50;
        let counts = match self.depth {
            18 => [2, 2, 2, 2],
            _ => [3, 4, 6, 3],
        };
        let expansion = if bottleneck { 4 } else { 1 };
        let mut stages = Vec::new();
        let mut channels = w;
        let mut stage_out = [0usize; 4];
        for (s, &count) in counts.iter().enumerate() {
            let mid = w << s;
            let out = mid * expansion;
            let mut blocks = Vec::new();
            for b in 0..count {
                let stride = if b == 0 && s > 0 { 2 } else { 1 };
                blocks.push(Block::new(channels, mid, out, stride, bottleneck, device));
                channels = out;
            }
            stage_out[s] = out;
            stages.push(blocks);
        }
        let d = self.decoder_channels;
        let c5 = stage_out[3];
        let extra_mid = 2 * w;
        let extra_out = 4 * w;
        let lateral: [usize; 4] = [stage_out[3], stage_out[2], stage_out[1], stage_out[0]];
        let mut up = Vec::new();
        for &c in &lateral {
            up.push(UpStep::new(d, d, c, device));
        }
        up.push(UpStep::new(d, d / 2, w, device));
        let fused = if self.map_stride == 1 {
            up.push(UpStep::new(d / 2, d / 4, 3, device));
            d + d / 2 + d / 4
        } else {
            d + d + d / 2
        };
        Ok(CompletionNet {
            stem: conv(3, w, 7, 2, false, device),
            stem_bn: bn(w, device),
            pool: MaxPool2dConfig::new([3, 3])
                .with_strides([2, 2])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(),
            stages,
            extra_a: conv(c5, extra_mid, 1, 1, true, device),
            extra_b: conv(extra_mid, extra_out, 3, 2, true, device),
            top: conv(extra_out, d, 1, 1, false, device),
            top_bn: bn(d, device),
            up,
            heads: (0..4)
                .map(|_| conv(d, BOXES_PER_CELL * 6, 3, 1, true, device))
                .collect(),
            fuse: conv(fused, d / 2, 1, 1, false, device),
            fuse_bn: bn(d / 2, device),
            refine: self
                .refine_channels
                .map(|c| Refine::new(d / 2, c, self.refine_detail, device)),
            to_maps: conv(d / 2, 2, 1, 1, true, device),
        })
    }
}

/// The completion branch's refinement on the crop:
/// `relu(h + bn_b(conv_b(relu(bn_a(conv_a([h, image]))))))`. `bn_b` starts with γ = 0, so a
/// fresh refinement passes `h` through unchanged and a trained network can be given one
/// ([`CompletionNet::with_refinement`]) without losing what it has learnt.
#[derive(Module, Debug)]
pub struct Refine {
    conv_a: Conv2d,
    bn_a: BatchNorm,
    conv_b: Conv2d,
    bn_b: BatchNorm,
    /// Reads the frame's detail (`refine_detail`) rather than the input image's crop.
    reads_frame: bool,
}

impl Refine {
    fn new(c_hidden: usize, c_mid: usize, detail: Option<usize>, device: &Device) -> Self {
        let c_image = 3 * detail.map_or(1, |k| k * k);
        let mut bn_b = bn(c_hidden, device);
        bn_b.gamma = Param::from_tensor(Tensor::zeros([c_hidden], device));
        Self {
            conv_a: conv(c_hidden + c_image, c_mid, 3, 1, false, device),
            bn_a: bn(c_mid, device),
            conv_b: conv(c_mid, c_hidden, 3, 1, false, device),
            bn_b,
            reads_frame: detail.is_some(),
        }
    }

    /// The same refinement reading the frame at detail `k` instead of the input image: each
    /// image channel's weights are shared out evenly over its k² sub-pixel channels, so where
    /// the frame's sub-pixels average to the input image's pixel the output is unchanged.
    fn reading_detail(mut self, c_hidden: usize, k: usize) -> Self {
        if self.reads_frame {
            return self;
        }
        let w = self.conv_a.weight.val();
        let [c_out, _, kh, kw] = w.dims();
        let hidden = w.clone().narrow(1, 0, c_hidden);
        let image = w
            .narrow(1, c_hidden, 3)
            .reshape([c_out, 3, 1, kh * kw])
            .repeat_dim(2, k * k)
            .reshape([c_out, 3 * k * k, kh, kw])
            / (k * k) as f32;
        // A leaf again, so that training can track it.
        self.conv_a.weight = Param::from_tensor(Tensor::cat(vec![hidden, image], 1).detach());
        self.reads_frame = true;
        self
    }

    /// The same refinement `c_mid` wide: the new middle channels start as a fresh
    /// refinement's, and `conv_b` reads them with zero weights, so the output is unchanged
    /// while they still get gradients. A refinement at least that wide is returned as it is.
    fn widened(self, c_mid: usize, device: &Device) -> Self {
        let old = self.conv_a.weight.dims()[0];
        if old >= c_mid {
            return self;
        }
        let c_hidden = self.bn_b.gamma.dims()[0];
        let c_image = self.conv_a.weight.dims()[1] - c_hidden;
        let extra = c_mid - old;
        // Old rows then the fresh one's tail along `dim`, as a trainable leaf.
        fn grow<const D: usize>(
            old: Tensor<D>,
            fresh: Tensor<D>,
            dim: usize,
            n: usize,
        ) -> Tensor<D> {
            let start = fresh.dims()[dim] - n;
            Tensor::cat(vec![old, fresh.narrow(dim, start, n)], dim).detach()
        }
        let mut conv_a = conv(c_hidden + c_image, c_mid, 3, 1, false, device);
        let fresh_a = conv_a.weight.val();
        conv_a.weight = Param::from_tensor(grow(self.conv_a.weight.val(), fresh_a, 0, extra));
        let mut bn_a = bn(c_mid, device);
        bn_a.gamma = Param::from_tensor(grow(self.bn_a.gamma.val(), bn_a.gamma.val(), 0, extra));
        bn_a.beta = Param::from_tensor(grow(self.bn_a.beta.val(), bn_a.beta.val(), 0, extra));
        bn_a.running_mean = RunningState::new(grow(
            self.bn_a.running_mean.value(),
            bn_a.running_mean.value(),
            0,
            extra,
        ));
        bn_a.running_var = RunningState::new(grow(
            self.bn_a.running_var.value(),
            bn_a.running_var.value(),
            0,
            extra,
        ));
        let mut conv_b = self.conv_b;
        let w = conv_b.weight.val();
        let [c_out, _, kh, kw] = w.dims();
        let zeros = Tensor::zeros([c_out, extra, kh, kw], device);
        conv_b.weight = Param::from_tensor(Tensor::cat(vec![w, zeros], 1).detach());
        Self {
            conv_a,
            bn_a,
            conv_b,
            bn_b: self.bn_b,
            reads_frame: self.reads_frame,
        }
    }

    fn forward(&self, hidden: Tensor<4>, images: Tensor<4>) -> Tensor<4> {
        let x = Tensor::cat(vec![hidden.clone(), images], 1);
        let x = conv_bn(&self.conv_a, Some(&self.bn_a), x, None, true);
        conv_bn(&self.conv_b, Some(&self.bn_b), x, Some(hidden), true)
    }
}

/// `bn(conv(x)) + add`, clamped at 0 if `relu_after`, each part where given. A 3×3 convolution with
/// stride 1 on burn `flex` without autodiff (inference) runs as [`cpu::Conv3x3`] with the batch
/// norm folded in and the rest in its epilogue: 3–5 times as fast as flex's own convolution
/// at this network's sizes (e.g. 8 → 8 channels at 96²: 0.16 against 0.83 ms) and without
/// the batch norm's, addition's and clamp's passes over memory. Anything else runs in burn's
/// ops.
fn conv_bn(
    conv: &Conv2d,
    bn: Option<&BatchNorm>,
    x: Tensor<4>,
    add: Option<Tensor<4>>,
    relu_after: bool,
) -> Tensor<4> {
    if on_plain_cpu(&x) && is_same_3x3(conv) {
        let device = x.device();
        let [batch, c_in, h, w] = x.dims();
        let kernel = folded_3x3(conv, bn);
        let c_out = kernel.c_out();
        let x = floats(x);
        let add = add.map(floats);
        let mut out = Vec::with_capacity(batch * c_out * h * w);
        for i in 0..batch {
            let epilogue = cpu::Epilogue {
                add: add
                    .as_deref()
                    .map(|a| &a[i * c_out * h * w..][..c_out * h * w]),
                relu: relu_after,
            };
            out.extend(kernel.forward(&x[i * c_in * h * w..][..c_in * h * w], h, w, epilogue));
        }
        return Tensor::from_data(TensorData::new(out, [batch, c_out, h, w]), &device);
    }
    let y = if is_same_3x3(conv) && conv.bias.is_none() {
        same_3x3(conv, x)
    } else {
        conv.forward(x)
    };
    let y = match bn {
        Some(bn) => bn.forward(y),
        None => y,
    };
    let y = match add {
        Some(a) => y + a,
        None => y,
    };
    if relu_after { relu(y) } else { y }
}

/// Whether `conv` is a 3×3 convolution with stride 1, padding 1, no dilation and one group.
fn is_same_3x3(conv: &Conv2d) -> bool {
    conv.kernel_size == [3, 3]
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && conv.padding == PaddingConfig2d::Explicit(1, 1, 1, 1)
}

/// Whether `t` lives on burn `flex` without autodiff, where [`cpu`]'s kernels can stand in
/// for burn's ops.
fn on_plain_cpu(t: &Tensor<4>) -> bool {
    !t.is_autodiff() && t.device() == Device::flex()
}

/// A tensor's values, row-major.
fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("the network computes in f32")
}

/// `bn(conv(x))` (inference; `conv(x)` alone without `bn`) as one convolution with a bias:
/// each output channel's weights scaled by γ/√(σ² + ε), the bias β + (b − μ)·γ/√(σ² + ε) with
/// b the convolution's own bias (0 without).
///
/// # Panics
/// If `conv` is not [`is_same_3x3`].
fn folded_3x3(conv: &Conv2d, bn: Option<&BatchNorm>) -> cpu::Conv3x3 {
    assert!(is_same_3x3(conv), "a 3×3 convolution, stride 1, padding 1");
    let [c_out, c_in, _, _] = conv.weight.dims();
    let own = conv
        .bias
        .as_ref()
        .map_or_else(|| vec![0.0; c_out], |b| floats(b.val()));
    let mut weight = floats(conv.weight.val());
    let Some(bn) = bn else {
        return cpu::Conv3x3::new(&weight, own, c_in, c_out);
    };
    let gamma = floats(bn.gamma.val());
    let beta = floats(bn.beta.val());
    let mean = floats(bn.running_mean.value());
    let var = floats(bn.running_var.value());
    let scale: Vec<f32> = gamma
        .iter()
        .zip(&var)
        .map(|(g, v)| g / (v + bn.epsilon as f32).sqrt())
        .collect();
    for (co, taps) in weight.chunks_mut(c_in * 9).enumerate() {
        for t in taps {
            *t *= scale[co];
        }
    }
    let bias = (0..c_out)
        .map(|co| beta[co] + (own[co] - mean[co]) * scale[co])
        .collect();
    cpu::Conv3x3::new(&weight, bias, c_in, c_out)
}

/// A bias-free 3×3 convolution, stride 1, padding 1, in burn's ops (training and other
/// backends; [`conv_bn`] has inference on flex), computed the way burn `flex` runs
/// fastest at the refinement's 128²: with at most 8 output channels by
/// [`same_3x3_by_input_groups`] (measured here, ms, im2col / groups: 20 → 4 channels
/// 4.2 / 1.7, 16 → 8 4.9 / 2.9), otherwise as burn runs it (20 → 16: 6.6 / 7.3).
fn same_3x3(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    if conv.weight.dims()[0] <= 8 {
        same_3x3_by_input_groups(conv, x)
    } else {
        conv.forward(x)
    }
}

/// Input channels per part in [`same_3x3_by_input_groups`]: burn `flex` runs convolutions
/// with at most 4 input channels on a direct path that skips im2col.
const DIRECT_CONV_INPUTS: usize = 4;

/// A bias-free 3×3 convolution (stride 1, padding 1) as the sum of convolutions over groups
/// of at most [`DIRECT_CONV_INPUTS`] input channels: the same sum in another order.
fn same_3x3_by_input_groups(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let w = conv.weight.val();
    let c_in = w.dims()[1];
    let options = || ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    let mut sum: Option<Tensor<4>> = None;
    for start in (0..c_in).step_by(DIRECT_CONV_INPUTS) {
        let n = DIRECT_CONV_INPUTS.min(c_in - start);
        let part = conv2d(
            x.clone().narrow(1, start, n),
            w.clone().narrow(1, start, n),
            None,
            options(),
        );
        sum = Some(match sum {
            Some(s) => s + part,
            None => part,
        });
    }
    sum.expect("a convolution has input channels")
}

/// Bilinear upsampling by an integer `factor` along the last two axes, pixel-centre
/// sampling with clamped edges (`interpolate`'s bilinear mode without aligned corners):
/// output pixel `f·i + k` is the input at `i + (k + ½)/f − ½`. Built from shifts and
/// weighted sums, which burn `flex` runs about 1.5× as fast as its `interpolate` (the
/// branch's two maps: 5.0 against 7.6 ms, measured here).
fn upsample_bilinear(t: Tensor<4>, factor: usize) -> Tensor<4> {
    let along = |t: Tensor<4>, axis: usize| -> Tensor<4> {
        let n = t.dims()[axis];
        if n == 1 {
            return t.repeat_dim(axis, factor);
        }
        // Neighbours before and after, the edge repeated.
        let before = Tensor::cat(
            vec![
                t.clone().narrow(axis, 0, 1),
                t.clone().narrow(axis, 0, n - 1),
            ],
            axis,
        );
        let after = Tensor::cat(
            vec![
                t.clone().narrow(axis, 1, n - 1),
                t.clone().narrow(axis, n - 1, 1),
            ],
            axis,
        );
        let phases: Vec<Tensor<4>> = (0..factor)
            .map(|k| {
                let offset = (k as f32 + 0.5) / factor as f32 - 0.5;
                if offset < 0.0 {
                    before.clone() * (-offset) + t.clone() * (1.0 + offset)
                } else {
                    t.clone() * (1.0 - offset) + after.clone() * offset
                }
            })
            .collect();
        let mut dims = t.dims();
        dims[axis] *= factor;
        // Interleave: phase k of input i lands at f·i + k.
        Tensor::stack::<5>(phases, axis + 1).reshape(dims)
    };
    along(along(t, 3), 2)
}

fn conv(c_in: usize, c_out: usize, k: usize, stride: usize, bias: bool, device: &Device) -> Conv2d {
    let p = k / 2;
    Conv2dConfig::new([c_in, c_out], [k, k])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .with_bias(bias)
        .init(device)
}

fn bn(c: usize, device: &Device) -> BatchNorm {
    BatchNormConfig::new(c).init(device)
}

/// A residual block: basic (two 3×3) or bottleneck (1×1, 3×3, 1×1), with a projection when
/// the shape changes.
#[derive(Module, Debug)]
pub struct Block {
    conv_a: Conv2d,
    bn_a: BatchNorm,
    conv_b: Conv2d,
    bn_b: BatchNorm,
    conv_c: Option<Conv2d>,
    bn_c: Option<BatchNorm>,
    project: Option<Conv2d>,
    project_bn: Option<BatchNorm>,
}

impl Block {
    fn new(
        c_in: usize,
        mid: usize,
        out: usize,
        stride: usize,
        bottleneck: bool,
        device: &Device,
    ) -> Self {
        let needs_projection = stride != 1 || c_in != out;
        let (conv_a, conv_b, conv_c) = if bottleneck {
            (
                conv(c_in, mid, 1, 1, false, device),
                conv(mid, mid, 3, stride, false, device),
                Some(conv(mid, out, 1, 1, false, device)),
            )
        } else {
            (
                conv(c_in, mid, 3, stride, false, device),
                conv(mid, out, 3, 1, false, device),
                None,
            )
        };
        Self {
            bn_a: bn(mid, device),
            bn_b: bn(if bottleneck { mid } else { out }, device),
            bn_c: conv_c.as_ref().map(|_| bn(out, device)),
            conv_a,
            conv_b,
            conv_c,
            project: needs_projection.then(|| {
                Conv2dConfig::new([c_in, out], [1, 1])
                    .with_stride([stride, stride])
                    .with_bias(false)
                    .init(device)
            }),
            project_bn: needs_projection.then(|| bn(out, device)),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let shortcut = match (&self.project, &self.project_bn) {
            (Some(p), Some(b)) => b.forward(p.forward(x.clone())),
            _ => x.clone(),
        };
        let y = conv_bn(&self.conv_a, Some(&self.bn_a), x, None, true);
        match (&self.conv_c, &self.bn_c) {
            (Some(c), Some(b)) => {
                let y = conv_bn(&self.conv_b, Some(&self.bn_b), y, None, true);
                relu(b.forward(c.forward(y)) + shortcut)
            }
            _ => conv_bn(&self.conv_b, Some(&self.bn_b), y, Some(shortcut), true),
        }
    }
}

/// One step of the deconvolution stream: upsample ×2 by a transposed convolution, refine by a
/// 3×3 convolution, and add the backbone's map of that stride through a 3×3 conv skip.
#[derive(Module, Debug)]
pub struct UpStep {
    deconv: ConvTranspose2d,
    refine: Conv2d,
    refine_bn: BatchNorm,
    skip: Conv2d,
    skip_bn: BatchNorm,
}

impl UpStep {
    fn new(c_in: usize, c_out: usize, c_skip: usize, device: &Device) -> Self {
        Self {
            deconv: ConvTranspose2dConfig::new([c_in, c_out], [2, 2])
                .with_stride([2, 2])
                .init(device),
            refine: conv(c_out, c_out, 3, 1, false, device),
            refine_bn: bn(c_out, device),
            skip: conv(c_skip, c_out, 3, 1, false, device),
            skip_bn: bn(c_out, device),
        }
    }

    fn forward(&self, x: Tensor<4>, skip: Tensor<4>) -> Tensor<4> {
        let skip = conv_bn(&self.skip, Some(&self.skip_bn), skip, None, false);
        let up = self.deconv.forward(x);
        conv_bn(&self.refine, Some(&self.refine_bn), up, Some(skip), true)
    }
}

/// The network. Build it with [`CompletionNetConfig::init`].
#[derive(Module, Debug)]
pub struct CompletionNet {
    stem: Conv2d,
    stem_bn: BatchNorm,
    pool: MaxPool2d,
    stages: Vec<Vec<Block>>,
    extra_a: Conv2d,
    extra_b: Conv2d,
    top: Conv2d,
    top_bn: BatchNorm,
    up: Vec<UpStep>,
    heads: Vec<Conv2d>,
    fuse: Conv2d,
    fuse_bn: BatchNorm,
    refine: Option<Refine>,
    to_maps: Conv2d,
}

/// What the network says about a batch.
#[derive(Debug, Clone)]
pub struct NetOutput {
    /// Box regression against each default box, `[batch, boxes, 4]`.
    pub loc: Tensor<3>,
    /// Class logits (background, drilling area) per default box, `[batch, boxes, 2]`.
    pub conf: Tensor<3>,
    /// The completion branch over the whole map, to be cropped by boxes
    /// ([`CompletionNet::crops`]).
    pub branch: Branch,
}

impl CompletionNet {
    /// Gives a network without a refinement the fresh (pass-through) one `config` asks for,
    /// on `device`; one whose refinement reads the input image the frame at `config`'s
    /// `refine_detail` (its image weights shared out over the sub-pixels); and a narrower
    /// refinement `config`'s width (new channels that start with no effect). A network that
    /// already has what `config` asks for, or a config without a refinement, is returned as
    /// it is.
    pub fn with_refinement(mut self, config: &CompletionNetConfig, device: &Device) -> Self {
        let hidden = config.decoder_channels / 2;
        if let Some(c) = config.refine_channels {
            let refine = match self.refine.take() {
                None => Refine::new(hidden, c, config.refine_detail, device),
                Some(r) => match config.refine_detail {
                    Some(k) => r.reading_detail(hidden, k),
                    None => r,
                }
                .widened(c, device),
            };
            self.refine = Some(refine);
        }
        self
    }

    /// Runs the network on images `[batch, 3, input_px, input_px]` (normalised by
    /// [`crate::data::normalise`]).
    pub fn forward(&self, images: Tensor<4>) -> NetOutput {
        let trunk = self.trunk(images);
        let side = self.map_side(&trunk.images);
        let branch = self.branch(&trunk, MapWindow::whole(side));
        NetOutput {
            loc: trunk.loc,
            conf: trunk.conf,
            branch,
        }
    }

    /// The stride of the completion branch's full map (1 or 2), from the decoder's steps.
    fn map_stride(&self) -> usize {
        // Strides 32, 16, 8, 4, 2 and, with map_stride 1, 1.
        if self.up.len() == 6 { 1 } else { 2 }
    }

    /// Everything but the completion branch's full-resolution part: the boxes and the decoder
    /// maps that part reads.
    pub fn trunk(&self, images: Tensor<4>) -> Trunk {
        let stem = relu(self.stem_bn.forward(self.stem.forward(images.clone())));
        let mut x = self.pool.forward(stem.clone());
        let mut features = Vec::with_capacity(4);
        for stage in &self.stages {
            for block in stage {
                x = block.forward(x);
            }
            features.push(x.clone());
        }
        let extra = relu(self.extra_b.forward(relu(self.extra_a.forward(x))));
        // Decoder, coarse to fine: strides 64, 32, 16, 8, 4, 2; the step to stride 1 (with
        // map_stride 1) belongs to the branch.
        let mut decoder = vec![relu(self.top_bn.forward(self.top.forward(extra)))];
        let skips = [
            &features[3],
            &features[2],
            &features[1],
            &features[0],
            &stem,
        ];
        for (step, skip) in self.up.iter().zip(skips) {
            let last = decoder.last().expect("decoder starts with the top").clone();
            decoder.push(step.forward(last, skip.clone()));
        }
        // Heads on strides 8, 16, 32, 64 (decoder[3], [2], [1], [0]).
        let mut locs = Vec::new();
        let mut confs = Vec::new();
        for (head, map) in
            self.heads
                .iter()
                .zip([&decoder[3], &decoder[2], &decoder[1], &decoder[0]])
        {
            let out = conv_bn(head, None, map.clone(), None, false);
            let [b, _, h, w] = out.dims();
            let out = out
                .permute([0, 2, 3, 1])
                .reshape([b, h * w * BOXES_PER_CELL, 6]);
            locs.push(out.clone().narrow(2, 0, 4));
            confs.push(out.narrow(2, 4, 2));
        }
        Trunk {
            loc: Tensor::cat(locs, 1),
            conf: Tensor::cat(confs, 1),
            decoder,
            images,
        }
    }

    /// The completion branch over `window` of its full map: the three finest decoder maps at
    /// the finest one's size, fused. Inside the window, farther than [`MapWindow::MARGIN`]
    /// from an edge that is not the map's, the values are those of the whole map.
    pub fn branch(&self, trunk: &Trunk, window: MapWindow) -> Branch {
        let d = &trunk.decoder;
        let n = d.len();
        // `t` has one pixel per `factor` map pixels.
        let part = |t: &Tensor<4>, factor: usize| {
            let [_, _, h, w] = t.dims();
            let (y0, x0) = (window.y0 / factor, window.x0 / factor);
            let (wh, ww) = (window.h / factor, window.w / factor);
            if (y0, x0, wh, ww) == (0, 0, h, w) {
                t.clone()
            } else {
                t.clone().narrow(2, y0, wh).narrow(3, x0, ww)
            }
        };
        let (fine, coarse) = if self.map_stride() == 1 {
            let s2 = part(&d[n - 1], 2);
            let fine = self.up[n - 1].forward(s2.clone(), part(&trunk.images, 1));
            (fine, [s2, part(&d[n - 2], 4)])
        } else {
            (part(&d[n - 1], 1), [part(&d[n - 2], 2), part(&d[n - 3], 4)])
        };
        let [c1, c2] = coarse;
        // The 1×1 fusion of [fine, up×2(c1), up×4(c2)], each part mixed at its own resolution
        // before the upsampling: bilinear upsampling works channel by channel and the fusion
        // pixel by pixel, so the two commute, and the mixed maps have fewer channels to
        // upsample (8 against 24) and the full-resolution sum fewer to read (12 against 28).
        let w = self.fuse.weight.val();
        let (c_fine, c_1, c_2) = (fine.dims()[1], c1.dims()[1], c2.dims()[1]);
        let mix = |t: Tensor<4>, start: usize, n: usize| {
            conv2d(
                t,
                w.clone().narrow(1, start, n),
                None,
                ConvOptions::new([1, 1], [0, 0], [1, 1], 1),
            )
        };
        let fused = mix(fine, 0, c_fine)
            + upsample_bilinear(mix(c1, c_fine, c_1), 2)
            + upsample_bilinear(mix(c2, c_fine + c_1, c_2), 4);
        let hidden = relu(self.fuse_bn.forward(fused));
        Branch {
            hidden,
            images: (self.refine.is_some() && !self.reads_detail()).then(|| part(&trunk.images, 1)),
            window,
            side: self.map_side(&trunk.images),
        }
    }

    /// Whether the refinement reads the frame's detail rather than the input image.
    fn reads_detail(&self) -> bool {
        self.refine.as_ref().is_some_and(|r| r.reads_frame)
    }

    fn map_side(&self, images: &Tensor<4>) -> usize {
        images.dims()[2] / self.map_stride()
    }

    /// The drill mask and completion (0..1) cropped by one box per image (normalised to the
    /// whole input; within the branch's window) and resized to `size`², `[batch, 2, size,
    /// size]`. Without a refinement the full-resolution maps are cropped; with one, the fused
    /// maps and the image are cropped and the refinement and the last convolution run on the
    /// crop's own pixels, so it can undo the blur of resampling the map's grid to the crop's.
    ///
    /// `detail` is the frame under the same boxes for a model with `refine_detail`
    /// ([`crate::data::detail_tensor`], `[batch, 3k², size, size]`) and is ignored by others.
    ///
    /// # Panics
    /// If the model's refinement reads the frame and `detail` is `None`.
    pub fn crops(
        &self,
        branch: Branch,
        boxes: &[NormBox],
        size: usize,
        detail: Option<Tensor<4>>,
    ) -> Tensor<4> {
        let relative: Vec<NormBox> = boxes
            .iter()
            .map(|b| branch.window.relative(b, branch.side))
            .collect();
        match (&self.refine, branch.images) {
            (Some(refine), images) => {
                let images = match images {
                    Some(images) => crop_resize(images, &relative, size),
                    None => detail.expect("this model's refinement reads the frame's detail"),
                };
                let hidden = crop_resize(branch.hidden, &relative, size);
                sigmoid(self.to_maps.forward(refine.forward(hidden, images)))
            }
            (None, _) => crop_resize(
                sigmoid(self.to_maps.forward(branch.hidden)),
                &relative,
                size,
            ),
        }
    }
}

/// The completion branch's fused full-resolution maps over a window of the map
/// ([`CompletionNet::branch`]), before the crop.
#[derive(Debug, Clone)]
pub struct Branch {
    /// `[batch, decoder_channels / 2, window.h, window.w]`.
    hidden: Tensor<4>,
    /// The window of the input images, when the refinement needs them.
    images: Option<Tensor<4>>,
    window: MapWindow,
    /// Side of the whole map.
    side: usize,
}

/// The network before its completion branch's full-resolution part ([`CompletionNet::trunk`]).
#[derive(Debug, Clone)]
pub struct Trunk {
    /// Box regression against each default box, `[batch, boxes, 4]`.
    pub loc: Tensor<3>,
    /// Class logits (background, drilling area) per default box, `[batch, boxes, 2]`.
    pub conf: Tensor<3>,
    /// Decoder maps, strides 64 down to 2.
    decoder: Vec<Tensor<4>>,
    /// The input images.
    images: Tensor<4>,
}

/// A window of the completion branch's full map, in its pixels: columns `x0..x0 + w`, rows
/// `y0..y0 + h`. All four are multiples of [`MapWindow::ALIGN`], so the coarser maps the
/// branch reads are cut at whole pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapWindow {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// Columns.
    pub w: usize,
    /// Rows.
    pub h: usize,
}

impl MapWindow {
    /// The coarsest map the branch reads has one pixel per 4 of the full map.
    pub const ALIGN: usize = 4;
    /// Room around the box for how far the branch sees past a pixel: the last decoder step's
    /// 3×3 convolutions (1 pixel) and the bilinear upsampling of the stride-4 map (one of its
    /// pixels, 4 here), rounded up to the alignment with room to spare. (The refinement runs
    /// on the crop, after the window.)
    pub const MARGIN: usize = 12;

    /// The whole `side`² map.
    pub fn whole(side: usize) -> Self {
        Self {
            x0: 0,
            y0: 0,
            w: side,
            h: side,
        }
    }

    /// The smallest aligned window of a `side`² map (`side` a multiple of
    /// [`ALIGN`](Self::ALIGN)) that holds `bbox` (normalised) with [`MARGIN`](Self::MARGIN)
    /// around it, clipped to the map.
    pub fn around(bbox: &NormBox, side: usize) -> Self {
        let a = Self::ALIGN;
        let lo = |v: f32| {
            let px = (v.clamp(0.0, 1.0) * side as f32).floor() as usize;
            px.saturating_sub(Self::MARGIN) / a * a
        };
        let hi = |v: f32| {
            let px = (v.clamp(0.0, 1.0) * side as f32).ceil() as usize;
            ((px + Self::MARGIN).div_ceil(a) * a).min(side)
        };
        let (x0, y0) = (lo(bbox.x0), lo(bbox.y0));
        let (x1, y1) = (hi(bbox.x1).max(x0 + a), hi(bbox.y1).max(y0 + a));
        Self {
            x0,
            y0,
            w: x1 - x0,
            h: y1 - y0,
        }
    }

    /// `bbox` (normalised to the whole map) normalised to this window.
    pub fn relative(&self, bbox: &NormBox, side: usize) -> NormBox {
        let s = side as f32;
        let x = |v: f32| (v * s - self.x0 as f32) / self.w as f32;
        let y = |v: f32| (v * s - self.y0 as f32) / self.h as f32;
        NormBox {
            x0: x(bbox.x0),
            y0: y(bbox.y0),
            x1: x(bbox.x1),
            y1: y(bbox.y1),
        }
    }
}

/// Bilinear resampling matrix: `size` rows, one per output pixel, over `n` source pixels,
/// for the span `[a, b]` (normalised 0..1 across the source) — pixel-centre sampling with
/// clamped edges, the convention of `trepan_core::perception::crop_resize`.
fn resample_rows(a: f32, b: f32, n: usize, size: usize) -> Vec<f32> {
    let mut m = vec![0.0f32; size * n];
    // Edges clamp to the source pixels inside the span, as the reference crop does.
    let last = n as f32 - 1.0;
    let lo = (a * n as f32).clamp(0.0, last);
    let hi = (b * n as f32 - 1.0).clamp(lo, last);
    for j in 0..size {
        let u = a + (j as f32 + 0.5) / size as f32 * (b - a);
        let s = (u * n as f32 - 0.5).clamp(lo, hi);
        let i0 = s.floor();
        let f = s - i0;
        let i0 = i0 as usize;
        let i1 = (i0 + 1).min(n - 1);
        m[j * n + i0] += 1.0 - f;
        m[j * n + i1] += f;
    }
    m
}

/// Crops each map of `maps` `[batch, c, h, w]` by its box (normalised) and resizes the crop to
/// `size`×`size` bilinearly: `[batch, c, size, size]`. Differentiable: per image, two plain
/// matrix products with the channels stacked into the rows and then the columns (four times
/// faster on the CPU than a batched product over channel-repeated matrices).
pub fn crop_resize(maps: Tensor<4>, boxes: &[NormBox], size: usize) -> Tensor<4> {
    let [batch, c, h, w] = maps.dims();
    assert_eq!(batch, boxes.len(), "one box per map");
    let device = maps.device();
    let crops: Vec<Tensor<4>> = boxes
        .iter()
        .enumerate()
        .map(|(i, bx)| {
            let rows = Tensor::<2>::from_data(
                TensorData::new(resample_rows(bx.y0, bx.y1, h, size), [size, h]),
                &device,
            );
            let cols = Tensor::<2>::from_data(
                TensorData::new(resample_rows(bx.x0, bx.x1, w, size), [size, w]),
                &device,
            )
            .transpose();
            // [c·h, w] · [w, size] → [h, c·size], then [size, h] · that → [size, c, size].
            let by_cols = maps
                .clone()
                .narrow(0, i, 1)
                .reshape([c * h, w])
                .matmul(cols)
                .reshape([c, h, size])
                .swap_dims(0, 1)
                .reshape([h, c * size]);
            rows.matmul(by_cols)
                .reshape([size, c, size])
                .swap_dims(0, 1)
                .reshape([1, c, size, size])
        })
        .collect();
    Tensor::cat(crops, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trepan_core::perception::{PixelBox, crop_resize as reference_crop};

    fn tiny() -> CompletionNetConfig {
        CompletionNetConfig::new()
            .with_width(4)
            .with_input_px(64)
            .with_decoder_channels(4)
            .with_target_px(16)
    }

    #[test]
    fn shapes_match_the_default_boxes() {
        let device = Device::flex();
        let config = tiny();
        let net = config.init(&device).unwrap();
        let out = net.forward(Tensor::zeros([2, 3, 64, 64], &device));
        let boxes = config.default_boxes().len();
        assert_eq!(out.loc.dims(), [2, boxes, 4]);
        assert_eq!(out.conf.dims(), [2, boxes, 2]);
        assert_eq!(out.branch.hidden.dims(), [2, 2, 64, 64]);
        let whole = [NormBox::WHOLE; 2];
        assert_eq!(
            net.crops(out.branch, &whole, 16, None).dims(),
            [2, 2, 16, 16]
        );
        let coarse = config.clone().with_map_stride(2).init(&device).unwrap();
        let out2 = coarse.forward(Tensor::zeros([1, 3, 64, 64], &device));
        assert_eq!(out2.branch.hidden.dims(), [1, 2, 32, 32]);
        let refined = config.with_refine_channels(Some(2)).init(&device).unwrap();
        let out3 = refined.forward(Tensor::zeros([2, 3, 64, 64], &device));
        assert_eq!(
            refined.crops(out3.branch, &whole, 16, None).dims(),
            [2, 2, 16, 16]
        );
        // Heads at strides 8, 16, 32, 64 of 64 px: 8² + 4² + 2² + 1 cells, 4 boxes each.
        assert_eq!(boxes, (64 + 16 + 4 + 1) * 4);
    }

    #[test]
    fn the_fast_upsampling_and_convolution_match_burns_own() {
        use burn::tensor::module::interpolate;
        use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
        let device = Device::flex();
        for (h, w, factor) in [(5, 7, 2), (3, 4, 4), (1, 3, 2), (6, 6, 4)] {
            let v: Vec<f32> = (0..2 * 3 * h * w)
                .map(|k| ((k * 31) % 23) as f32 - 11.0)
                .collect();
            let t = Tensor::<4>::from_data(TensorData::new(v, [2, 3, h, w]), &device);
            let reference = interpolate(
                t.clone(),
                InterpolateOptions::new(InterpolateMode::Bilinear)
                    .with_align_corners(false)
                    .with_output_size([h * factor, w * factor]),
            );
            assert_close(
                upsample_bilinear(t, factor),
                reference,
                &format!("{h}×{w} ×{factor}"),
            );
        }
        for (c_in, c_out) in [(3, 5), (4, 2), (9, 8), (20, 16)] {
            let conv = conv(c_in, c_out, 3, 1, false, &device);
            let v: Vec<f32> = (0..2 * c_in * 11 * 9)
                .map(|k| ((k * 17) % 13) as f32 / 13.0)
                .collect();
            let x = Tensor::<4>::from_data(TensorData::new(v, [2, c_in, 11, 9]), &device);
            let reference = conv.forward(x.clone());
            assert_close(
                same_3x3_by_input_groups(&conv, x.clone()),
                reference.clone(),
                &format!("{c_in} → {c_out} channels by input groups"),
            );
            assert_close(
                same_3x3(&conv, x),
                reference,
                &format!("{c_in} → {c_out} channels"),
            );
        }
    }

    /// A 64 × 64 test image of the tiny network: values (i·13 mod 7)/7 + `offset`.
    fn striped_image(offset: f32, device: &Device) -> Tensor<4> {
        let image: Vec<f32> = (0..3 * 64 * 64)
            .map(|i| ((i * 13) % 7) as f32 / 7.0 + offset)
            .collect();
        Tensor::<4>::from_data(TensorData::new(image, [1, 3, 64, 64]), device)
    }

    /// A box that is neither square nor centred.
    const OFF_CENTRE_BOX: NormBox = NormBox {
        x0: 0.2,
        y0: 0.1,
        x1: 0.7,
        y1: 0.9,
    };

    /// `a` and `b` have the same shape and agree to 10⁻⁵ everywhere.
    fn assert_close(a: Tensor<4>, b: Tensor<4>, what: &str) {
        assert_eq!(a.dims(), b.dims(), "{what}");
        let a = a.into_data().try_to_vec::<f32>().unwrap();
        let b = b.into_data().try_to_vec::<f32>().unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-5, "{what}: {x} vs {y}");
        }
    }

    /// A batch norm with statistics and an affine part away from the identity.
    fn trained_bn(c: usize, device: &Device) -> BatchNorm {
        let v = |f: fn(usize) -> f32| {
            Tensor::<1>::from_data(TensorData::new((0..c).map(f).collect(), [c]), device)
        };
        let mut norm = bn(c, device);
        norm.gamma = Param::from_tensor(v(|i| 0.5 + 0.3 * i as f32));
        norm.beta = Param::from_tensor(v(|i| 0.2 - 0.1 * i as f32));
        norm.running_mean = RunningState::new(v(|i| 0.1 * i as f32 - 0.3));
        norm.running_var = RunningState::new(v(|i| 0.4 + 0.2 * i as f32));
        norm
    }

    #[test]
    fn the_cpu_kernel_path_matches_burns_ops() {
        let device = Device::flex();
        for (c_in, c_out, bias, with_bn, add, relu_after) in [
            (3, 5, false, true, false, true),
            (20, 16, false, true, true, true),
            (8, 8, true, false, false, false),
            (4, 18, true, true, true, false),
        ] {
            let conv = conv(c_in, c_out, 3, 1, bias, &device);
            let norm = trained_bn(c_out, &device);
            let norm = with_bn.then_some(&norm);
            let values = |n: usize, m: usize| -> Vec<f32> {
                (0..n).map(|k| ((k * m) % 19) as f32 / 9.5 - 1.0).collect()
            };
            let x = Tensor::<4>::from_data(
                TensorData::new(values(2 * c_in * 13 * 21, 7), [2, c_in, 13, 21]),
                &device,
            );
            let addend = add.then(|| {
                Tensor::<4>::from_data(
                    TensorData::new(values(2 * c_out * 13 * 21, 11), [2, c_out, 13, 21]),
                    &device,
                )
            });
            // burn's own ops: the convolution, the batch norm's inference, the sum, the clamp.
            let mut want = conv.forward(x.clone());
            if let Some(norm) = norm {
                want = norm.forward(want);
            }
            if let Some(a) = addend.clone() {
                want = want + a;
            }
            if relu_after {
                want = relu(want);
            }
            assert!(on_plain_cpu(&x) && is_same_3x3(&conv));
            let got = conv_bn(&conv, norm, x, addend, relu_after);
            assert_close(got, want, &format!("{c_in} → {c_out}"));
        }
        // With autodiff it stays in burn's ops, and the gradient reaches the input.
        let device = Device::flex().autodiff();
        let conv = conv(2, 3, 3, 1, true, &device);
        let x = Tensor::<4>::ones([1, 2, 4, 4], &device).require_grad();
        assert!(!on_plain_cpu(&x));
        let y = conv_bn(&conv, None, x.clone(), None, false);
        let grads = y.sum().backward();
        assert!(x.grad(&grads).is_some());
    }

    #[test]
    fn the_branch_mixes_before_upsampling_as_the_concatenation_would() {
        let device = Device::flex();
        for config in [tiny(), tiny().with_map_stride(2)] {
            let mut net = config.init(&device).unwrap();
            net.fuse_bn = trained_bn(config.decoder_channels / 2, &device);
            let net = net.valid();
            let image: Vec<f32> = (0..3 * 64 * 64)
                .map(|i| ((i * 29) % 17) as f32 / 8.5 - 1.0)
                .collect();
            let x = Tensor::<4>::from_data(TensorData::new(image, [1, 3, 64, 64]), &device);
            let trunk = net.trunk(x);
            let side = net.map_side(&trunk.images);
            let got = net.branch(&trunk, MapWindow::whole(side)).hidden;
            // The definition: the three maps at one size, concatenated, fused by the 1×1.
            let d = &trunk.decoder;
            let n = d.len();
            let parts = if net.map_stride() == 1 {
                let fine = net.up[n - 1].forward(d[n - 1].clone(), trunk.images.clone());
                vec![
                    fine,
                    upsample_bilinear(d[n - 1].clone(), 2),
                    upsample_bilinear(d[n - 2].clone(), 4),
                ]
            } else {
                vec![
                    d[n - 1].clone(),
                    upsample_bilinear(d[n - 2].clone(), 2),
                    upsample_bilinear(d[n - 3].clone(), 4),
                ]
            };
            let want = relu(net.fuse_bn.forward(net.fuse.forward(Tensor::cat(parts, 1))));
            assert!(want.clone().max().into_scalar::<f32>() > 0.0);
            assert_close(got, want, &format!("map stride {}", config.map_stride));
        }
    }

    #[test]
    fn deeper_backbones_build() {
        let device = Device::flex();
        for depth in [34, 50] {
            let net = tiny().with_depth(depth).init(&device).unwrap();
            let out = net.forward(Tensor::zeros([1, 3, 64, 64], &device));
            assert_eq!(out.branch.hidden.dims(), [1, 2, 64, 64]);
        }
    }

    #[test]
    fn bad_configs_are_named() {
        let e = tiny().with_depth(20).validate().unwrap_err();
        assert!(e.to_string().contains("depth = 20"));
        assert!(tiny().with_input_px(100).validate().is_err());
        let e = tiny().with_refine_channels(Some(0)).validate().unwrap_err();
        assert!(e.to_string().contains("refine_channels = 0"), "{e}");
        let e = tiny()
            .with_refine_channels(Some(4))
            .with_map_stride(2)
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("map_stride = 2"), "{e}");
        let e = tiny().with_refine_detail(Some(2)).validate().unwrap_err();
        assert!(e.to_string().contains("needs refine_channels"), "{e}");
        let e = tiny()
            .with_refine_channels(Some(2))
            .with_refine_detail(Some(5))
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("refine_detail = 5"), "{e}");
    }

    #[test]
    fn a_refinement_moved_to_the_frame_reads_its_sub_pixels_as_the_image() {
        let device = Device::flex();
        let config = tiny().with_refine_channels(Some(3));
        let mut input = config.init(&device).unwrap();
        // A refinement that does something: bn_b's γ away from its pass-through 0.
        let refine = input.refine.as_mut().unwrap();
        refine.bn_b.gamma = Param::from_tensor(Tensor::ones([2], &device));
        let input = input.valid();
        let k = 2;
        let framed_config = config.clone().with_refine_detail(Some(k));
        let framed = input.clone().with_refinement(&framed_config, &device);
        assert!(framed.reads_detail() && !input.reads_detail());
        let x = striped_image(-0.4, &device);
        let b = [OFF_CENTRE_BOX];
        let expected = input
            .crops(input.forward(x.clone()).branch, &b, 16, None)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        // Every sub-pixel equal to the input image's crop pixel: the same output.
        let detail = crop_resize(x.clone(), &b, 16)
            .reshape([1, 3, 1, 16 * 16])
            .repeat_dim(2, k * k)
            .reshape([1, 3 * k * k, 16, 16]);
        let got = framed
            .crops(
                framed.forward(x.clone()).branch,
                &b,
                16,
                Some(detail.clone()),
            )
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (g, e) in got.iter().zip(&expected) {
            assert!((g - e).abs() < 1e-5, "{g} vs {e}");
        }
        // Widened, it still gives the same output.
        let wide_config = framed_config.clone().with_refine_channels(Some(7));
        let wide = framed
            .clone()
            .with_refinement(&wide_config, &device)
            .valid();
        assert_eq!(wide.refine.as_ref().unwrap().conv_a.weight.dims()[0], 7);
        let widened = wide
            .crops(wide.forward(x.clone()).branch, &b, 16, Some(detail.clone()))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (g, e) in widened.iter().zip(&got) {
            assert!((g - e).abs() < 1e-5, "widened: {g} vs {e}");
        }
        assert!(wide_config.init(&device).is_ok());
        // Built from its config, it loads the moved weights and reads the frame.
        let built = framed_config.init(&device).unwrap();
        assert!(built.reads_detail());
        let loaded = built.load_record(framed.clone().into_record()).valid();
        let again = loaded
            .crops(loaded.forward(x).branch, &b, 16, Some(detail))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(again, got);
    }

    #[test]
    fn a_fresh_refinement_passes_the_cropped_maps_through() {
        let device = Device::flex();
        let plain = tiny().init(&device).unwrap().valid();
        let refined_config = tiny().with_refine_channels(Some(3));
        let refined = plain.clone().with_refinement(&refined_config, &device);
        assert!(refined.refine.is_some());
        let x = striped_image(0.0, &device);
        let b = [OFF_CENTRE_BOX];
        // The trained net's last convolution on the crop of its fused maps.
        let hidden = crop_resize(plain.forward(x.clone()).branch.hidden, &b, 16);
        let expected = sigmoid(plain.to_maps.forward(hidden)).into_data();
        let got = refined
            .crops(refined.forward(x.clone()).branch, &b, 16, None)
            .into_data();
        assert_eq!(got, expected);
        // A refinement built with the network has the same shape and loads the same record.
        let built = refined_config.init(&device).unwrap();
        let loaded = built.load_record(refined.clone().into_record()).valid();
        let again = loaded
            .crops(loaded.forward(x).branch, &b, 16, None)
            .into_data();
        assert_eq!(again, got);
    }

    #[test]
    fn a_window_of_the_branch_crops_as_the_whole_map_does() {
        let device = Device::flex();
        let image: Vec<f32> = (0..3 * 128 * 128)
            .map(|k| ((k * 29) % 17) as f32 / 17.0 - 0.5)
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(image, [1, 3, 128, 128]), &device);
        for config in [
            tiny().with_input_px(128).with_refine_channels(Some(2)),
            tiny().with_input_px(128).with_map_stride(2),
        ] {
            let net = config.init(&device).unwrap().valid();
            let trunk = net.trunk(x.clone());
            let side = config.map_px();
            let whole = net.branch(&trunk, MapWindow::whole(side));
            for b in [
                NormBox {
                    x0: 0.3,
                    y0: 0.35,
                    x1: 0.55,
                    y1: 0.61,
                },
                NormBox {
                    x0: 0.0,
                    y0: 0.02,
                    x1: 0.21,
                    y1: 0.3,
                },
                NormBox {
                    x0: 0.81,
                    y0: 0.7,
                    x1: 1.0,
                    y1: 1.0,
                },
            ] {
                let window = MapWindow::around(&b, side);
                assert!(window.w < side && window.h < side, "{window:?}");
                assert_eq!(window.x0 % MapWindow::ALIGN, 0);
                assert_eq!(window.w % MapWindow::ALIGN, 0);
                let part = net.branch(&trunk, window);
                assert_eq!(part.hidden.dims(), [1, 2, window.h, window.w]);
                let expected = net.crops(whole.clone(), &[b], 16, None).into_data();
                let got = net.crops(part, &[b], 16, None).into_data();
                let (e, g) = (
                    expected.try_to_vec::<f32>().unwrap(),
                    got.try_to_vec::<f32>().unwrap(),
                );
                let worst = e
                    .iter()
                    .zip(&g)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f32::max);
                assert!(worst < 1e-5, "{b:?} in {window:?}: differs by {worst}");
            }
        }
    }

    #[test]
    fn crop_matches_core_crop_resize() {
        let device = Device::flex();
        let (w, h) = (20usize, 20usize);
        let map: Vec<f32> = (0..w * h).map(|k| ((k * 37) % 11) as f32 / 10.0).collect();
        let bbox = PixelBox {
            x0: 3,
            y0: 5,
            x1: 17,
            y1: 14,
        };
        let expected = reference_crop(&map, w as u32, &bbox, 8);
        let t = Tensor::<4>::from_data(TensorData::new(map, [1, 1, h, w]), &device);
        let nb = NormBox {
            x0: 3.0 / 20.0,
            y0: 5.0 / 20.0,
            x1: 17.0 / 20.0,
            y1: 14.0 / 20.0,
        };
        let got = crop_resize(t, &[nb], 8)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (g, e) in got.iter().zip(&expected) {
            assert!((g - e).abs() < 1e-5, "{g} vs {e}");
        }
    }
}
