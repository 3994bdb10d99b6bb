//! Evaluation on a dataset (paper §V-A): mAP at IoU 0.5 of the drilling-area box, MAPE of
//! the completion map, frames per second.
//!
//! - **mAP50**: VOC all-point average precision of the boxes after NMS
//!   (`trepan_core::perception::average_precision`), boxes in the frame's pixels; one class, so
//!   mAP = AP. Frames without a drilling area count their detections as false positives.
//! - **MAPE**: the completion channel cropped by the *true* box and resized to 128×128, against
//!   the target, over every pixel of every frame whose true completion is ≥ 5 %:
//!   100 · mean(|pred − truth| / truth) (`trepan_core::perception::mape_percent`). The box is
//!   scored by mAP; this isolates the completion branch.
//! - **by level**: the MAPE's pixels split by their true completion into bands of 0.1 (the
//!   first from 0.05), each with its share, MAPE and mean signed error.
//! - **reliability**: the calibration curve of the completion map's pixels (ten bins of the
//!   reading) and its expected calibration error (`trepan_core::calibration`), over the pixels
//!   of the groove: those whose true or predicted completion is at least 5 % (the uncut shell
//!   around it would swamp both with pairs near 0).
//! - **fps**: whole readings (resize, network, NMS, crop by the best box) of single frames,
//!   one after another on this machine's CPU.

use std::time::Instant;

use serde::Serialize;
use trepan_core::calibration::{ReliabilityBin, expected_calibration_error, reliability};
use trepan_core::perception::{
    Detection, LevelError, MAPE_FLOOR, PixelBox, average_precision, error_by_level, mape_percent,
};

use crate::boxes::NormBox;
use crate::data::Dataset;
use crate::predict::Predictor;

/// The evaluation's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Mean average precision at IoU 0.5, percent.
    pub map50: f64,
    /// Mean absolute percentage error of the completion map, percent.
    pub mape_percent: f64,
    /// Frames read per second.
    pub fps: f64,
    /// The MAPE's pixels by band of true completion.
    pub by_level: Vec<LevelError>,
    /// The groove's pixels by band of the reading: the calibration curve.
    pub reliability: Vec<ReliabilityBin>,
    /// Its expected calibration error (NaN without groove pixels).
    pub calibration_error: f64,
    /// Frames evaluated.
    pub frames: usize,
    /// Frames with a drilling area.
    pub frames_with_area: usize,
    /// The boxes kept after NMS, per frame, in pixels of the original frame (what the mAP
    /// scores; `crate::coco` writes them for pycocotools).
    #[serde(skip)]
    pub detections: Vec<FrameDetections>,
}

/// The detections of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameDetections {
    /// The frame's `id` in the dataset's `annotations.json`.
    pub image_id: u64,
    /// Its boxes, best first.
    pub boxes: Vec<Detection>,
}

/// A normalised box in pixels of a `w`×`h` frame (rounded to whole pixels, at least 1 wide).
pub fn to_pixels(b: &NormBox, w: u32, h: u32) -> PixelBox {
    let px = |v: f32, n: u32| ((v.clamp(0.0, 1.0) * n as f32).round() as u32).min(n);
    let (x0, y0) = (px(b.x0, w), px(b.y0, h));
    PixelBox {
        x0: x0.min(w - 1),
        y0: y0.min(h - 1),
        x1: px(b.x1, w).max(x0.min(w - 1) + 1),
        y1: px(b.y1, h).max(y0.min(h - 1) + 1),
    }
}

/// Bins of the calibration curve.
pub const RELIABILITY_BINS: usize = 10;

/// (reading, truth) of the groove's pixels: those whose true or predicted completion reaches
/// [`MAPE_FLOOR`], each clamped to [0, 1].
pub fn groove_pairs<'a>(
    predicted: &'a [f32],
    truth: &'a [f32],
) -> impl Iterator<Item = (f64, f64)> + 'a {
    predicted
        .iter()
        .zip(truth)
        .filter(|&(&p, &t)| p >= MAPE_FLOOR || t >= MAPE_FLOOR)
        .map(|(&p, &t)| ((p as f64).clamp(0.0, 1.0), (t as f64).clamp(0.0, 1.0)))
}

/// Evaluates `predictor` on `data` (loaded at the predictor's input size); `fps_frames` frames
/// are timed one by one.
pub fn evaluate(predictor: &Predictor, data: &Dataset, fps_frames: usize) -> Metrics {
    let mut detections: Vec<Vec<Detection>> = Vec::with_capacity(data.examples.len());
    let mut truths = Vec::with_capacity(data.examples.len());
    let (mut predicted, mut truth) = (Vec::new(), Vec::new());
    for chunk in data.examples.chunks(16) {
        let rgbs: Vec<&[u8]> = chunk.iter().map(|e| e.rgb.as_slice()).collect();
        let (dets, branch) = predictor.run(&rgbs);
        let boxes: Vec<NormBox> = chunk
            .iter()
            .map(|e| e.bbox.unwrap_or(NormBox::WHOLE))
            .collect();
        let details: Vec<&[u8]> = chunk.iter().map(|e| e.detail.as_slice()).collect();
        let crops = predictor.crops(branch, &boxes, &details);
        for ((e, d), (_, completion)) in chunk.iter().zip(dets).zip(crops) {
            let [w, h] = e.original_size;
            detections.push(
                d.iter()
                    .map(|(b, s)| Detection {
                        bbox: to_pixels(b, w, h),
                        score: *s as f64,
                    })
                    .collect::<Vec<_>>(),
            );
            truths.push(e.bbox.map(|b| to_pixels(&b, w, h)));
            if e.bbox.is_some() {
                predicted.extend(completion);
                truth.extend_from_slice(&e.completion);
            }
        }
    }
    let timed = fps_frames.min(data.examples.len()).max(1);
    let side = data.input_px as u32;
    let started = Instant::now();
    for e in data.examples.iter().cycle().take(timed) {
        std::hint::black_box(predictor.read(&e.rgb, side, side));
    }
    let fps = timed as f64 / started.elapsed().as_secs_f64();
    let groove: Vec<(f64, f64)> = groove_pairs(&predicted, &truth).collect();
    let curve = reliability(&groove, RELIABILITY_BINS);
    Metrics {
        map50: 100.0 * average_precision(&detections, &truths, 0.5),
        mape_percent: mape_percent(&predicted, &truth).unwrap_or(f64::NAN),
        fps,
        by_level: error_by_level(&predicted, &truth),
        calibration_error: expected_calibration_error(&curve).unwrap_or(f64::NAN),
        reliability: curve,
        frames: data.examples.len(),
        frames_with_area: truths.iter().filter(|t| t.is_some()).count(),
        detections: data
            .examples
            .iter()
            .zip(detections)
            .map(|(e, boxes)| FrameDetections {
                image_id: e.image_id,
                boxes,
            })
            .collect(),
    }
}
