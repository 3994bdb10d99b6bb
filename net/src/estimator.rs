//! The estimator that drives the drill from camera images (DESIGN §3): the network's box and
//! completion crop, the progress bar around the circle, and c_i read at the planner's points.

use std::f64::consts::TAU;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Vector3};
use trepan_core::camera::Frame;
use trepan_core::perception::progress_bar;
use trepan_core::session::{CompletionEstimator, EstimatorError, Observation};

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

/// What the network saw in the last frame it read, for viewers.
#[derive(Debug, Clone, PartialEq)]
pub struct Inspection {
    /// The best box and its score (normalised image coordinates).
    pub bbox: NormBox,
    /// Its confidence.
    pub score: f32,
    /// Side of the crops.
    pub side: usize,
    /// Completion crop, `side`² row-major.
    pub completion: Vec<f32>,
    /// Drill mask crop, `side`².
    pub drill: Vec<f32>,
    /// The progress bar, [`BAR_BINS`] bins counter-clockwise from the drilling frame's +x.
    pub bar: Vec<f64>,
    /// c_i read from the bar.
    pub points: Vec<f64>,
    /// Whether the box scored high enough for the estimator to use the reading.
    pub accepted: bool,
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

    /// What the network saw in the last frame [`estimate`](CompletionEstimator::estimate)
    /// read (its best box, kept or not).
    pub fn inspection(&self) -> Option<&Inspection> {
        self.inspection.as_ref()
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
            bbox,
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
}
