//! The ResNet backbone's pieces: residual blocks (basic or bottleneck) and the convolution
//! and batch norm every part of the network is built from.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use super::fast::{Folded, conv_bn, fold};

pub(super) fn conv(
    c_in: usize,
    c_out: usize,
    k: usize,
    stride: usize,
    bias: bool,
    device: &Device,
) -> Conv2d {
    let p = k / 2;
    Conv2dConfig::new([c_in, c_out], [k, k])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .with_bias(bias)
        .init(device)
}

pub(super) fn bn(c: usize, device: &Device) -> BatchNorm {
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
    /// `conv_a` and `bn_a` folded for inference.
    #[module(skip)]
    fast_a: Folded,
    /// `conv_b` and `bn_b` folded for inference.
    #[module(skip)]
    fast_b: Folded,
}

impl Block {
    pub(super) fn new(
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
            fast_a: None,
            fast_b: None,
        }
    }

    /// The block with its 3×3 convolutions folded for inference.
    pub(super) fn for_inference(self) -> Self {
        Self {
            fast_a: fold(&self.conv_a, Some(&self.bn_a)),
            fast_b: fold(&self.conv_b, Some(&self.bn_b)),
            ..self
        }
    }

    pub(super) fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let shortcut = match (&self.project, &self.project_bn) {
            (Some(p), Some(b)) => b.forward(p.forward(x.clone())),
            _ => x.clone(),
        };
        let y = conv_bn(&self.conv_a, Some(&self.bn_a), &self.fast_a, x, None, true);
        match (&self.conv_c, &self.bn_c) {
            (Some(c), Some(b)) => {
                let y = conv_bn(&self.conv_b, Some(&self.bn_b), &self.fast_b, y, None, true);
                relu(b.forward(c.forward(y)) + shortcut)
            }
            _ => conv_bn(
                &self.conv_b,
                Some(&self.bn_b),
                &self.fast_b,
                y,
                Some(shortcut),
                true,
            ),
        }
    }
}
