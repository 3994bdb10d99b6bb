//! The DSSD-inspired completion network (paper §IV-B; docs/network.md): a ResNet backbone,
//! extra layers, a deconvolution stream with convolutional skip connections, SSD box heads on
//! four decoder scales, and the completion branch (decoder maps upsampled to one size, fused,
//! mapped to 2 channels: drill mask and completion) that is cropped by a box and resized.
//!
//! The rooms: the shape and its checks ([`config`]), the backbone's blocks (`backbone`), the
//! decoder's steps (`decoder`), the completion branch's parts (`branch`) and the CPU
//! inference fast path (`fast`); here, the network that joins them.

mod backbone;
mod branch;
pub mod config;
mod decoder;
mod fast;
#[cfg(test)]
mod tests;

use burn::module::Module;
use burn::nn::BatchNorm;
use burn::nn::conv::Conv2d;
use burn::nn::pool::MaxPool2d;
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor};

use std::sync::Arc;

use crate::boxes::{BOXES_PER_CELL, NormBox};
use crate::cpu;
use backbone::Block;
use branch::upsample_bilinear;
pub use branch::{Branch, MapWindow, Refine, crop_resize};
pub use config::{CompletionNetConfig, ConfigError};
use decoder::UpStep;
pub use fast::Folded;
use fast::{conv_bn, conv_rows_bn_relu, fold, fold_rows};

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
    /// `heads` folded for inference.
    #[module(skip)]
    fast_heads: Vec<Folded>,
    /// `stem` and `stem_bn` folded for inference.
    #[module(skip)]
    fast_stem: Option<Arc<cpu::ConvRows>>,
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
    /// The network prepared to read images: every 3×3 convolution the CPU kernel runs gets its
    /// batch norm folded into its weights now, once, instead of at every reading. (Burn's
    /// `valid()` puts it in inference mode; this adds the folded kernels, which are not
    /// weights: a network that is trained after this would read with stale ones.)
    pub fn for_inference(self) -> Self {
        Self {
            stages: self
                .stages
                .into_iter()
                .map(|stage| stage.into_iter().map(Block::for_inference).collect())
                .collect(),
            up: self.up.into_iter().map(UpStep::for_inference).collect(),
            fast_heads: self.heads.iter().map(|h| fold(h, None)).collect(),
            fast_stem: fold_rows(&self.stem, Some(&self.stem_bn)),
            refine: self.refine.map(Refine::for_inference),
            ..self
        }
    }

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
        let stem = conv_rows_bn_relu(
            &self.stem,
            &self.stem_bn,
            self.fast_stem.as_ref(),
            images.clone(),
        );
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
        for ((head, folded), map) in self.heads.iter().zip(&self.fast_heads).zip([
            &decoder[3],
            &decoder[2],
            &decoder[1],
            &decoder[0],
        ]) {
            let out = conv_bn(head, None, folded, map.clone(), None, false);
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
