//! The estimator that drives the drill from camera images (docs/network.md, "Estimator"): the
//! network's box and completion crop, the progress bar around the circle, and c_i read at the
//! planner's points.

use std::f64::consts::TAU;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Vector3};
use trepan_core::camera::Frame;
use trepan_core::perception::progress_bar;
use trepan_core::session::{CompletionEstimator, EstimatorError, Inspection, Observation};

use crate::boxes::NormBox;
use crate::predict::Predictor;
use crate::store::ModelError;

/// Bins of the progress bar (one per degree).
pub const BAR_BINS: usize = 360;

/// Reads c_i from images with a trained network.
#[derive(Debug, Clone)]
pub struct NetworkEstimator {
    predictor: Predictor,
    radius_m: f64,
    points: usize,
    half_width_m: f64,
    min_score: f32,
    last: Vec<f64>,
    frames: usize,
    frames_without_area: usize,
    inspection: Option<Inspection>,
}

impl NetworkEstimator {
    /// Opens the model in `dir` for a circle of `radius_m` with `points` points.
    pub fn open(dir: &Path, radius_m: f64, points: usize) -> Result<Self, ModelError> {
        Ok(Self::new(Predictor::open(dir)?, radius_m, points))
    }

    /// From a predictor. The groove is read within 0.4 mm of the circle (burr radius plus
    /// the camera's and the box's error), and a box must score ≥ 0.5 to count.
    pub fn new(predictor: Predictor, radius_m: f64, points: usize) -> Self {
        Self {
            predictor,
            radius_m,
            points,
            half_width_m: 0.4e-3,
            min_score: 0.5,
            last: vec![0.0; points],
            frames: 0,
            frames_without_area: 0,
            inspection: None,
        }
    }

    /// Frames read, and how many of them showed no drilling area (the last estimate was kept).
    pub fn frames(&self) -> (usize, usize) {
        (self.frames, self.frames_without_area)
    }

    /// c_i for one frame, or `None` when the network finds no drilling area.
    pub fn read(&self, frame: &Frame, drilling_frame: &Isometry3<f64>) -> Option<Vec<f64>> {
        self.inspect(frame, drilling_frame)
            .filter(|i| i.accepted)
            .map(|i| i.points)
    }

    /// The best box's reading; `None` without a box or with the circle out of view.
    fn inspect(&self, frame: &Frame, drilling_frame: &Isometry3<f64>) -> Option<Inspection> {
        let reading = self.predictor.read(&frame.rgb, frame.width, frame.height);
        let (bbox, score) = *reading.detections.first()?;
        let side = self.predictor.config().target_px;
        let (points, bar) = points_from_crop(
            &reading.completion,
            side,
            &bbox,
            frame,
            drilling_frame,
            self.radius_m,
            self.half_width_m,
            self.points,
        )?;
        Some(Inspection {
            bbox: [bbox.x0, bbox.y0, bbox.x1, bbox.y1],
            score,
            side,
            completion: reading.completion,
            drill: reading.drill,
            bar,
            points,
            accepted: score >= self.min_score,
        })
    }
}

/// c_i at `points` points of the circle of `radius_m` (drilling frame, z = 0) from a completion
/// crop (`side`² by `bbox` of `frame`): the progress bar of the groove within `half_width_m`
/// of the circle, read at the bin where each point appears; and the bar itself. `None` if the
/// circle is not in view.
#[allow(clippy::too_many_arguments)]
pub fn points_from_crop(
    completion: &[f32],
    side: usize,
    bbox: &NormBox,
    frame: &Frame,
    drilling_frame: &Isometry3<f64>,
    radius_m: f64,
    half_width_m: f64,
    points: usize,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let side = side as f64;
    let (w, h) = (frame.width as f64, frame.height as f64);
    let (sx, sy) = (
        side / ((bbox.x1 - bbox.x0) as f64 * w).max(1.0),
        side / ((bbox.y1 - bbox.y0) as f64 * h).max(1.0),
    );
    // Image → crop pixel coordinates.
    let to_crop = |p: [f64; 2]| {
        [
            (p[0] - bbox.x0 as f64 * w) * sx,
            (p[1] - bbox.y0 as f64 * h) * sy,
        ]
    };
    let project = |x: f64, y: f64| -> Option<[f64; 2]> {
        let world = drilling_frame * Point3::new(x, y, 0.0);
        frame
            .camera
            .project(&Vector3::new(world.x, world.y, world.z))
            .map(to_crop)
    };
    let centre = project(0.0, 0.0)?;
    let ring = |r: f64| -> Option<f64> {
        let mut sum = 0.0;
        for k in 0..36 {
            let a = TAU * k as f64 / 36.0;
            let p = project(r * a.cos(), r * a.sin())?;
            sum += (p[0] - centre[0]).hypot(p[1] - centre[1]);
        }
        Some(sum / 36.0)
    };
    let radius = ring(radius_m)?;
    let half_width = (ring(radius_m + half_width_m)? - radius).abs();
    let bar = progress_bar(
        completion,
        side as u32,
        centre,
        radius,
        half_width,
        BAR_BINS,
    );
    // Each point's bin, by where it appears in the crop (any camera orientation).
    let points = (0..points)
        .map(|i| {
            let a = TAU * i as f64 / points as f64;
            let p = project(radius_m * a.cos(), radius_m * a.sin())?;
            let angle = (centre[1] - p[1]).atan2(p[0] - centre[0]).rem_euclid(TAU);
            let bin = ((angle / TAU * BAR_BINS as f64) as usize).min(BAR_BINS - 1);
            Some(bar[bin].clamp(0.0, 1.0))
        })
        .collect::<Option<Vec<f64>>>()?;
    Some((points, bar))
}

impl CompletionEstimator for NetworkEstimator {
    fn estimate(&mut self, observation: &Observation) -> Result<Vec<f64>, EstimatorError> {
        let frame = observation
            .frame
            .as_ref()
            .ok_or(EstimatorError::Missing("a camera image"))?;
        self.frames += 1;
        self.inspection = self.inspect(frame, &observation.drilling_frame);
        match &self.inspection {
            Some(i) if i.accepted => self.last.clone_from(&i.points),
            _ => self.frames_without_area += 1,
        }
        Ok(self.last.clone())
    }

    /// What the network saw in the last frame it read: its best box, kept or not (`None`
    /// when it found none, or the circle was out of view).
    fn inspection(&self) -> Option<&Inspection> {
        self.inspection.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;
    use trepan_core::scenario::CameraConfig;

    fn repo() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    /// The paper scenario's camera above the drilling frame (the identity).
    fn camera() -> trepan_core::camera::CameraModel {
        CameraConfig::default()
            .model_in_drilling_frame()
            .expect("the default camera looks down")
    }

    fn frame(rgb: Vec<u8>) -> Frame {
        Frame {
            width: 300,
            height: 300,
            rgb,
            time_s: 0.0,
            camera: camera(),
        }
    }

    #[test]
    fn points_are_read_where_the_circle_appears() {
        // The whole 300-px image as the crop: the 8 mm circle is 100 px around the centre.
        // A groove cut through from 0° to 90° (counter-clockwise in the drilling frame, which
        // is clockwise in the image, image y pointing down).
        let side = 300;
        let completion: Vec<f32> = (0..side * side)
            .map(|k| {
                let (x, y) = (
                    (k % side) as f64 + 0.5 - 150.0,
                    150.0 - ((k / side) as f64 + 0.5),
                );
                let a = y.atan2(x);
                let on_ring = (x.hypot(y) - 100.0).abs() <= 4.0;
                f32::from(u8::from(on_ring && (0.0..TAU / 4.0).contains(&a)))
            })
            .collect();
        let whole = NormBox {
            x0: 0.0,
            y0: 0.0,
            x1: 1.0,
            y1: 1.0,
        };
        let f = frame(vec![0; 300 * 300 * 3]);
        let (points, bar) = points_from_crop(
            &completion,
            side,
            &whole,
            &f,
            &Isometry3::identity(),
            8e-3,
            0.4e-3,
            30,
        )
        .expect("the circle is in view");
        assert_eq!(bar.len(), BAR_BINS);
        // Points every 12°: 12°…84° in the cut, 96°…348° not.
        for (i, c) in points.iter().enumerate().skip(1) {
            let want = if i <= 7 { 1.0 } else { 0.0 };
            assert!((c - want).abs() < 1e-6, "point {i} at {}°: {c}", 12 * i);
        }
        // A circle the camera cannot see (above it) reads nothing.
        let away = Isometry3::translation(0.0, 0.0, 0.3);
        assert!(points_from_crop(&completion, side, &whole, &f, &away, 8e-3, 0.4e-3, 30).is_none());
    }

    fn shipped() -> NetworkEstimator {
        NetworkEstimator::open(&repo().join("assets/models/completion-net-frame"), 8e-3, 30)
            .expect("the shipped model opens")
    }

    fn observation(frame: Option<Frame>) -> Observation {
        Observation {
            time_s: 0.0,
            true_completion: None,
            frame,
            drilling_frame: Isometry3::identity(),
        }
    }

    #[test]
    fn without_an_image_there_is_no_estimate() {
        let e = shipped().estimate(&observation(None)).unwrap_err();
        assert!(
            matches!(e, EstimatorError::Missing("a camera image")),
            "{e}"
        );
    }

    /// The 27 frames of `assets/replay/egg-seed1` (an oracle drilling of the paper scenario's
    /// seed 1 filmed every 10 s) with the exact completion at the 30 points.
    fn replay() -> Vec<(Frame, Vec<f64>)> {
        let dir = repo().join("assets/replay/egg-seed1");
        let labels = std::fs::read_to_string(dir.join("labels.jsonl")).unwrap();
        labels
            .lines()
            .enumerate()
            .map(|(k, line)| {
                let label: serde_json::Value = serde_json::from_str(line).unwrap();
                let truth = label["point_completion"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                let image = image::open(dir.join(format!("frame_{k:04}.jpg")))
                    .unwrap()
                    .to_rgb8();
                (frame(image.into_raw()), truth)
            })
            .collect()
    }

    /// The shipped model on a fixed set of frames it was not trained on, against their exact
    /// labels: the figures are pinned (measured when the model was shipped; a change of the
    /// model, the crop or the bar moves them).
    #[test]
    fn the_shipped_model_reads_a_replayed_drilling() {
        let mut net = shipped();
        let (mut uncut_quiet, mut cut, mut read, mut error, mut values) = (0, 0, 0, 0.0, 0);
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let mut means = Vec::new();
        for (frame, truth) in replay() {
            let c = net.estimate(&observation(Some(frame))).unwrap();
            let seen = net.inspection().filter(|i| i.accepted);
            if truth.iter().all(|&t| t == 0.0) {
                // Nothing cut yet: nothing read, or nothing read as cut.
                uncut_quiet += usize::from(seen.is_none() || c.iter().all(|&v| v < 0.1));
                continue;
            }
            cut += 1;
            means.push((mean(&truth), mean(&c)));
            if seen.is_some() {
                read += 1;
                error += c
                    .iter()
                    .zip(&truth)
                    .map(|(c, t)| (c - t).abs())
                    .sum::<f64>();
                values += c.len();
            }
        }
        let error = error / values as f64;
        // How the frame's mean reading follows its mean truth (Pearson).
        let (t, c): (Vec<f64>, Vec<f64>) = means.iter().copied().unzip();
        let (mt, mc) = (mean(&t), mean(&c));
        let cov: f64 = t.iter().zip(&c).map(|(t, c)| (t - mt) * (c - mc)).sum();
        let var = |v: &[f64], m: f64| v.iter().map(|x| (x - m).powi(2)).sum::<f64>();
        let correlation = cov / (var(&t, mt) * var(&c, mc)).sqrt();
        println!(
            "replay: {cut} frames with a cut, {read} read, mean |c − truth| {error:.4}, correlation of the means {correlation:.3}"
        );
        assert_eq!(uncut_quiet, 4, "the four frames before the burr touches");
        assert_eq!(cut, 23);
        assert!(read >= 22, "{read} of {cut} frames with a cut read");
        assert!(
            (error - PINNED_REPLAY_ERROR).abs() < 0.01,
            "mean error {error:.4}, pinned {PINNED_REPLAY_ERROR}"
        );
        assert!(correlation > 0.9, "{correlation}");
        assert_eq!(net.frames().0, 27);
    }

    /// Mean |c_i − truth| of the shipped model, frame by frame (not the planner's running
    /// maximum), over the replayed frames with a cut: it under-reads, by 0.1–0.4 on some frames
    /// (the drill over the groove, JPEG frames), the paper's failure mode.
    const PINNED_REPLAY_ERROR: f64 = 0.1629;
}
