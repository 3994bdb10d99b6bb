//! The sections of a scenario that every backend reads: the planner, the perception, the
//! camera and the trials, and the distributions ([`Dist`]) the backends' specimens draw from.
//! The simulator's sections are trepan-sim's, the real backend's trepan-hw's.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::method::MethodRules;
use crate::planner::{PlannerError, PlannerParams};
use crate::spline::SplineKind;

/// `[planner]`: the paper's trajectory planner (§III-A).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Points on the circle, n ≥ 3.
    pub n_points: usize,
    /// Radius R of the circular path.
    pub radius_mm: f64,
    /// Initial lowering speed v0 of eq. 1.
    pub v0_um_per_s: f64,
    /// Control frequency f (the period is T = 1/f).
    pub control_hz: f64,
    /// Speed of the drill along the circle, in the x–y plane.
    pub tangential_speed_mm_per_s: f64,
    /// Initial z of every point above the drilling frame's origin.
    #[serde(default)]
    pub start_height_mm: f64,
    /// `"constrained"` (the paper's) or `"periodic_cubic"` (overshoots; for comparison).
    #[serde(default = "default_interpolation")]
    pub interpolation: SplineKind,
    /// Tilt of the drill axis from the vertical, the handpiece leaning to the side (−y) so the
    /// camera above sees the burr.
    #[serde(default)]
    pub tool_tilt_deg: f64,
}

fn default_interpolation() -> SplineKind {
    SplineKind::Constrained
}

impl PlannerConfig {
    /// The planner's parameters in SI, drilling by `method` (`[method]`,
    /// [`super::MethodConfig::rules`]).
    pub fn params(&self, method: MethodRules) -> Result<PlannerParams, PlannerError> {
        Ok(PlannerParams {
            n_points: self.n_points,
            radius_m: self.radius_mm * 1e-3,
            v0_m_per_s: self.v0_um_per_s * 1e-6,
            period_s: 1.0 / self.control_hz,
            tangential_speed_m_per_s: self.tangential_speed_mm_per_s * 1e-3,
            interpolation: self.interpolation,
            tool_axis: self.tool_axis(),
            method,
        })
    }

    /// The drill axis in the drilling frame: down, the handpiece leaning toward −y by the tilt.
    pub fn tool_axis(&self) -> nalgebra::Unit<nalgebra::Vector3<f64>> {
        let t = self.tool_tilt_deg.to_radians();
        nalgebra::Unit::new_normalize(nalgebra::Vector3::new(0.0, t.sin(), -t.cos()))
    }

    /// The initial z of all points, metres.
    pub fn start_z_m(&self) -> f64 {
        self.start_height_mm * 1e-3
    }
}

/// A distribution a per-trial parameter is drawn from, written as an inline table:
/// `{ dist = "fixed", value = 1.0 }`, `{ dist = "uniform", min = 0.0, max = 1.0 }` or
/// `{ dist = "normal", mean = 0.0, std = 1.0, min = -3.0, max = 3.0 }` (a normal truncated to
/// `[min, max]`; either bound may be left out).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "snake_case", deny_unknown_fields)]
pub enum Dist {
    /// Always the same value.
    Fixed {
        /// The value.
        value: f64,
    },
    /// Uniform on `[min, max]`.
    Uniform {
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// Normal, optionally truncated to `[min, max]`.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation, ≥ 0.
        std: f64,
        /// Lower truncation bound.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min: Option<f64>,
        /// Upper truncation bound.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<f64>,
    },
}

impl Dist {
    /// The smallest and largest value the distribution can produce.
    pub fn support(&self) -> (f64, f64) {
        match *self {
            Dist::Fixed { value } => (value, value),
            Dist::Uniform { min, max } => (min, max),
            Dist::Normal { min, max, .. } => (
                min.unwrap_or(f64::NEG_INFINITY),
                max.unwrap_or(f64::INFINITY),
            ),
        }
    }

    /// The centre of the distribution (for a truncated normal, its untruncated mean).
    pub fn centre(&self) -> f64 {
        match *self {
            Dist::Fixed { value } => value,
            Dist::Uniform { min, max } => 0.5 * (min + max),
            Dist::Normal { mean, .. } => mean,
        }
    }
}

/// `[perception]`: how the completion c_i is estimated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionConfig {
    /// `"network"` (the paper's) or `"oracle"` (ground truth, simulator only).
    pub kind: PerceptionKind,
    /// Estimates per second; at most the control frequency.
    pub perception_hz: f64,
    /// Simulator: each estimate reaches the planner this long after its observation, in
    /// simulated time (a reading's latency, emulated deterministically; 0: at once). The real
    /// backend's latency is its own.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub latency_ms: f64,
    /// Directory of the trained network (config + weights); required for `kind = "network"`.
    /// Relative to the scenario file. Opened when a trial starts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<PathBuf>,
    /// Trepan: directory of the force model (`trepan train-force`), whose reading of each
    /// pass is weighed against the image's; none: the image and the geometry alone. Relative
    /// to the scenario file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_model: Option<PathBuf>,
}

/// The completion estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionKind {
    /// The completion network reading the camera image.
    Network,
    /// The simulator's ground truth.
    Oracle,
}

impl PerceptionKind {
    /// The name of the kind in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            PerceptionKind::Network => "network",
            PerceptionKind::Oracle => "oracle",
        }
    }
}

/// `[camera]`: the camera above the drilling frame's origin, looking down.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Image width.
    pub width_px: u32,
    /// Image height.
    pub height_px: u32,
    /// Height of the camera above the drilling frame's origin.
    pub distance_mm: f64,
    /// Sideways offset of the camera from above the origin, drilling frame x and y; it still
    /// looks at the origin (0, 0: straight down).
    pub offset_mm: [f64; 2],
    /// Width of the drilling plane seen across the image.
    pub view_mm: f64,
    /// Standard deviation of the pixel noise, as a fraction of full scale.
    pub noise_std: f64,
    /// Radius of a box blur (defocus), pixels; 0 for none.
    pub blur_px: u32,
    /// Draw the shell's colour, speckle and the light per trial from the trial seed.
    pub random_look: bool,
}

impl CameraConfig {
    /// The camera in the drilling frame: above its origin (plus the offset), looking at the
    /// origin, image y along −y as seen from above. `None` if the offset puts the camera in
    /// the drilling plane.
    pub fn model_in_drilling_frame(&self) -> Option<crate::camera::CameraModel> {
        let eye =
            nalgebra::Vector3::new(self.offset_mm[0], self.offset_mm[1], self.distance_mm) * 1e-3;
        crate::camera::CameraModel::look_at(
            eye,
            nalgebra::Vector3::zeros(),
            -nalgebra::Vector3::y(),
            self.view_mm * 1e-3,
            self.width_px,
            self.height_px,
        )
    }
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width_px: 300,
            height_px: 300,
            distance_mm: 150.0,
            offset_mm: [0.0, 0.0],
            view_mm: 24.0,
            noise_std: 0.01,
            blur_px: 0,
            random_look: true,
        }
    }
}

/// `[trials]`: how many, and from which seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialsConfig {
    /// Number of trials, ≥ 1.
    pub count: u64,
    /// The scenario seed; each trial's seed is derived from it.
    pub seed: u64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}
