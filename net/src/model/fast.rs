//! The inference fast path on burn `flex`: a 3×3 convolution with its batch norm folded into
//! the weights and the rest (an addition, a ReLU) in the kernel's epilogue ([`cpu::Conv3x3`]),
//! and the bias-free 3×3 convolutions of training as burn runs them fastest.
//!
//! A model prepared for inference holds each eligible convolution's folded kernel
//! ([`Folded`]), made once; training and other backends stay in burn's ops.

use std::sync::Arc;

use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor, TensorData};

use crate::cpu;

/// A convolution's kernel with its batch norm folded in, made once when the model is
/// prepared for inference; `None` in a model being trained (or a convolution the kernel
/// cannot run). Not saved with the weights.
pub type Folded = Option<Arc<cpu::Conv3x3>>;

/// The folded kernel of `bn(conv(x))`, if `conv` is a 3×3 convolution the kernel runs.
pub(super) fn fold(conv: &Conv2d, bn: Option<&BatchNorm>) -> Folded {
    is_same_3x3(conv).then(|| Arc::new(folded_3x3(conv, bn)))
}

/// `bn(conv(x)) + add`, clamped at 0 if `relu_after`, each part where given. A 3×3 convolution with
/// stride 1 on burn `flex` without autodiff (inference) runs as [`cpu::Conv3x3`] with the batch
/// norm folded in and the rest in its epilogue: faster than flex's own convolution at this
/// network's sizes, and without the batch norm's, addition's and clamp's passes over memory
/// (see docs/experiments/2026-12-17-perception-speed.md). Anything else runs in burn's ops.
///
/// `folded` is the kernel [`fold`] made of `conv` and `bn` when the model was prepared for
/// inference ([`CompletionNet::for_inference`](super::CompletionNet::for_inference)); without
/// it the kernel is folded on the spot.
pub(super) fn conv_bn(
    conv: &Conv2d,
    bn: Option<&BatchNorm>,
    folded: &Folded,
    x: Tensor<4>,
    add: Option<Tensor<4>>,
    relu_after: bool,
) -> Tensor<4> {
    if on_plain_cpu(&x) && is_same_3x3(conv) {
        let [_, _, h, w] = x.dims();
        let on_the_spot;
        let kernel = match folded {
            Some(kernel) => kernel.as_ref(),
            None => {
                on_the_spot = folded_3x3(conv, bn);
                &on_the_spot
            }
        };
        let c_out = kernel.c_out();
        let add = add.map(floats);
        return by_image(x, [c_out, h, w], |i, image| {
            let epilogue = cpu::Epilogue {
                add: add
                    .as_deref()
                    .map(|a| &a[i * c_out * h * w..][..c_out * h * w]),
                relu: relu_after,
            };
            kernel.forward(image, h, w, epilogue)
        });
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
pub(super) fn is_same_3x3(conv: &Conv2d) -> bool {
    conv.kernel_size == [3, 3]
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && conv.padding == PaddingConfig2d::Explicit(1, 1, 1, 1)
}

/// Whether `t` lives on burn `flex` without autodiff, where [`cpu`]'s kernels can stand in
/// for burn's ops.
pub(super) fn on_plain_cpu(t: &Tensor<4>) -> bool {
    !t.is_autodiff() && t.device() == Device::flex()
}

/// A tensor's values, row-major.
pub(super) fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("the network computes in f32")
}

/// `bn(conv(x))` (inference; `conv(x)` alone without `bn`) as one convolution with a bias:
/// each output channel's weights scaled by γ/√(σ² + ε), the bias β + (b − μ)·γ/√(σ² + ε) with
/// b the convolution's own bias (0 without). Weights `[c_out, c_in, kh, kw]` and the bias.
fn folded_weights(conv: &Conv2d, bn: Option<&BatchNorm>) -> (Vec<f32>, Vec<f32>) {
    let [c_out, ..] = conv.weight.dims();
    let own = conv
        .bias
        .as_ref()
        .map_or_else(|| vec![0.0; c_out], |b| floats(b.val()));
    let mut weight = floats(conv.weight.val());
    let Some(bn) = bn else {
        return (weight, own);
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
    let per_channel = weight.len() / c_out;
    for (co, taps) in weight.chunks_mut(per_channel).enumerate() {
        for t in taps {
            *t *= scale[co];
        }
    }
    let bias = (0..c_out)
        .map(|co| beta[co] + (own[co] - mean[co]) * scale[co])
        .collect();
    (weight, bias)
}

/// [`folded_weights`] as the 3×3 kernel.
///
/// # Panics
/// If `conv` is not [`is_same_3x3`].
pub(super) fn folded_3x3(conv: &Conv2d, bn: Option<&BatchNorm>) -> cpu::Conv3x3 {
    assert!(is_same_3x3(conv), "a 3×3 convolution, stride 1, padding 1");
    let [c_out, c_in, _, _] = conv.weight.dims();
    let (weight, bias) = folded_weights(conv, bn);
    cpu::Conv3x3::new(&weight, bias, c_in, c_out)
}

/// `bn(conv(x))` folded as [`cpu::ConvRows`], if `conv` is a square convolution with the same
/// stride and padding on every side, no dilation and one group (the stem).
pub(super) fn fold_rows(conv: &Conv2d, bn: Option<&BatchNorm>) -> Option<Arc<cpu::ConvRows>> {
    let [c_out, c_in, kh, kw] = conv.weight.dims();
    let PaddingConfig2d::Explicit(top, left, bottom, right) = conv.padding else {
        return None;
    };
    let square = kh == kw
        && conv.stride[0] == conv.stride[1]
        && [left, bottom, right].iter().all(|&p| p == top)
        && conv.dilation == [1, 1]
        && conv.groups == 1;
    square.then(|| {
        let (weight, bias) = folded_weights(conv, bn);
        Arc::new(cpu::ConvRows::new(
            &weight,
            bias,
            (c_in, c_out),
            kh,
            conv.stride[0],
            top,
        ))
    })
}

/// `relu(bn(conv(x)))`: on burn `flex` without autodiff (inference) as [`cpu::ConvRows`],
/// through `folded` ([`fold_rows`], made when the model was prepared for inference) or folded
/// on the spot; anything else in burn's ops.
pub(super) fn conv_rows_bn_relu(
    conv: &Conv2d,
    bn: &BatchNorm,
    folded: Option<&Arc<cpu::ConvRows>>,
    x: Tensor<4>,
) -> Tensor<4> {
    let kernel = on_plain_cpu(&x)
        .then(|| folded.cloned().or_else(|| fold_rows(conv, Some(bn))))
        .flatten();
    let Some(kernel) = kernel else {
        return relu(bn.forward(conv.forward(x)));
    };
    let [_, _, h, w] = x.dims();
    let (oh, ow) = kernel.output_size(h, w);
    by_image(x, [kernel.c_out(), oh, ow], |_, image| {
        kernel.forward(image, h, w, true)
    })
}

/// Runs `kernel(i, image)` on each image `i` of `x` `[batch, c, h, w]` (row-major, the image's
/// values) and stacks what each returns, `[c_out, oh, ow]` given as `out`, into a tensor on
/// `x`'s device.
fn by_image(
    x: Tensor<4>,
    out: [usize; 3],
    mut kernel: impl FnMut(usize, &[f32]) -> Vec<f32>,
) -> Tensor<4> {
    let device = x.device();
    let [batch, c_in, h, w] = x.dims();
    let x = floats(x);
    let mut values = Vec::with_capacity(batch * out.iter().product::<usize>());
    for (i, image) in x.chunks_exact(c_in * h * w).enumerate() {
        values.extend(kernel(i, image));
    }
    let [c_out, oh, ow] = out;
    Tensor::from_data(TensorData::new(values, [batch, c_out, oh, ow]), &device)
}

/// A bias-free 3×3 convolution, stride 1, padding 1, in burn's ops (training and other
/// backends; [`conv_bn`] has inference on flex), computed the way burn `flex` runs
/// fastest at the refinement's 128²: with at most 8 output channels by
/// [`same_3x3_by_input_groups`], otherwise as burn runs it (see
/// docs/experiments/2026-12-17-perception-speed.md).
pub(super) fn same_3x3(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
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
pub(super) fn same_3x3_by_input_groups(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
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
