//! The completion branch's parts: the refinement on the crop, the upsampling of the coarse
//! decoder maps, the window of the full map a reading needs, and the crop by a box.

use burn::module::{Module, Param, RunningState};
use burn::nn::BatchNorm;
use burn::nn::conv::Conv2d;
use burn::tensor::{Device, Tensor, TensorData};

use super::backbone::{bn, conv};
use super::fast::{Folded, conv_bn, floats, fold, on_plain_cpu};
use crate::boxes::NormBox;
use crate::cpu;

/// The completion branch's refinement on the crop:
/// `relu(h + bn_b(conv_b(relu(bn_a(conv_a([h, image]))))))`. `bn_b` starts with γ = 0, so a
/// fresh refinement passes `h` through unchanged and a trained network can be given one
/// ([`CompletionNet::with_refinement`]) without losing what it has learnt.
#[derive(Module, Debug)]
pub struct Refine {
    pub(super) conv_a: Conv2d,
    pub(super) bn_a: BatchNorm,
    pub(super) conv_b: Conv2d,
    pub(super) bn_b: BatchNorm,
    /// Reads the frame's detail (`refine_detail`) rather than the input image's crop.
    pub(super) reads_frame: bool,
    /// `conv_a` and `bn_a` folded for inference.
    #[module(skip)]
    fast_a: Folded,
    /// `conv_b` and `bn_b` folded for inference.
    #[module(skip)]
    fast_b: Folded,
}

impl Refine {
    pub(super) fn new(
        c_hidden: usize,
        c_mid: usize,
        detail: Option<usize>,
        device: &Device,
    ) -> Self {
        let c_image = 3 * detail.map_or(1, |k| k * k);
        let mut bn_b = bn(c_hidden, device);
        bn_b.gamma = Param::from_tensor(Tensor::zeros([c_hidden], device));
        Self {
            conv_a: conv(c_hidden + c_image, c_mid, 3, 1, false, device),
            bn_a: bn(c_mid, device),
            conv_b: conv(c_mid, c_hidden, 3, 1, false, device),
            bn_b,
            reads_frame: detail.is_some(),
            fast_a: None,
            fast_b: None,
        }
    }

    /// The refinement with its convolutions folded for inference.
    pub(super) fn for_inference(self) -> Self {
        Self {
            fast_a: fold(&self.conv_a, Some(&self.bn_a)),
            fast_b: fold(&self.conv_b, Some(&self.bn_b)),
            ..self
        }
    }

    /// The same refinement reading the frame at detail `k` instead of the input image: each
    /// image channel's weights are shared out evenly over its k² sub-pixel channels, so where
    /// the frame's sub-pixels average to the input image's pixel the output is unchanged.
    pub(super) fn reading_detail(mut self, c_hidden: usize, k: usize) -> Self {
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
        self.fast_a = None;
        self
    }

    /// The same refinement `c_mid` wide: the new middle channels start as a fresh
    /// refinement's, and `conv_b` reads them with zero weights, so the output is unchanged
    /// while they still get gradients. A refinement at least that wide is returned as it is.
    pub(super) fn widened(self, c_mid: usize, device: &Device) -> Self {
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
            fast_a: None,
            fast_b: None,
        }
    }

    pub(super) fn forward(&self, hidden: Tensor<4>, images: Tensor<4>) -> Tensor<4> {
        let x = Tensor::cat(vec![hidden.clone(), images], 1);
        let x = conv_bn(&self.conv_a, Some(&self.bn_a), &self.fast_a, x, None, true);
        conv_bn(
            &self.conv_b,
            Some(&self.bn_b),
            &self.fast_b,
            x,
            Some(hidden),
            true,
        )
    }
}

/// Bilinear upsampling by an integer `factor` along the last two axes, pixel-centre
/// sampling with clamped edges (`interpolate`'s bilinear mode without aligned corners):
/// output pixel `f·i + k` is the input at `i + (k + ½)/f − ½`. Built from shifts and
/// weighted sums, which burn `flex` runs faster than its `interpolate` (see
/// docs/experiments/2026-12-17-perception-speed.md).
pub(super) fn upsample_bilinear(t: Tensor<4>, factor: usize) -> Tensor<4> {
    if on_plain_cpu(&t) {
        // Inference on the CPU: the same sums in one pass ([`cpu::upsample_bilinear`]).
        let [b, c, h, w] = t.dims();
        let device = t.device();
        let out = cpu::upsample_bilinear(&floats(t), b * c, h, w, factor);
        return Tensor::from_data(
            TensorData::new(out, [b, c, h * factor, w * factor]),
            &device,
        );
    }
    upsample_bilinear_by_ops(t, factor)
}

/// [`upsample_bilinear`] in burn's tensor ops (training, other backends).
pub(super) fn upsample_bilinear_by_ops(t: Tensor<4>, factor: usize) -> Tensor<4> {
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

/// The completion branch's fused full-resolution maps over a window of the map
/// ([`CompletionNet::branch`]), before the crop.
#[derive(Debug, Clone)]
pub struct Branch {
    /// `[batch, decoder_channels / 2, window.h, window.w]`.
    pub(super) hidden: Tensor<4>,
    /// The window of the input images, when the refinement needs them.
    pub(super) images: Option<Tensor<4>>,
    pub(super) window: MapWindow,
    /// Side of the whole map.
    pub(super) side: usize,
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
/// matrix products with the channels stacked into the rows and then the columns (faster on
/// the CPU than a batched product over channel-repeated matrices; see
/// docs/experiments/2026-12-17-perception-speed.md).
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
