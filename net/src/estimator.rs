//! The estimator that drives the drill from camera images (docs/network.md, "Estimator"): the
//! network's box and completion crop, the progress bar around the circle, and c_i read at the
//! planner's points.

use std::f64::consts::TAU;
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Vector3};
use trepan_core::calibration::{Calibration, ReadingSpread};
use trepan_core::camera::Frame;
use trepan_core::session::{
    CompletionEstimator, Estimate, EstimatorError, Inspection, Observation,
};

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
    calibration: Option<Calibration>,
    /// The calibrated reading's uncertainty, and that of each point's last value.
    spread: Option<ReadingSpread>,
    last_std: Vec<f64>,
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
            calibration: None,
            spread: None,
            last_std: vec![0.0; points],
        }
    }

    /// Maps every point's reading through `calibration` (fitted on held-out trials by
    /// `trepan calibrate`) before it leaves the estimator; [`read`](Self::read) and the
    /// inspection stay raw.
    pub fn with_calibration(mut self, calibration: Calibration) -> Self {
        self.calibration = Some(calibration);
        self
    }

    /// States each calibrated value's uncertainty by `spread` (its bin's truth spread over the
    /// calibration's pairs, [`Estimate::std`]); needs a calibration.
    pub fn with_spread(mut self, spread: ReadingSpread) -> Self {
        self.spread = Some(spread);
        self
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
/// of the circle, read at each point's bin; and the bar itself. `None` if the circle is not in
/// view.
///
/// The bar's bins are angles in the drilling plane (counter-clockwise about its z, as the
/// planner's points are), and a crop pixel counts where its centre lands on that plane: the
/// annulus is the circle's band as the camera and the crop show it. The crop's resize to
/// `side`² scales x and y apart, so a circle seen square-on appears as an ellipse in the crop
/// whenever the box is not square (early, on a tilted egg, when one arc is cut), and a tilted
/// camera adds perspective; both are followed exactly.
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
    let to_crop = crop_homography(side, bbox, frame, drilling_frame);
    // In view: the centre and the circle's band in front of the camera.
    let half_width = half_width_m.abs();
    let outer = radius_m + half_width;
    let project = |x: f64, y: f64| -> Option<[f64; 2]> {
        let q = to_crop * Vector3::new(x, y, 1.0);
        (q.z > 0.0).then(|| [q.x / q.z, q.y / q.z])
    };
    project(0.0, 0.0)?;
    // The band's extent in the crop: the band's outer circle bounds it (a disc in front of
    // the camera appears as a convex region), padded by a pixel for the sampling.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for k in 0..BAR_BINS {
        let a = TAU * k as f64 / BAR_BINS as f64;
        project(radius_m * a.cos(), radius_m * a.sin())?;
        let p = project(outer * a.cos(), outer * a.sin())?;
        for d in 0..2 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let bar = match to_crop.try_inverse() {
        Some(from_crop) => band_bar(completion, side, &from_crop, [lo, hi], radius_m, half_width),
        // The camera in the drilling plane: it sees the circle edge-on, no band at all.
        None => vec![0.0; BAR_BINS],
    };
    // Each point's bin: the one holding its angle in the drilling plane.
    let points = (0..points)
        .map(|i| {
            let a = TAU * i as f64 / points as f64;
            project(radius_m * a.cos(), radius_m * a.sin())?;
            let bin = (i * BAR_BINS / points).min(BAR_BINS - 1);
            Some(bar[bin].clamp(0.0, 1.0))
        })
        .collect::<Option<Vec<f64>>>()?;
    Some((points, bar))
}

/// The drilling plane (x, y, 1 in `drilling_frame`, z = 0) → homogeneous crop pixels of the
/// `side`² crop by `bbox` of `frame`: the frame camera's pinhole projection
/// (`CameraModel::project`) followed by the crop's resize (`crop_resize`: the box's
/// `w`·`h` pixels to `side`², x and y scaled apart). The third coordinate is the point's
/// depth in front of the camera.
fn crop_homography(
    side: usize,
    bbox: &NormBox,
    frame: &Frame,
    drilling_frame: &Isometry3<f64>,
) -> Matrix3<f64> {
    let side = side as f64;
    let (w, h) = (frame.width as f64, frame.height as f64);
    let (sx, sy) = (
        side / ((bbox.x1 - bbox.x0) as f64 * w).max(1.0),
        side / ((bbox.y1 - bbox.y0) as f64 * h).max(1.0),
    );
    let (bx, by) = (bbox.x0 as f64 * w, bbox.y0 as f64 * h);
    let k = &frame.camera.intrinsics;
    // Camera → crop: u = sx·(fx·X/Z + cx − bx), v = sy·(fy·Y/Z + cy − by).
    #[rustfmt::skip]
    let intrinsics = Matrix3::new(
        sx * k.fx, 0.0, sx * (k.cx - bx),
        0.0, sy * k.fy, sy * (k.cy - by),
        0.0, 0.0, 1.0,
    );
    // Plane → camera: X = x·e_x + y·e_y + o, the plane's axes and origin in the camera frame.
    let plane = frame.camera.pose.inverse() * drilling_frame;
    let (r, o) = (
        plane.rotation.to_rotation_matrix(),
        plane.translation.vector,
    );
    let extrinsics = Matrix3::from_columns(&[
        r.matrix().column(0).into_owned(),
        r.matrix().column(1).into_owned(),
        o,
    ]);
    intrinsics * extrinsics
}

/// The progress bar of a crop (`core::perception::progress_bar`'s reading, in the drilling
/// plane): for each of `BAR_BINS` angles of the plane, the deepest completion among the crop
/// pixels within `extent` whose centre lands, through `from_crop`, within `half_width_m` of
/// the circle of `radius_m` at that angle.
fn band_bar(
    completion: &[f32],
    side: usize,
    from_crop: &Matrix3<f64>,
    extent: [[f64; 2]; 2],
    radius_m: f64,
    half_width_m: f64,
) -> Vec<f64> {
    let mut bar = vec![0.0f64; BAR_BINS];
    let rows = completion.len() / side.max(1);
    let range = |lo: f64, hi: f64, n: usize| {
        let n = n as f64;
        let from = (lo - 1.0).floor().clamp(0.0, n) as usize;
        let to = (hi + 1.0).ceil().clamp(0.0, n) as usize;
        from..to
    };
    let (band_lo, band_hi) = ((radius_m - half_width_m).max(0.0), radius_m + half_width_m);
    let [lo, hi] = extent;
    for y in range(lo[1], hi[1], rows) {
        for x in range(lo[0], hi[0], side) {
            // On the plane, and in front of the camera (the third coordinate is 1/depth).
            let q = from_crop * Vector3::new(x as f64 + 0.5, y as f64 + 0.5, 1.0);
            if q.z <= 0.0 {
                continue;
            }
            let (px, py) = (q.x / q.z, q.y / q.z);
            let r = px.hypot(py);
            if r < band_lo || r > band_hi {
                continue;
            }
            let angle = py.atan2(px).rem_euclid(TAU);
            let bin = ((angle / TAU * BAR_BINS as f64) as usize).min(BAR_BINS - 1);
            bar[bin] = bar[bin].max(completion[y * side + x] as f64);
        }
    }
    bar
}

impl CompletionEstimator for NetworkEstimator {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        let frame = observation
            .frame
            .as_ref()
            .ok_or(EstimatorError::Missing("a camera image"))?;
        self.frames += 1;
        self.inspection = self.inspect(frame, &observation.drilling_frame);
        match &self.inspection {
            Some(i) if i.accepted => {
                self.last.clone_from(&i.points);
                if let Some(c) = &self.calibration {
                    for v in &mut self.last {
                        *v = c.apply(*v);
                    }
                    if let Some(spread) = &self.spread {
                        for (s, v) in self.last_std.iter_mut().zip(&self.last) {
                            *s = spread.std_at(*v);
                        }
                    }
                }
            }
            _ => self.frames_without_area += 1,
        }
        // The calibrated values' uncertainty, when the calibration has a spread.
        let std =
            (self.calibration.is_some() && self.spread.is_some()).then(|| self.last_std.clone());
        Ok(Estimate {
            completion: self.last.clone(),
            std,
        })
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

    /// Box in normalised image coordinates from pixel edges of the 300-px frame.
    fn pixel_box(x0: f64, y0: f64, x1: f64, y1: f64) -> NormBox {
        let n = |v: f64| (v / 300.0) as f32;
        NormBox {
            x0: n(x0),
            y0: n(y0),
            x1: n(x1),
            y1: n(y1),
        }
    }

    #[test]
    fn a_box_twice_as_wide_as_tall_reads_the_groove_it_shows() {
        // Early on a tilted egg only one arc is cut, and the box holds that arc: here the upper
        // half of the 8 mm circle (100 px around the image centre; image y down, so the arc at
        // 0°…180° in the drilling frame), 220 × 110 px of the image. Its 128² crop scales x by
        // 0.58 and y by 1.16: the circle appears as an ellipse of semi-axes 58 and 116 px,
        // centred on the crop's bottom edge.
        let side = 128;
        let bbox = pixel_box(40.0, 40.0, 260.0, 150.0);
        let (sx, sy) = (
            side as f64 / (f64::from(bbox.x1 - bbox.x0) * 300.0),
            side as f64 / (f64::from(bbox.y1 - bbox.y0) * 300.0),
        );
        let centre = (
            (150.0 - f64::from(bbox.x0) * 300.0) * sx,
            (150.0 - f64::from(bbox.y0) * 300.0) * sy,
        );
        let (a, b) = (100.0 * sx, 100.0 * sy);
        // Completion 1 on the groove, the ellipse to ±3 % of its size (±0.24 mm, about the
        // burr's radius, inside the ±0.4 mm read), 0 elsewhere: written in crop pixels from the
        // ellipse's equation, not through the estimator's projection.
        let completion: Vec<f32> = (0..side * side)
            .map(|k| {
                let (x, y) = ((k % side) as f64 + 0.5, (k / side) as f64 + 0.5);
                let e = ((x - centre.0) / a).hypot((y - centre.1) / b);
                f32::from(u8::from((e - 1.0).abs() <= 0.03))
            })
            .collect();
        let f = frame(vec![0; 300 * 300 * 3]);
        let (points, bar) = points_from_crop(
            &completion,
            side,
            &bbox,
            &f,
            &Isometry3::identity(),
            8e-3,
            0.4e-3,
            30,
        )
        .expect("the circle is in view");
        // The bar takes the deepest completion over each bin's band, so on a 0/1 map a bin
        // reads exactly 1 when its band meets the groove. Every bin the box shows whole
        // (2°…177°; the crop's bottom edge runs through 0° and 180°) does.
        for (k, &v) in bar.iter().enumerate().take(178).skip(2) {
            assert_eq!(v, 1.0, "bin {k}° reads {v}");
        }
        // The lower half is not in the crop: nothing read there.
        assert!(bar[181..359].iter().all(|&v| v == 0.0));
        // Points every 12°: 12°…168° on the groove the box shows, 192°…348° outside it.
        for (i, c) in points.iter().enumerate() {
            match i {
                1..=14 => assert_eq!(*c, 1.0, "point {i} at {}°", 12 * i),
                16.. => assert_eq!(*c, 0.0, "point {i} at {}°", 12 * i),
                _ => {}
            }
        }
    }

    #[test]
    fn a_tilted_camera_reads_the_groove_in_perspective() {
        // The camera 60 mm to the side of the circle (22° off the plane's normal), looking at
        // its centre: the circle appears foreshortened across the image and in perspective,
        // its box narrower than tall. The groove (±0.2 mm of the circle) is marked in crop pixels
        // where the camera's own projection puts it.
        let camera = CameraConfig {
            offset_mm: [60.0, 0.0],
            ..CameraConfig::default()
        }
        .model_in_drilling_frame()
        .expect("the camera looks at the circle");
        let f = Frame {
            camera,
            ..frame(vec![0; 300 * 300 * 3])
        };
        let ring: Vec<[f64; 2]> = (0..3600)
            .map(|k| {
                let a = TAU * k as f64 / 3600.0;
                camera
                    .project(&Vector3::new(8.5e-3 * a.cos(), 8.5e-3 * a.sin(), 0.0))
                    .unwrap()
            })
            .collect();
        let lo = |d: usize| ring.iter().map(|p| p[d]).fold(f64::INFINITY, f64::min);
        let hi = |d: usize| ring.iter().map(|p| p[d]).fold(f64::NEG_INFINITY, f64::max);
        let bbox = pixel_box(lo(0), lo(1), hi(0), hi(1));
        let side = 128;
        let (sx, sy) = (
            side as f64 / (f64::from(bbox.x1 - bbox.x0) * 300.0),
            side as f64 / (f64::from(bbox.y1 - bbox.y0) * 300.0),
        );
        let mut completion = vec![0.0f32; side * side];
        for k in 0..36_000 {
            let a = TAU * k as f64 / 36_000.0;
            for j in -4..=4 {
                let r = 8e-3 + 0.05e-3 * j as f64;
                let p = camera
                    .project(&Vector3::new(r * a.cos(), r * a.sin(), 0.0))
                    .unwrap();
                let (x, y) = (
                    (p[0] - f64::from(bbox.x0) * 300.0) * sx,
                    (p[1] - f64::from(bbox.y0) * 300.0) * sy,
                );
                if (0.0..side as f64).contains(&x) && (0.0..side as f64).contains(&y) {
                    completion[y as usize * side + x as usize] = 1.0;
                }
            }
        }
        let (points, bar) = points_from_crop(
            &completion,
            side,
            &bbox,
            &f,
            &Isometry3::identity(),
            8e-3,
            0.4e-3,
            30,
        )
        .expect("the circle is in view");
        for (k, v) in bar.iter().enumerate() {
            assert_eq!(*v, 1.0, "bin {k}°");
        }
        assert!(points.iter().all(|&c| c == 1.0), "{points:?}");
    }

    fn shipped() -> NetworkEstimator {
        NetworkEstimator::open(&repo().join("assets/models/completion-net-frame"), 8e-3, 30)
            .expect("the shipped model opens")
    }

    fn observation(frame: Option<Frame>) -> Observation {
        Observation {
            time_s: 0.0,
            frame,
            drilling_frame: Isometry3::identity(),
            force: Vec::new(),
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
            let c = net.estimate(&observation(Some(frame))).unwrap().completion;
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
    /// maximum), over the replayed frames with a cut. It under-reads on some frames (the drill
    /// over the groove, JPEG frames), the paper's failure mode (see
    /// docs/experiments/2026-12-17-network-on-fidelity-frames.md).
    const PINNED_REPLAY_ERROR: f64 = 0.1285;
}
