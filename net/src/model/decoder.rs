//! The deconvolution stream's step: upsample, refine, and add the backbone's map of the same
//! stride through a convolutional skip.

use burn::module::Module;
use burn::nn::BatchNorm;
use burn::nn::conv::{Conv2d, ConvTranspose2d, ConvTranspose2dConfig};
use burn::tensor::{Device, Tensor};

use super::backbone::{bn, conv};
use super::fast::{Folded, conv_bn, fold};

/// One step of the deconvolution stream: upsample ×2 by a transposed convolution, refine by a
/// 3×3 convolution, and add the backbone's map of that stride through a 3×3 conv skip.
#[derive(Module, Debug)]
pub struct UpStep {
    deconv: ConvTranspose2d,
    refine: Conv2d,
    refine_bn: BatchNorm,
    skip: Conv2d,
    skip_bn: BatchNorm,
    /// `skip` and `skip_bn` folded for inference.
    #[module(skip)]
    fast_skip: Folded,
    /// `refine` and `refine_bn` folded for inference.
    #[module(skip)]
    fast_refine: Folded,
}

impl UpStep {
    pub(super) fn new(c_in: usize, c_out: usize, c_skip: usize, device: &Device) -> Self {
        Self {
            deconv: ConvTranspose2dConfig::new([c_in, c_out], [2, 2])
                .with_stride([2, 2])
                .init(device),
            refine: conv(c_out, c_out, 3, 1, false, device),
            refine_bn: bn(c_out, device),
            skip: conv(c_skip, c_out, 3, 1, false, device),
            skip_bn: bn(c_out, device),
            fast_skip: None,
            fast_refine: None,
        }
    }

    /// Whether [`for_inference`](Self::for_inference) has folded both convolutions.
    #[cfg(test)]
    pub(super) fn is_prepared(&self) -> bool {
        self.fast_skip.is_some() && self.fast_refine.is_some()
    }

    /// The step with its 3×3 convolutions folded for inference.
    pub(super) fn for_inference(self) -> Self {
        Self {
            fast_skip: fold(&self.skip, Some(&self.skip_bn)),
            fast_refine: fold(&self.refine, Some(&self.refine_bn)),
            ..self
        }
    }

    pub(super) fn forward(&self, x: Tensor<4>, skip: Tensor<4>) -> Tensor<4> {
        let skip = conv_bn(
            &self.skip,
            Some(&self.skip_bn),
            &self.fast_skip,
            skip,
            None,
            false,
        );
        let up = self.deconv.forward(x);
        conv_bn(
            &self.refine,
            Some(&self.refine_bn),
            &self.fast_refine,
            up,
            Some(skip),
            true,
        )
    }
}
