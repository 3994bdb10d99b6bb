//! Inference: boxes after non-maximum suppression and the 2-channel crop by a box.

use std::path::Path;

use burn::module::Module;
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor};

use crate::boxes::{NormBox, decode, nms};
use crate::data::{detail_crop, detail_tensor, images_tensor, resize_rgb};
use crate::model::{Branch, CompletionNet, CompletionNetConfig, MapWindow};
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

    /// From a network on `device`, put into inference mode with its batch norms folded into
    /// the convolutions once ([`CompletionNet::for_inference`]).
    pub fn new(net: CompletionNet, config: CompletionNetConfig, device: Device) -> Self {
        Self {
            priors: config.default_boxes(),
            net: net.valid().for_inference(),
            config,
            device,
        }
    }

    /// The network's shape.
    pub fn config(&self) -> &CompletionNetConfig {
        &self.config
    }

    /// Runs the network on RGB images already at `input_px`²: boxes per image and the
    /// completion branch over the whole map, for [`crops`](Self::crops).
    pub fn run(&self, rgbs: &[&[u8]]) -> (Vec<Vec<(NormBox, f32)>>, Branch) {
        let out = self
            .net
            .forward(images_tensor(rgbs, self.config.input_px, &self.device));
        (self.detections(out.loc, out.conf), out.branch)
    }

    /// Boxes after NMS from the heads' outputs, per image.
    fn detections(&self, loc: Tensor<3>, conf: Tensor<3>) -> Vec<Vec<(NormBox, f32)>> {
        let [b, p, _] = loc.dims();
        let loc = loc.into_data().try_to_vec::<f32>().expect("f32");
        let score = softmax(conf, 2)
            .narrow(2, 1, 1)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        (0..b)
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
            .collect()
    }

    /// Crops the branch by one box per image: `(drill, completion)` per image. `details` are
    /// the frames under the same boxes at the model's
    /// [`detail_px`](CompletionNetConfig::detail_px) ([`detail_crop`]), for a model that reads
    /// them; other models ignore them (pass `&[]`).
    ///
    /// # Panics
    /// If the model reads the frame's detail and `details` does not hold one per box.
    pub fn crops(
        &self,
        branch: Branch,
        boxes: &[NormBox],
        details: &[&[u8]],
    ) -> Vec<(Vec<f32>, Vec<f32>)> {
        let t = self.config.target_px;
        let detail = self.config.refine_detail.map(|k| {
            assert_eq!(details.len(), boxes.len(), "one detail crop per box");
            detail_tensor(details, k, t, &self.device)
        });
        let data = self
            .net
            .crops(branch, boxes, t, detail)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32");
        data.chunks_exact(2 * t * t)
            .map(|c| (c[..t * t].to_vec(), c[t * t..].to_vec()))
            .collect()
    }

    /// Reads one RGB image of any size: resized to the input, boxes, crop by the best box.
    /// The completion branch's full-resolution part runs only on a window around that box
    /// ([`MapWindow::around`]), which gives the crop of the whole map at a fraction of its cost.
    pub fn read(&self, rgb: &[u8], width: u32, height: u32) -> Reading {
        let input = resize_rgb(rgb, width, height, self.config.input_px);
        let trunk = self
            .net
            .trunk(images_tensor(&[&input], self.config.input_px, &self.device));
        let detections = self
            .detections(trunk.loc.clone(), trunk.conf.clone())
            .pop()
            .unwrap_or_default();
        let (drill, completion) = match detections.first() {
            Some((best, _)) => {
                let side = self.config.map_px();
                let branch = self.net.branch(&trunk, MapWindow::around(best, side));
                let detail = self
                    .config
                    .detail_px()
                    .map(|px| detail_crop(rgb, width, height, best, px))
                    .unwrap_or_default();
                self.crops(branch, &[*best], &[&detail])
                    .pop()
                    .expect("one crop per box")
            }
            None => (Vec::new(), Vec::new()),
        };
        Reading {
            detections,
            drill,
            completion,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reading_is_the_whole_map_cropped_by_the_best_box() {
        let device = Device::flex();
        let config = CompletionNetConfig::new()
            .with_width(4)
            .with_input_px(128)
            .with_decoder_channels(4)
            .with_target_px(16)
            .with_refine_channels(Some(2));
        let predictor = Predictor::new(config.init(&device).unwrap(), config, device);
        let rgb: Vec<u8> = (0..128 * 128 * 3)
            .map(|k| ((k * 7919) % 251) as u8)
            .collect();
        let reading = predictor.read(&rgb, 128, 128);
        let (detections, maps) = predictor.run(&[&rgb]);
        assert_eq!(reading.detections, detections[0]);
        let best = reading
            .detections
            .first()
            .expect("an untrained net boxes something")
            .0;
        let (drill, completion) = predictor.crops(maps, &[best], &[]).pop().unwrap();
        for (got, expected) in [(&reading.drill, &drill), (&reading.completion, &completion)] {
            assert_eq!(got.len(), 16 * 16);
            let worst = got
                .iter()
                .zip(expected)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-5, "differs by {worst}");
        }
    }
}
