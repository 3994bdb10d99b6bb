//! `[backend.real]`: the COBOTTA over b-CAP, its safety envelope, the Net F/T sensor and the
//! camera (docs/hardware.md), with the defaults of the fields a file may leave out, and their
//! checks.

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use trepan_core::scenario::Validator;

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
    /// Perception runs on its own thread; the loop halts (arm held, shut down) when its newest
    /// estimate's frame is older than this.
    #[serde(default = "default_estimate_staleness_ms")]
    pub estimate_staleness_ms: f64,
    /// Where frames come from.
    pub camera: RealCameraConfig,
    /// The force/torque sensor between the flange and the handpiece, if one is fitted (the
    /// journal and trepan methods need it).
    #[serde(default)]
    pub force_sensor: Option<NetFtSensorConfig>,
}

/// `[backend.real.force_sensor]`: an ATI Net F/T over RDT (docs/hardware.md,
/// "Force/torque sensor").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetFtSensorConfig {
    /// The Net F/T box's address.
    pub address: std::net::IpAddr,
    /// Its RDT port.
    #[serde(default = "default_rdt_port")]
    pub port: u16,
    /// Counts per newton, from the sensor's calibration (its web page or `netftcalapi.xml`).
    pub counts_per_n: f64,
    /// Counts per newton metre, from the same calibration.
    pub counts_per_n_m: f64,
    /// No record for this long halts the run.
    #[serde(default = "default_stale_after_ms")]
    pub stale_after_ms: f64,
    /// At most this many records may be missing in one gap of the sequence.
    #[serde(default = "default_max_lost")]
    pub max_lost: u32,
}

fn default_rdt_port() -> u16 {
    49152
}
fn default_stale_after_ms() -> f64 {
    50.0
}
fn default_max_lost() -> u32 {
    10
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

fn default_estimate_staleness_ms() -> f64 {
    1500.0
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
    trepan_core::envelope::DEFAULT_WORKSPACE_MARGIN_M * 1e3
}
fn default_clearance_mm() -> f64 {
    trepan_core::envelope::DEFAULT_CLEARANCE_M * 1e3
}
fn default_max_buf_full() -> u32 {
    5
}
fn default_real_max_time_min() -> f64 {
    30.0
}

/// What the checks of `[backend.real]` read of the drilling loop's sections.
#[derive(Debug, Clone, Copy)]
pub struct RealContext<'a> {
    /// `perception.perception_hz`: the estimate's staleness limit is at least its period.
    pub perception_hz: f64,
    /// `planner.start_height_mm`: the clearance lies above it.
    pub start_height_mm: f64,
    /// The preset of a method that reads a force sensor, if it does.
    pub force_needed_by: Option<&'a str>,
}

impl RealConfig {
    /// Every check of `[backend.real]`, with its relations to the drilling loop's sections.
    pub fn validate(&self, v: &mut Validator, context: &RealContext<'_>) {
        let r = self;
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
        let perception_period_ms = 1e3 / context.perception_hz;
        if v.finite(&f("estimate_staleness_ms"), r.estimate_staleness_ms)
            && perception_period_ms.is_finite()
            && r.estimate_staleness_ms < perception_period_ms
        {
            v.fail(
                &f("estimate_staleness_ms"),
                format!(
                    "must be ≥ the perception period (1000 / perception.perception_hz = {perception_period_ms:.0} ms), got {}",
                    r.estimate_staleness_ms
                ),
            );
        }
        if r.clearance_mm.is_finite() && r.clearance_mm <= context.start_height_mm {
            v.fail(
                &f("clearance_mm"),
                format!(
                    "must be above planner.start_height_mm ({} mm), got {}",
                    context.start_height_mm, r.clearance_mm
                ),
            );
        }
        match &r.force_sensor {
            Some(fs) => {
                let g = |name: &str| format!("backend.real.force_sensor.{name}");
                v.positive(&g("counts_per_n"), fs.counts_per_n);
                v.positive(&g("counts_per_n_m"), fs.counts_per_n_m);
                v.positive(&g("stale_after_ms"), fs.stale_after_ms);
            }
            None if context.force_needed_by.is_some() => v.fail(
                &f("force_sensor"),
                format!(
                    "method \"{}\" reads a force sensor: add [backend.real.force_sensor]",
                    context.force_needed_by.unwrap_or_default()
                ),
            ),
            None => {}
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

    /// The drilling frame in the arm's base frame: at [`circle_centre_mm`](Self::circle_centre_mm),
    /// axes along the base frame's.
    pub fn drilling_frame(&self) -> Isometry3<f64> {
        let c = self.circle_centre_mm;
        Isometry3::from_parts(
            Translation3::new(c[0] * 1e-3, c[1] * 1e-3, c[2] * 1e-3),
            UnitQuaternion::identity(),
        )
    }
}
