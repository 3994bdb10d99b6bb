//! Inference: boxes after non-maximum suppression and the 2-channel crop by a box.

use std::path::Path;

use burn::module::Module;
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor};

use crate::boxes::{NormBox, decode, nms};
use crate::data::{images_tensor, resize_rgb};
use crate::model::{CompletionNet, CompletionNetConfig, crop_resize};
use crate::store::{self, ModelError};

/// Candidates below this confidence are dropped before NMS.
pub const MIN_SCORE: f32 = 0.01;
/// NMS overlap.
pub const NMS_IOU: f32 = 0.45;
/// Boxes kept per image.
pub const KEEP: usize = 10;

/// The network's reading of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// Boxes by descending confidence (normalised coordinates of the image).
    pub detections: Vec<(NormBox, f32)>,
    /// Drill mask cropped by the best box, `target_px`² (empty without a box).
    pub drill: Vec<f32>,
    /// Completion cropped by the best box, `target_px`².
    pub completion: Vec<f32>,
}

/// A trained network ready to read images on the CPU.
#[derive(Debug, Clone)]
pub struct Predictor {
    net: CompletionNet,
    config: CompletionNetConfig,
    priors: Vec<NormBox>,
    device: Device,
}

impl Predictor {
    /// Opens a model directory (burn `flex`, the CPU).
    pub fn open(dir: &Path) -> Result<Self, ModelError> {
        let device = Device::flex();
        let (config, net) = store::open(dir, &device)?;
        Ok(Self::new(net, config, device))
    }

    /// From a network (put into inference mode) on `device`.
    pub fn new(net: CompletionNet, config: CompletionNetConfig, device: Device) -> Self {
        Self {
            priors: config.default_boxes(),
            net: net.valid(),
            config,
            device,
        }
    }

    /// The network's shape.
    pub fn config(&self) -> &CompletionNetConfig {
        &self.config
    }

    /// Runs the network on RGB images already at `input_px`²: boxes per image and the full
    /// maps `[b, 2, input/2, input/2]`.
    pub fn run(&self, rgbs: &[&[u8]]) -> (Vec<Vec<(NormBox, f32)>>, Tensor<4>) {
        let out = self
            .net
            .forward(images_tensor(rgbs, self.config.input_px, &self.device));
        let [b, p, _] = out.loc.dims();
        let loc = out.loc.into_data().try_to_vec::<f32>().expect("f32");
        let score = softmax(out.conf, 2)
            .narrow(2, 1, 1)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        let detections = (0..b)
            .map(|i| {
                let candidates = (0..p)
                    .filter(|&k| score[i * p + k] >= MIN_SCORE)
                    .map(|k| {
                        let o = &loc[(i * p + k) * 4..(i * p + k + 1) * 4];
                        let bx = decode(&[o[0], o[1], o[2], o[3]], &self.priors[k]).clipped();
                        (bx, score[i * p + k])
                    })
                    .collect();
                nms(candidates, NMS_IOU, KEEP)
            })
            .collect();
        (detections, out.maps)
    }

    /// Crops full maps by one box per image: `(drill, completion)` per image.
    pub fn crops(&self, maps: Tensor<4>, boxes: &[NormBox]) -> Vec<(Vec<f32>, Vec<f32>)> {
        let t = self.config.target_px;
        let data = crop_resize(maps, boxes, t)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        data.chunks_exact(2 * t * t)
            .map(|c| (c[..t * t].to_vec(), c[t * t..].to_vec()))
            .collect()
    }

    /// Reads one RGB image of any size: resized to the input, boxes, crop by the best box.
    pub fn read(&self, rgb: &[u8], width: u32, height: u32) -> Reading {
        let input = resize_rgb(rgb, width, height, self.config.input_px);
        let (mut detections, maps) = self.run(&[&input]);
        let detections = detections.pop().unwrap_or_default();
        let (drill, completion) = match detections.first() {
            Some((best, _)) => self.crops(maps, &[*best]).pop().expect("one crop per box"),
            None => (Vec::new(), Vec::new()),
        };
        Reading {
            detections,
            drill,
            completion,
        }
    }
}
