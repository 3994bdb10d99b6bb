//! `[backend.real]`: the COBOTTA over b-CAP, its safety envelope and the camera
//! (docs/hardware.md), with the defaults of the fields a file may leave out.

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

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
    crate::envelope::DEFAULT_WORKSPACE_MARGIN_M * 1e3
}
fn default_clearance_mm() -> f64 {
    crate::envelope::DEFAULT_CLEARANCE_M * 1e3
}
fn default_max_buf_full() -> u32 {
    5
}
fn default_real_max_time_min() -> f64 {
    30.0
}

impl RealConfig {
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
