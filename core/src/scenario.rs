//! The scenario file: typed TOML, validated after parsing.
//!
//! A scenario says which platform runs (`[backend]`), how the planner drills (`[planner]`),
//! which eggs are drawn (`[egg]`), how completion is estimated (`[perception]`) and how many
//! trials run from which seed (`[trials]`). Fields carry their unit in their name
//! (`radius_mm`); [`PlannerConfig::params`] and friends convert to SI for the code.
//!
//! Loading never half-succeeds: [`Scenario::load`] returns a [`Scenario`] whose every field has
//! been checked, or a [`ScenarioError`] that names the file, the field path (`planner.radius_mm`)
//! and, where the TOML gives it, the line and column. Path fields are resolved relative to the
//! directory of the scenario file.
//!
//! The commented default scenario is `scenarios/paper-egg.toml`, the paper's experiment; it is
//! embedded here as [`DEFAULT_SCENARIO_TOML`].

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::control::ControllerConfig;
use crate::planner::{PlannerError, PlannerParams, StopRule};
use crate::spline::SplineKind;

/// The commented default scenario (the paper's 20-egg experiment), as TOML text.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../scenarios/paper-egg.toml");

/// A complete, validated scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free text: what this scenario is for.
    #[serde(default)]
    pub description: String,
    /// Which platform runs the trials.
    pub backend: BackendConfig,
    /// The trajectory planner.
    pub planner: PlannerConfig,
    /// The distributions eggs are drawn from (used by the simulator; the paper's eggs when
    /// the section is left out).
    #[serde(default)]
    pub egg: EggConfig,
    /// The task-space controller (defaults when the section is left out).
    #[serde(default)]
    pub controller: ControllerConfig,
    /// How completion is estimated.
    pub perception: PerceptionConfig,
    /// The simulator (defaults when the section is left out).
    #[serde(default)]
    pub sim: SimConfig,
    /// The camera above the egg (defaults when the section is left out).
    #[serde(default)]
    pub camera: CameraConfig,
    /// How many trials, from which seed.
    pub trials: TrialsConfig,
}

/// `[backend]`: which platform runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackendConfig {
    /// `"sim"` or `"real"`.
    pub kind: BackendKind,
    /// `[backend.real]`: the COBOTTA and camera, required when `kind = "real"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub real: Option<RealConfig>,
}

/// The b-CAP transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransportKind {
    /// Datagrams with retries (SmartArmStack's choice for the COBOTTA).
    Udp,
    /// A stream.
    Tcp,
}

impl TransportKind {
    /// The name of the transport in the scenario file (and in `udp:IP:PORT` addresses).
    pub fn name(self) -> &'static str {
        match self {
            TransportKind::Udp => "udp",
            TransportKind::Tcp => "tcp",
        }
    }
}

/// `[backend.real]`: the real COBOTTA over b-CAP and its camera (`docs/hardware.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealConfig {
    /// The controller's IP address (the COBOTTA's factory address is 192.168.0.1).
    pub address: std::net::IpAddr,
    /// b-CAP port.
    #[serde(default = "default_bcap_port")]
    pub port: u16,
    /// `"udp"` or `"tcp"`.
    #[serde(default = "default_transport")]
    pub protocol: TransportKind,
    /// Slave-mode cycle: one `slvMove` target per cycle, 4–8 ms.
    #[serde(default = "default_cycle_ms")]
    pub cycle_ms: f64,
    /// Reply timeout of each slave-mode call.
    #[serde(default = "default_reply_timeout_ms")]
    pub reply_timeout_ms: f64,
    /// UDP attempts per call, 1–7.
    #[serde(default = "default_retries")]
    pub retries: u32,
    /// A joint velocity command older than this is dropped and the arm holds.
    #[serde(default = "default_command_deadline_ms")]
    pub command_deadline_ms: f64,
    /// The controller's own watchdog (`ServiceStart` `WDT=`), ≥ 80 ms.
    #[serde(default = "default_controller_watchdog_ms")]
    pub controller_watchdog_ms: u64,
    /// `ExtSpeed`, percent of the controller's limits.
    #[serde(default = "default_ext_speed_percent")]
    pub ext_speed_percent: f64,
    /// Wait after each power-up step (SmartArmStack: 6 s).
    #[serde(default = "default_settle_ms")]
    pub settle_ms: u64,
    /// The drilling frame's origin in the arm's base frame: the circle's centre, at the height
    /// of the burr centre touching the highest point of the shell along the circle.
    pub circle_centre_mm: [f64; 3],
    /// The burr must start this close to the start of the path (the operator jogs it there).
    #[serde(default = "default_start_tolerance_mm")]
    pub start_tolerance_mm: f64,
    /// The workspace box reaches this far beyond the circle in x and y.
    #[serde(default = "default_workspace_margin_mm")]
    pub workspace_margin_mm: f64,
    /// ... and this far above the drilling frame's origin.
    #[serde(default = "default_clearance_mm")]
    pub clearance_mm: f64,
    /// The burr centre never goes deeper than this below the origin.
    pub depth_limit_mm: f64,
    /// Consecutive `E_BUF_FULL` replies tolerated.
    #[serde(default = "default_max_buf_full")]
    pub max_buf_full: u32,
    /// A session that has not met the stop rule after this long ends.
    #[serde(default = "default_real_max_time_min")]
    pub max_time_min: f64,
    /// Where frames come from.
    pub camera: RealCameraConfig,
}

/// `[backend.real.camera]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RealCameraConfig {
    /// Replay the PNG/JPEG files of a folder in name order.
    Folder {
        /// The folder (relative to the scenario file).
        path: PathBuf,
        /// Frames per second.
        fps: f64,
    },
    /// A V4L2 device (needs the `v4l2` feature).
    V4l2 {
        /// `/dev/videoN`.
        device: PathBuf,
        /// `"YUYV"` or `"MJPG"`.
        fourcc: String,
        /// Capture width (the model's intrinsics are scaled to it).
        width_px: u32,
        /// Capture height.
        height_px: u32,
    },
}

fn default_bcap_port() -> u16 {
    5007
}
fn default_transport() -> TransportKind {
    TransportKind::Udp
}
fn default_cycle_ms() -> f64 {
    8.0
}
fn default_reply_timeout_ms() -> f64 {
    50.0
}
fn default_retries() -> u32 {
    3
}
fn default_command_deadline_ms() -> f64 {
    100.0
}
fn default_controller_watchdog_ms() -> u64 {
    400
}
fn default_ext_speed_percent() -> f64 {
    20.0
}
fn default_settle_ms() -> u64 {
    6000
}
fn default_start_tolerance_mm() -> f64 {
    1.0
}
fn default_workspace_margin_mm() -> f64 {
    3.0
}
fn default_clearance_mm() -> f64 {
    10.0
}
fn default_max_buf_full() -> u32 {
    5
}
fn default_real_max_time_min() -> f64 {
    30.0
}

/// The platform behind the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The simulated arm, egg and camera.
    Sim,
    /// The real COBOTTA over b-CAP and a real camera.
    Real,
}

impl BackendKind {
    /// The name of the kind in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Sim => "sim",
            BackendKind::Real => "real",
        }
    }
}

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
    /// Stop when at least this fraction of the points ...
    pub stop_point_fraction: f64,
    /// ... has at least this completion.
    pub stop_completion: f64,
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
    /// The planner's parameters in SI.
    pub fn params(&self) -> Result<PlannerParams, PlannerError> {
        Ok(PlannerParams {
            n_points: self.n_points,
            radius_m: self.radius_mm * 1e-3,
            v0_m_per_s: self.v0_um_per_s * 1e-6,
            period_s: 1.0 / self.control_hz,
            tangential_speed_m_per_s: self.tangential_speed_mm_per_s * 1e-3,
            stop: StopRule::new(self.stop_point_fraction, self.stop_completion)?,
            interpolation: self.interpolation,
            tool_axis: self.tool_axis(),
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
    /// Offset of the egg's axis from the circle centre along x.
    pub offset_x_mm: Dist,
    /// Offset along y.
    pub offset_y_mm: Dist,
    /// Tilt about the x axis.
    pub tilt_x_deg: Dist,
    /// Tilt about the y axis.
    pub tilt_y_deg: Dist,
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
    /// Directory of the trained network (config + weights); required for `kind = "network"`.
    /// Relative to the scenario file. Opened when a trial starts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<PathBuf>,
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

/// `[sim]`: the simulated platform: physics, voxels, the drill's material law, the membrane's
/// damage model and the judge.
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
    /// A voxel inside the burr goes after 1/rate seconds of contact.
    pub removal_rate_per_s: f64,
    /// Contact force per interference volume.
    pub contact_stiffness_n_per_mm3: f64,
    /// The membrane ruptures when the burr reaches deeper than this below its top.
    pub membrane_tolerance_um: f64,
    /// ... or when the burr rubs one place of it for longer than this in all.
    pub rub_limit_s: f64,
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
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substep_hz: 240.0,
            voxel_um: 20.0,
            band_half_width_mm: 0.6,
            burr_radius_mm: 0.25,
            removal_rate_per_s: 50.0,
            contact_stiffness_n_per_mm3: 50.0,
            membrane_tolerance_um: 30.0,
            rub_limit_s: 1.0,
            residual_shell_um: 100.0,
            max_time_min: 60.0,
            servo_stiffness_per_s2: 1e6,
            servo_damping_per_s: 2e3,
            servo_integral_per_s: 50.0,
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

/// A 1-based line and column in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// Line, from 1.
    pub line: usize,
    /// Column (in characters), from 1.
    pub column: usize,
}

/// One thing wrong with one field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldProblem {
    /// Dotted path of the field, `planner.radius_mm`; empty for the document itself.
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// Where in the file, when known.
    pub location: Option<Location>,
}

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{}: cannot read scenario: {source}", path.display())]
    Read {
        /// The scenario file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{}{}: not valid TOML: {message}", path.display(), at(location))]
    Syntax {
        /// The scenario file.
        path: PathBuf,
        /// Where the parser stopped.
        location: Option<Location>,
        /// The parser's message.
        message: String,
    },
    /// Fields are unknown, missing, of the wrong type, or out of range.
    #[error("{}", Problems { path, problems })]
    Invalid {
        /// The scenario file.
        path: PathBuf,
        /// Every problem found, in file order where known.
        problems: Vec<FieldProblem>,
    },
}

impl ScenarioError {
    /// The problems with fields, if that is what went wrong.
    pub fn problems(&self) -> &[FieldProblem] {
        match self {
            ScenarioError::Invalid { problems, .. } => problems,
            _ => &[],
        }
    }
}

fn at(location: &Option<Location>) -> String {
    location
        .map(|l| format!(":{}:{}", l.line, l.column))
        .unwrap_or_default()
}

struct Problems<'a> {
    path: &'a Path,
    problems: &'a [FieldProblem],
}

impl fmt::Display for Problems<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, p) in self.problems.iter().enumerate() {
            if k > 0 {
                writeln!(f)?;
            }
            let field = if p.field.is_empty() {
                "(document)"
            } else {
                &p.field
            };
            write!(
                f,
                "{}{}: {field}: {}",
                self.path.display(),
                at(&p.location),
                p.message
            )?;
        }
        Ok(())
    }
}

impl Scenario {
    /// Reads, parses and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_owned(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, path, base)
    }

    /// The default scenario: the paper's experiment, with paths relative to `base_dir`.
    pub fn default_with_base(base_dir: &Path) -> Self {
        Self::from_toml_str(
            DEFAULT_SCENARIO_TOML,
            Path::new("scenarios/paper-egg.toml"),
            base_dir,
        )
        .expect("the embedded default scenario is valid (tested)")
    }

    /// Parses and validates scenario text. `origin` names the text in errors; relative path
    /// fields are resolved against `base_dir`.
    pub fn from_toml_str(
        text: &str,
        origin: &Path,
        base_dir: &Path,
    ) -> Result<Self, ScenarioError> {
        let document = toml::de::DeTable::parse(text).map_err(|e| ScenarioError::Syntax {
            path: origin.to_owned(),
            location: e.span().map(|s| location_of(text, s.start)),
            message: e.message().trim().to_owned(),
        })?;
        let spans = SpanIndex {
            text,
            root: document.get_ref(),
        };
        let invalid = |problems| ScenarioError::Invalid {
            path: origin.to_owned(),
            problems,
        };

        let deserializer = toml::de::Deserializer::from(document.clone());
        let mut scenario: Scenario =
            serde_path_to_error::deserialize(deserializer).map_err(|e| {
                let mut field = e.path().to_string();
                if field == "." {
                    field.clear();
                }
                let inner = e.into_inner();
                let message = inner.message().trim().to_owned();
                // serde names a missing field only in its message; put it in the path.
                if let Some(name) = backticked(&message, "missing field `") {
                    field = join(&field, name);
                }
                let location = inner
                    .span()
                    .map(|s| location_of(text, s.start))
                    .or_else(|| spans.locate(&field));
                invalid(vec![FieldProblem {
                    field,
                    message,
                    location,
                }])
            })?;

        let mut problems = scenario.validate();
        for p in &mut problems {
            p.location = spans.locate(&p.field);
        }
        // File order; problems with fields the file leaves out (defaults) last.
        problems.sort_by_key(|p| p.location.map_or((usize::MAX, 0), |l| (l.line, l.column)));
        if !problems.is_empty() {
            return Err(invalid(problems));
        }
        if let Some(model) = &mut scenario.perception.model
            && model.is_relative()
        {
            *model = base_dir.join(&*model);
        }
        if let Some(RealConfig {
            camera: RealCameraConfig::Folder { path, .. },
            ..
        }) = &mut scenario.backend.real
            && path.is_relative()
        {
            *path = base_dir.join(&*path);
        }
        Ok(scenario)
    }

    fn validate_backend(&self, v: &mut Validator) {
        let Some(r) = &self.backend.real else {
            if self.backend.kind == BackendKind::Real {
                v.fail(
                    "backend.real",
                    "kind = \"real\" needs a [backend.real] table (address, circle_centre_mm, depth_limit_mm, camera)".into(),
                );
            }
            return;
        };
        let f = |name: &str| format!("backend.real.{name}");
        if v.finite(&f("cycle_ms"), r.cycle_ms) && !(4.0..=8.0).contains(&r.cycle_ms) {
            v.fail(
                &f("cycle_ms"),
                format!(
                    "must lie in [4, 8] (the COBOTTA needs a target every 8 ms), got {}",
                    r.cycle_ms
                ),
            );
        }
        v.positive(&f("reply_timeout_ms"), r.reply_timeout_ms);
        if !(1..=7).contains(&r.retries) {
            v.fail(
                &f("retries"),
                format!("must lie in 1..=7, got {}", r.retries),
            );
        }
        if v.finite(&f("command_deadline_ms"), r.command_deadline_ms)
            && r.command_deadline_ms < r.cycle_ms
        {
            v.fail(
                &f("command_deadline_ms"),
                format!(
                    "must be ≥ cycle_ms ({}), got {}",
                    r.cycle_ms, r.command_deadline_ms
                ),
            );
        }
        if r.controller_watchdog_ms < 80 {
            v.fail(
                &f("controller_watchdog_ms"),
                format!(
                    "must be ≥ 80 (the controller's minimum), got {}",
                    r.controller_watchdog_ms
                ),
            );
        }
        if v.finite(&f("ext_speed_percent"), r.ext_speed_percent)
            && !(r.ext_speed_percent > 0.0 && r.ext_speed_percent <= 100.0)
        {
            v.fail(
                &f("ext_speed_percent"),
                format!("must lie in (0, 100], got {}", r.ext_speed_percent),
            );
        }
        for (k, x) in r.circle_centre_mm.iter().enumerate() {
            v.finite(&format!("backend.real.circle_centre_mm[{k}]"), *x);
        }
        v.positive(&f("start_tolerance_mm"), r.start_tolerance_mm);
        v.positive(&f("workspace_margin_mm"), r.workspace_margin_mm);
        v.positive(&f("clearance_mm"), r.clearance_mm);
        v.positive(&f("depth_limit_mm"), r.depth_limit_mm);
        v.positive(&f("max_time_min"), r.max_time_min);
        if r.clearance_mm.is_finite() && r.clearance_mm <= self.planner.start_height_mm {
            v.fail(
                &f("clearance_mm"),
                format!(
                    "must be above planner.start_height_mm ({} mm), got {}",
                    self.planner.start_height_mm, r.clearance_mm
                ),
            );
        }
        match &r.camera {
            RealCameraConfig::Folder { fps, .. } => v.positive("backend.real.camera.fps", *fps),
            RealCameraConfig::V4l2 {
                fourcc,
                width_px,
                height_px,
                ..
            } => {
                if fourcc != "YUYV" && fourcc != "MJPG" {
                    v.fail(
                        "backend.real.camera.fourcc",
                        format!("must be \"YUYV\" or \"MJPG\", got {fourcc:?}"),
                    );
                }
                if *width_px == 0 || *height_px == 0 || !width_px.is_multiple_of(2) {
                    v.fail(
                        "backend.real.camera.width_px",
                        format!(
                            "{width_px}x{height_px} is not a capture size (width even, both > 0)"
                        ),
                    );
                }
            }
        }
    }

    /// Every value and relation check; returns the problems found (empty when valid).
    fn validate(&self) -> Vec<FieldProblem> {
        let mut v = Validator::default();
        self.validate_backend(&mut v);
        let p = &self.planner;
        if p.n_points < 3 {
            v.fail(
                "planner.n_points",
                format!("must be ≥ 3, got {}", p.n_points),
            );
        } else if p.n_points > 100_000 {
            v.fail(
                "planner.n_points",
                format!("must be ≤ 100000, got {}", p.n_points),
            );
        }
        v.positive("planner.radius_mm", p.radius_mm);
        v.positive("planner.v0_um_per_s", p.v0_um_per_s);
        v.positive("planner.control_hz", p.control_hz);
        v.positive(
            "planner.tangential_speed_mm_per_s",
            p.tangential_speed_mm_per_s,
        );
        v.fraction("planner.stop_point_fraction", p.stop_point_fraction);
        v.fraction("planner.stop_completion", p.stop_completion);
        v.at_least("planner.start_height_mm", p.start_height_mm, 0.0);
        if v.finite("planner.tool_tilt_deg", p.tool_tilt_deg)
            && !(0.0..=60.0).contains(&p.tool_tilt_deg)
        {
            v.fail(
                "planner.tool_tilt_deg",
                format!("must lie in [0, 60], got {}", p.tool_tilt_deg),
            );
        }

        let e = &self.egg;
        let length = v.dist("egg.length_mm", &e.length_mm, Range::positive());
        let breadth = v.dist("egg.breadth_mm", &e.breadth_mm, Range::positive());
        v.dist("egg.asymmetry", &e.asymmetry, Range::half_open(0.0, 0.5));
        v.dist("egg.offset_x_mm", &e.offset_x_mm, Range::finite());
        v.dist("egg.offset_y_mm", &e.offset_y_mm, Range::finite());
        v.dist("egg.tilt_x_deg", &e.tilt_x_deg, Range::closed(-45.0, 45.0));
        v.dist("egg.tilt_y_deg", &e.tilt_y_deg, Range::closed(-45.0, 45.0));
        let shell = v.dist(
            "egg.shell_thickness_mm",
            &e.shell_thickness_mm,
            Range::positive(),
        );
        v.at_least(
            "egg.shell_thickness_variation_mm",
            e.shell_thickness_variation_mm,
            0.0,
        );
        v.positive(
            "egg.shell_correlation_length_mm",
            e.shell_correlation_length_mm,
        );
        v.dist(
            "egg.membrane_thickness_mm",
            &e.membrane_thickness_mm,
            Range::positive(),
        );
        if let (Some((l_min, _)), Some((_, b_max))) = (length, breadth)
            && b_max > l_min
        {
            v.fail(
                "egg.breadth_mm",
                format!("can reach {b_max} mm, more than the smallest length {l_min} mm"),
            );
        }
        if let Some((b_min, _)) = breadth
            && p.radius_mm.is_finite()
            && p.radius_mm >= 0.5 * b_min
        {
            v.fail(
                "planner.radius_mm",
                format!(
                    "{} mm does not fit on an egg as narrow as egg.breadth_mm allows ({b_min} mm)",
                    p.radius_mm
                ),
            );
        }
        if let Some((s_min, _)) = shell
            && e.shell_thickness_variation_mm.is_finite()
            && e.shell_thickness_variation_mm >= s_min
        {
            v.fail(
                "egg.shell_thickness_variation_mm",
                format!(
                    "{} mm must be smaller than the thinnest mean shell ({s_min} mm)",
                    e.shell_thickness_variation_mm
                ),
            );
        }

        if p.control_hz.is_finite() && p.control_hz > 0.0 {
            for (field, message) in self.controller.problems(1.0 / p.control_hz) {
                v.fail(&format!("controller.{field}"), message);
            }
        }

        let sim = &self.sim;
        for (field, value) in [
            ("sim.substep_hz", sim.substep_hz),
            ("sim.voxel_um", sim.voxel_um),
            ("sim.band_half_width_mm", sim.band_half_width_mm),
            ("sim.burr_radius_mm", sim.burr_radius_mm),
            ("sim.removal_rate_per_s", sim.removal_rate_per_s),
            (
                "sim.contact_stiffness_n_per_mm3",
                sim.contact_stiffness_n_per_mm3,
            ),
            ("sim.membrane_tolerance_um", sim.membrane_tolerance_um),
            ("sim.rub_limit_s", sim.rub_limit_s),
            ("sim.residual_shell_um", sim.residual_shell_um),
            ("sim.max_time_min", sim.max_time_min),
            ("sim.servo_stiffness_per_s2", sim.servo_stiffness_per_s2),
            ("sim.servo_damping_per_s", sim.servo_damping_per_s),
            ("sim.servo_integral_per_s", sim.servo_integral_per_s),
        ] {
            v.positive(field, value);
        }
        if sim.voxel_um.is_finite() && sim.voxel_um > 20.0 {
            v.fail(
                "sim.voxel_um",
                format!(
                    "must be ≤ 20 (a 300 µm shell then spans ≥ 15 voxels), got {}",
                    sim.voxel_um
                ),
            );
        }
        if sim.substep_hz.is_finite() && p.control_hz.is_finite() && p.control_hz > 0.0 {
            let ratio = sim.substep_hz / p.control_hz;
            if ratio < 1.0 || (ratio - ratio.round()).abs() > 1e-9 {
                v.fail(
                    "sim.substep_hz",
                    format!(
                        "{} Hz must be a whole multiple of planner.control_hz ({} Hz)",
                        sim.substep_hz, p.control_hz
                    ),
                );
            }
        }
        if sim.band_half_width_mm.is_finite()
            && sim.burr_radius_mm.is_finite()
            && sim.band_half_width_mm <= sim.burr_radius_mm
        {
            v.fail(
                "sim.band_half_width_mm",
                format!(
                    "{} mm must exceed sim.burr_radius_mm ({} mm) so the burr stays in the band",
                    sim.band_half_width_mm, sim.burr_radius_mm
                ),
            );
        }

        let cam = &self.camera;
        for (field, px) in [
            ("camera.width_px", cam.width_px),
            ("camera.height_px", cam.height_px),
        ] {
            if !(16..=4096).contains(&px) {
                v.fail(field, format!("must lie in [16, 4096], got {px}"));
            }
        }
        v.positive("camera.distance_mm", cam.distance_mm);
        for (k, o) in cam.offset_mm.iter().enumerate() {
            let field = format!("camera.offset_mm[{k}]");
            if v.finite(&field, *o) && cam.distance_mm.is_finite() && o.abs() > cam.distance_mm {
                v.fail(
                    &field,
                    format!("{o} mm is more than the camera's height: it would look sideways"),
                );
            }
        }
        if cam.blur_px > 8 {
            v.fail(
                "camera.blur_px",
                format!("must be at most 8, got {}", cam.blur_px),
            );
        }
        v.positive("camera.view_mm", cam.view_mm);
        if v.finite("camera.noise_std", cam.noise_std) && !(0.0..=0.5).contains(&cam.noise_std) {
            v.fail(
                "camera.noise_std",
                format!("must lie in [0, 0.5], got {}", cam.noise_std),
            );
        }
        let circle = 2.0 * (p.radius_mm + sim.band_half_width_mm);
        if cam.view_mm.is_finite()
            && circle.is_finite()
            && cam.view_mm * (cam.height_px.min(cam.width_px) as f64 / cam.width_px.max(1) as f64)
                < circle
        {
            v.fail(
                "camera.view_mm",
                format!(
                    "{} mm does not show the whole {circle} mm band around the circle",
                    cam.view_mm
                ),
            );
        }

        let q = &self.perception;
        v.positive("perception.perception_hz", q.perception_hz);
        if q.perception_hz.is_finite() && p.control_hz.is_finite() && q.perception_hz > p.control_hz
        {
            v.fail(
                "perception.perception_hz",
                format!(
                    "{} Hz is faster than planner.control_hz ({} Hz)",
                    q.perception_hz, p.control_hz
                ),
            );
        }
        match (q.kind, &q.model) {
            (PerceptionKind::Network, None) => v.fail(
                "perception.model",
                "is required when perception.kind = \"network\"".into(),
            ),
            (_, Some(m)) if m.as_os_str().is_empty() => {
                v.fail("perception.model", "must not be empty".into())
            }
            _ => {}
        }

        if self.trials.count == 0 {
            v.fail("trials.count", "must be ≥ 1, got 0".into());
        }
        v.problems
    }
}

/// The allowed range of a quantity, for checking a distribution's support.
#[derive(Debug, Clone, Copy)]
struct Range {
    min: f64,
    max: f64,
    min_inclusive: bool,
    max_inclusive: bool,
}

impl Range {
    fn positive() -> Self {
        Self::half_open(0.0, f64::INFINITY).exclusive_min()
    }
    fn finite() -> Self {
        Self::closed(f64::MIN, f64::MAX)
    }
    fn closed(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            min_inclusive: true,
            max_inclusive: true,
        }
    }
    fn half_open(min: f64, max: f64) -> Self {
        Self {
            max_inclusive: false,
            ..Self::closed(min, max)
        }
    }
    fn exclusive_min(self) -> Self {
        Self {
            min_inclusive: false,
            ..self
        }
    }
    fn admits_min(&self, x: f64) -> bool {
        if self.min_inclusive {
            x >= self.min
        } else {
            x > self.min
        }
    }
    fn admits_max(&self, x: f64) -> bool {
        if self.max_inclusive {
            x <= self.max
        } else {
            x < self.max
        }
    }
    fn describe(&self) -> String {
        let lo = if self.min_inclusive { '[' } else { '(' };
        let hi = if self.max_inclusive { ']' } else { ')' };
        let fmt = |x: f64| {
            if x >= f64::MAX {
                "∞".to_owned()
            } else if x <= f64::MIN {
                "-∞".to_owned()
            } else {
                x.to_string()
            }
        };
        format!("{lo}{}, {}{hi}", fmt(self.min), fmt(self.max))
    }
}

#[derive(Default)]
struct Validator {
    problems: Vec<FieldProblem>,
}

impl Validator {
    fn fail(&mut self, field: &str, message: String) {
        self.problems.push(FieldProblem {
            field: field.to_owned(),
            message,
            location: None,
        });
    }

    fn finite(&mut self, field: &str, x: f64) -> bool {
        if !x.is_finite() {
            self.fail(field, format!("must be a finite number, got {x}"));
        }
        x.is_finite()
    }

    fn positive(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x <= 0.0 {
            self.fail(field, format!("must be > 0, got {x}"));
        }
    }

    fn at_least(&mut self, field: &str, x: f64, min: f64) {
        if self.finite(field, x) && x < min {
            self.fail(field, format!("must be ≥ {min}, got {x}"));
        }
    }

    fn fraction(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && !(x > 0.0 && x <= 1.0) {
            self.fail(field, format!("must lie in (0, 1], got {x}"));
        }
    }

    /// Checks a distribution's parameters and that its support lies in `allowed`; returns the
    /// support when valid.
    fn dist(&mut self, field: &str, dist: &Dist, allowed: Range) -> Option<(f64, f64)> {
        let before = self.problems.len();
        let sub = |name: &str| format!("{field}.{name}");
        match *dist {
            Dist::Fixed { value } => {
                self.finite(&sub("value"), value);
            }
            Dist::Uniform { min, max } => {
                if self.finite(&sub("min"), min) & self.finite(&sub("max"), max) && min > max {
                    self.fail(&sub("max"), format!("must be ≥ min ({min}), got {max}"));
                }
            }
            Dist::Normal {
                mean,
                std,
                min,
                max,
            } => {
                self.finite(&sub("mean"), mean);
                if self.finite(&sub("std"), std) && std < 0.0 {
                    self.fail(&sub("std"), format!("must be ≥ 0, got {std}"));
                }
                let lo = min.is_none_or(|x| self.finite(&sub("min"), x));
                let hi = max.is_none_or(|x| self.finite(&sub("max"), x));
                if lo && hi {
                    if let (Some(lo), Some(hi)) = (min, max)
                        && lo >= hi
                    {
                        self.fail(&sub("max"), format!("must be > min ({lo}), got {hi}"));
                    } else if min.is_some_and(|lo| lo > mean) || max.is_some_and(|hi| hi < mean) {
                        self.fail(
                            &sub("mean"),
                            format!("{mean} lies outside its truncation bounds"),
                        );
                    }
                }
            }
        }
        if self.problems.len() > before {
            return None;
        }
        let (lo, hi) = dist.support();
        let (lo_name, hi_name) = match dist {
            Dist::Fixed { .. } => ("value", "value"),
            _ => ("min", "max"),
        };
        if !allowed.admits_min(lo) {
            let message = if lo == f64::NEG_INFINITY {
                format!(
                    "an untruncated normal can go below the allowed range {}: set min",
                    allowed.describe()
                )
            } else {
                format!("{lo} is outside the allowed range {}", allowed.describe())
            };
            self.fail(&sub(lo_name), message);
        }
        if !allowed.admits_max(hi) {
            let message = if hi == f64::INFINITY {
                format!(
                    "an untruncated normal can go above the allowed range {}: set max",
                    allowed.describe()
                )
            } else {
                format!("{hi} is outside the allowed range {}", allowed.describe())
            };
            self.fail(&sub(hi_name), message);
        }
        (self.problems.len() == before).then_some((lo, hi))
    }
}

/// Finds where a dotted field path sits in the parsed document.
struct SpanIndex<'a> {
    text: &'a str,
    root: &'a toml::de::DeTable<'a>,
}

impl SpanIndex<'_> {
    /// The location of the deepest part of `field` present in the document.
    fn locate(&self, field: &str) -> Option<Location> {
        let mut table = self.root;
        let mut found = None;
        for key in field.split('.').filter(|k| !k.is_empty()) {
            let Some((k, value)) = table.get_key_value(key) else {
                break;
            };
            found = Some(if value.get_ref().is_table() {
                k.span().start
            } else {
                value.span().start
            });
            match value.get_ref().as_table() {
                Some(t) => table = t,
                None => break,
            }
        }
        found.map(|offset| location_of(self.text, offset))
    }
}

fn location_of(text: &str, offset: usize) -> Location {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    Location {
        line,
        column: before[line_start..].chars().count() + 1,
    }
}

fn backticked<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    let rest = message.strip_prefix(prefix)?;
    rest.split('`').next()
}

fn join(path: &str, name: &str) -> String {
    if path.is_empty() {
        name.to_owned()
    } else {
        format!("{path}.{name}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str(text, Path::new("t.toml"), Path::new("/base"))
    }

    fn edited(from: &str, to: &str) -> String {
        assert!(
            DEFAULT_SCENARIO_TOML.contains(from),
            "{from:?} not in default"
        );
        DEFAULT_SCENARIO_TOML.replacen(from, to, 1)
    }

    fn problem(text: &str) -> FieldProblem {
        match parse(text) {
            Err(ScenarioError::Invalid { problems, .. }) => problems[0].clone(),
            other => panic!("expected invalid fields, got {other:?}"),
        }
    }

    #[test]
    fn default_scenario_is_the_papers_experiment() {
        let s = Scenario::default_with_base(Path::new("/base/scenarios"));
        assert_eq!(s.backend.kind, BackendKind::Sim);
        assert_eq!(s.planner.v0_um_per_s, 6.0);
        assert_eq!(s.planner.radius_mm, 8.0);
        assert_eq!(s.planner.control_hz, 30.0);
        assert_eq!(s.planner.stop_point_fraction, 0.8);
        assert_eq!(s.planner.stop_completion, 0.85);
        assert_eq!(s.trials.count, 20);
        assert_eq!(s.perception.kind, PerceptionKind::Network);
        let params = s.planner.params().unwrap();
        assert!((params.period_s - 1.0 / 30.0).abs() < 1e-15);
        assert!((params.radius_m - 8e-3).abs() < 1e-15);
        assert!((params.v0_m_per_s - 6e-6).abs() < 1e-18);
    }

    #[test]
    fn relative_paths_resolve_against_the_scenario_directory() {
        let s = Scenario::default_with_base(Path::new("/base/scenarios"));
        let model = s.perception.model.unwrap();
        assert!(model.starts_with("/base/scenarios"), "{model:?}");
        let abs = edited("model = \"../assets/", "model = \"/abs/");
        let s = parse(&abs).unwrap();
        assert!(s.perception.model.unwrap().starts_with("/abs"));
    }

    #[test]
    fn unknown_field_names_its_path_and_line() {
        let p = problem(&edited("radius_mm =", "radius_cm ="));
        assert!(p.field.starts_with("planner"), "{p:?}");
        assert!(p.message.contains("radius_cm"), "{p:?}");
        let line = DEFAULT_SCENARIO_TOML
            .lines()
            .position(|l| l.starts_with("radius_mm"))
            .unwrap()
            + 1;
        assert_eq!(p.location.map(|l| l.line), Some(line), "{p:?}");
    }

    #[test]
    fn missing_field_is_named() {
        let text: String = DEFAULT_SCENARIO_TOML
            .lines()
            .filter(|l| !l.starts_with("v0_um_per_s"))
            .map(|l| format!("{l}\n"))
            .collect();
        let p = problem(&text);
        assert_eq!(p.field, "planner.v0_um_per_s", "{p:?}");
    }

    #[test]
    fn wrong_type_is_named() {
        let p = problem(&edited("n_points = 30", "n_points = \"thirty\""));
        assert_eq!(p.field, "planner.n_points", "{p:?}");
        assert!(p.location.is_some());
    }

    #[test]
    fn validation_reports_every_problem_with_its_location() {
        let text = edited("radius_mm = 8.0", "radius_mm = -8.0").replacen(
            "stop_completion = 0.85",
            "stop_completion = 1.5",
            1,
        );
        let err = parse(&text).unwrap_err();
        let fields: Vec<&str> = err.problems().iter().map(|p| p.field.as_str()).collect();
        assert_eq!(fields, ["planner.radius_mm", "planner.stop_completion"]);
        assert!(err.problems().iter().all(|p| p.location.is_some()));
        let shown = err.to_string();
        assert!(shown.contains("t.toml:"), "{shown}");
        assert!(shown.contains("must be > 0, got -8"), "{shown}");
    }

    #[test]
    fn distributions_are_checked() {
        let p = problem(&edited(
            "tilt_x_deg = { dist = \"normal\", mean = 0.0, std = 2.0, min = -10.0, max = 10.0 }",
            "tilt_x_deg = { dist = \"normal\", mean = 0.0, std = 2.0 }",
        ));
        assert_eq!(p.field, "egg.tilt_x_deg.min", "{p:?}");
        let p = problem(&edited(
            "dist = \"normal\", mean = 0.0, std = 2.0",
            "dist = \"normal\", mean = 0.0, std = -2.0",
        ));
        assert!(p.field.ends_with(".std"), "{p:?}");
        let p = problem(&edited(
            "dist = \"uniform\", min = 0.07, max = 0.1",
            "dist = \"uniform\", min = 0.1, max = 0.07",
        ));
        assert_eq!(p.field, "egg.membrane_thickness_mm.max", "{p:?}");
        let p = problem(&edited(
            "dist = \"uniform\", min = 0.07",
            "dist = \"triangular\", min = 0.07",
        ));
        assert!(p.field.starts_with("egg.membrane_thickness_mm"), "{p:?}");
        assert!(p.message.contains("triangular"), "{p:?}");
    }

    #[test]
    fn relations_between_fields_are_checked() {
        let p = problem(&edited("radius_mm = 8.0", "radius_mm = 30.0"));
        assert_eq!(p.field, "planner.radius_mm", "{p:?}");
        let p = problem(&edited("perception_hz = 5.0", "perception_hz = 60.0"));
        assert_eq!(p.field, "perception.perception_hz", "{p:?}");
        let text: String = DEFAULT_SCENARIO_TOML
            .lines()
            .filter(|l| !l.starts_with("model"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(problem(&text).field, "perception.model");
    }

    #[test]
    fn controller_gains_are_checked_against_the_control_period() {
        let p = problem(&edited(
            "position_gain_per_s = 10.0",
            "position_gain_per_s = 45.0",
        ));
        assert_eq!(p.field, "controller.position_gain_per_s", "{p:?}");
        assert!(p.location.is_some());
        let text: String = DEFAULT_SCENARIO_TOML
            .lines()
            .take_while(|l| !l.starts_with("[controller]"))
            .chain(
                DEFAULT_SCENARIO_TOML
                    .lines()
                    .skip_while(|l| !l.starts_with("[perception]")),
            )
            .map(|l| format!("{l}\n"))
            .collect();
        let s = parse(&text).unwrap();
        assert_eq!(s.controller, ControllerConfig::default());
    }

    #[test]
    fn syntax_errors_have_a_location() {
        match parse("[planner\nn_points = 3") {
            Err(ScenarioError::Syntax { location, .. }) => assert_eq!(location.unwrap().line, 1),
            other => panic!("{other:?}"),
        }
    }

    const REAL: &str = include_str!("../../scenarios/real-cobotta.toml");

    fn real_problem(from: &str, to: &str) -> FieldProblem {
        assert!(REAL.contains(from), "{from:?} not in real-cobotta.toml");
        problem(&REAL.replacen(from, to, 1))
    }

    #[test]
    fn real_backend_is_validated() {
        let s = parse(REAL).unwrap();
        assert_eq!(s.backend.kind, BackendKind::Real);
        let real = s.backend.real.as_ref().unwrap();
        assert_eq!(real.address.to_string(), "127.0.0.1");
        assert_eq!(real.protocol, TransportKind::Udp);
        // The replay folder resolves against the scenario's directory; [egg] defaults.
        match &real.camera {
            RealCameraConfig::Folder { path, .. } => assert!(path.starts_with("/base")),
            other => panic!("{other:?}"),
        }
        assert_eq!(s.egg, Scenario::default_with_base(Path::new("")).egg);
        for (from, to, field) in [
            ("cycle_ms = 8.0", "cycle_ms = 10.0", "backend.real.cycle_ms"),
            ("retries = 3", "retries = 9", "backend.real.retries"),
            (
                "controller_watchdog_ms = 400",
                "controller_watchdog_ms = 50",
                "backend.real.controller_watchdog_ms",
            ),
            (
                "command_deadline_ms = 100.0",
                "command_deadline_ms = 2.0",
                "backend.real.command_deadline_ms",
            ),
            (
                "ext_speed_percent = 20.0",
                "ext_speed_percent = 150.0",
                "backend.real.ext_speed_percent",
            ),
            (
                "depth_limit_mm = 2.0",
                "depth_limit_mm = -1.0",
                "backend.real.depth_limit_mm",
            ),
            (
                "clearance_mm = 10.0",
                "clearance_mm = 0.05",
                "backend.real.clearance_mm",
            ),
            ("fps = 1.5", "fps = 0.0", "backend.real.camera.fps"),
        ] {
            let p = real_problem(from, to);
            assert_eq!(p.field, field, "{p:?}");
            assert!(p.location.is_some(), "{p:?}");
        }
        let p = real_problem("address = \"127.0.0.1\"", "address = \"cobotta\"");
        assert!(p.field.contains("address"), "{p:?}");
        let p = real_problem("kind = \"folder\"", "kind = \"webcam\"");
        assert!(p.field.starts_with("backend.real.camera"), "{p:?}");
        let p = problem(&edited("kind = \"sim\"", "kind = \"real\""));
        assert_eq!(p.field, "backend.real", "{p:?}");
    }

    #[test]
    fn empty_document_is_missing_its_sections() {
        let p = problem("");
        assert_eq!(p.field, "backend", "{p:?}");
    }

    #[test]
    fn round_trips_through_serialization() {
        let s = Scenario::default_with_base(Path::new(""));
        let text = toml::to_string(&s).unwrap();
        assert_eq!(parse(&text).unwrap().planner, s.planner);
    }

    #[test]
    fn locations_count_characters_from_one() {
        assert_eq!(location_of("a\nbc", 3), Location { line: 2, column: 2 });
        assert_eq!(location_of("é = 1", 3), Location { line: 1, column: 3 });
    }
}
