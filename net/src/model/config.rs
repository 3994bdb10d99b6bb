//! The network's shape ([`CompletionNetConfig`], saved beside the weights as `model.json`),
//! its checks, and building a fresh network from it.

use burn::config::Config;
use burn::nn::PaddingConfig2d;
use burn::nn::pool::MaxPool2dConfig;
use burn::tensor::Device;

use super::CompletionNet;
use super::backbone::{Block, bn, conv};
use super::branch::Refine;
use super::decoder::UpStep;
use crate::boxes::{BOXES_PER_CELL, NormBox, default_boxes};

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
            fast_heads: vec![None; 4],
            fast_stem: None,
        })
    }
}
