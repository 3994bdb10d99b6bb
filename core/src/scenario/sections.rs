//! The sections of a scenario that every backend reads: the planner, the eggs, the
//! perception, the simulator, the camera and the trials.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::method::MethodRules;
use crate::planner::{PlannerError, PlannerParams};
use crate::scenario::Scenario;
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

/// `[egg]`: the distributions each trial's egg is drawn from. Lengths in millimetres, angles in
/// degrees. The egg stands upright in the clamp and is drilled around its top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EggConfig {
    /// Length L of the egg (long axis).
    pub length_mm: Dist,
    /// Breadth B of the egg (largest diameter); never more than the length.
    pub breadth_mm: Dist,
    /// Shape asymmetry in [0, 0.5): 0 is an ellipsoid; larger moves the widest section toward
    /// the blunt end.
    pub asymmetry: Dist,
    /// The operator's placement error: the clamp's axis from the circle's centre, along x.
    pub offset_x_mm: Dist,
    /// Along y.
    pub offset_y_mm: Dist,
    /// Tilt of the egg in the clamp about the x axis, about its pivot.
    pub tilt_x_deg: Dist,
    /// Tilt about the y axis.
    pub tilt_y_deg: Dist,
    /// The clamp holds the egg this far above its lower (sharp) pole, on its axis; the egg
    /// tilts about that point.
    pub clamp_height_mm: f64,
    /// Mean shell thickness of an egg.
    pub shell_thickness_mm: Dist,
    /// Standard deviation of the smooth thickness field around that mean, within one egg.
    pub shell_thickness_variation_mm: f64,
    /// Correlation length of the thickness field along the shell surface.
    pub shell_correlation_length_mm: f64,
    /// Thickness of the membrane under the shell.
    pub membrane_thickness_mm: Dist,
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

/// `[sim]`: the simulated platform: physics, voxels, the drill's material law, the burr's
/// compliance, the membrane's damage model, the force sensor and the judge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics and material-removal steps per second (whole multiples of the control rate).
    pub substep_hz: f64,
    /// Voxel edge.
    pub voxel_um: f64,
    /// The band reaches this far inside and outside the planned circle.
    pub band_half_width_mm: f64,
    /// Radius of the spherical burr.
    pub burr_radius_mm: f64,
    /// Spindle speed of the drill.
    pub spindle_rpm: f64,
    /// Archard removal: shell volume removed per newton of normal force per metre the burr's
    /// surface slides.
    pub removal_mm3_per_n_m: f64,
    /// Contact force per volume of shell inside the burr (the voxel contact's penalty).
    pub contact_stiffness_n_per_mm3: f64,
    /// Cutting (tangential) force of the spinning burr per normal force.
    pub cutting_force_ratio: f64,
    /// Stiffness of the arm and handpiece at the burr, along the vertical.
    pub arm_stiffness_n_per_mm: f64,
    /// Young's modulus of the shell.
    pub shell_modulus_gpa: f64,
    /// Poisson's ratio of the shell.
    pub shell_poisson: f64,
    /// Young's modulus of the membrane, pressed as an elastic foundation.
    pub membrane_modulus_mpa: f64,
    /// Archard wear of the membrane: depth worn per MPa of pressure per metre slid.
    pub membrane_wear_um_per_mpa_m: f64,
    /// The burr touches the membrane from this far above it (run-out and servo error).
    pub contact_gap_um: f64,
    /// The membrane tears when pressed deeper than this share of its thickness.
    pub membrane_penetration_limit: f64,
    /// ... or wears through when this share of its thickness is worn away.
    pub membrane_wear_limit: f64,
    /// The judge: the patch lifts out when, at every angle, the thinnest shell left across
    /// the groove is at most this.
    pub residual_shell_um: f64,
    /// A trial that has not stopped by then is a timeout.
    pub max_time_min: f64,
    /// Joint servo stiffness per effective inertia.
    pub servo_stiffness_per_s2: f64,
    /// Joint servo damping per effective inertia.
    pub servo_damping_per_s: f64,
    /// Joint servo integral gain (removes the sag under gravity).
    pub servo_integral_per_s: f64,
    /// The force/torque sensor between the flange and the handpiece.
    pub force_sensor: ForceSensorConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substep_hz: 240.0,
            voxel_um: 20.0,
            band_half_width_mm: 0.6,
            burr_radius_mm: 0.25,
            spindle_rpm: 30_000.0,
            removal_mm3_per_n_m: 1.5,
            contact_stiffness_n_per_mm3: 50.0,
            cutting_force_ratio: 0.5,
            arm_stiffness_n_per_mm: 1.0,
            shell_modulus_gpa: 39.9,
            shell_poisson: 0.345,
            membrane_modulus_mpa: 10.0,
            membrane_wear_um_per_mpa_m: 72.0,
            contact_gap_um: 10.0,
            membrane_penetration_limit: 0.35,
            membrane_wear_limit: 0.5,
            residual_shell_um: 100.0,
            max_time_min: 60.0,
            servo_stiffness_per_s2: 1e6,
            servo_damping_per_s: 2e3,
            servo_integral_per_s: 50.0,
            force_sensor: ForceSensorConfig::default(),
        }
    }
}

/// `[sim.force_sensor]`: the simulated 6-axis force/torque sensor between the flange and the
/// handpiece (docs/simulator.md, "Force sensor").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceSensorConfig {
    /// Samples per second; a whole divisor of `sim.substep_hz`.
    pub sample_hz: f64,
    /// Cut-off of its first-order output filter.
    pub filter_hz: f64,
    /// Output noise per force axis (standard deviation).
    pub force_noise_mn: f64,
    /// Output noise per torque axis.
    pub torque_noise_n_mm: f64,
    /// The spindle's vibration left after the filter, per force axis.
    pub vibration_mn: f64,
    /// Spread of the bias per force axis, drawn per trial.
    pub force_bias_mn: f64,
    /// Random-walk drift per force axis.
    pub force_drift_mn_per_sqrt_s: f64,
    /// Force resolution (one count).
    pub force_resolution_mn: f64,
    /// Torque resolution.
    pub torque_resolution_n_mm: f64,
    /// The handpiece's mass, hung on the sensor.
    pub handpiece_mass_g: f64,
    /// From the sensor to the handpiece's centre of mass along the drill axis.
    pub handpiece_com_mm: f64,
    /// From the sensor to the burr centre along the drill axis.
    pub tool_length_mm: f64,
}

impl Default for ForceSensorConfig {
    fn default() -> Self {
        Self {
            sample_hz: 240.0,
            filter_hz: 35.0,
            force_noise_mn: 3.0,
            torque_noise_n_mm: 0.016,
            vibration_mn: 5.0,
            force_bias_mn: 50.0,
            force_drift_mn_per_sqrt_s: 0.1,
            force_resolution_mn: 3.125,
            torque_resolution_n_mm: 0.015625,
            handpiece_mass_g: 120.0,
            handpiece_com_mm: 47.5,
            tool_length_mm: 115.0,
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

impl Default for EggConfig {
    /// The paper scenario's eggs.
    fn default() -> Self {
        Scenario::default_with_base(Path::new("")).egg
    }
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
