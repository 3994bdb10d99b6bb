//! The real platform from a scenario's `[backend.real]`: the b-CAP link, the safety envelope,
//! the camera, and [`RealPlatform`], which runs core's loop in real time.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use trepan_core::arm::{Arm, ArmError};
use trepan_core::camera::{Camera, CameraError};
use trepan_core::control::{Controller, ToolGoal};
use trepan_core::kinematics::{SerialChain, poses};
use trepan_core::planner::Planner;
use trepan_core::scenario::{RealCameraConfig, RealConfig, Scenario, TransportKind};
use trepan_core::session::{Observation, Platform, PlatformError, SessionTiming, reach};

use crate::bcap::{Client, ClientConfig, Protocol};
use crate::camera::FolderCamera;
use crate::cobotta::{CobottaArm, CobottaLink, CycleConfig, DriverError, LinkConfig};
use crate::safety::Envelope;

/// Why the real platform could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// The scenario has no `[backend.real]`.
    #[error("the scenario has no [backend.real] table")]
    NotReal,
    /// Planner or controller parameters.
    #[error("{0}")]
    Parameters(String),
    /// The camera.
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    /// The link.
    #[error(transparent)]
    Driver(#[from] DriverError),
    /// The burr is not where the path starts.
    #[error(
        "the burr is {distance_mm:.2} mm from the start of the path (tolerance {tolerance_mm} mm): jog the drill to ({x:.2}, {y:.2}, {z:.2}) mm in the base frame first"
    )]
    NotAtStart {
        /// Distance from the start point.
        distance_mm: f64,
        /// The tolerance.
        tolerance_mm: f64,
        /// Start point, base frame, mm.
        x: f64,
        /// Start point, base frame, mm.
        y: f64,
        /// Start point, base frame, mm.
        z: f64,
    },
}

/// The scenario's `[backend.real]`.
pub fn real_config(scenario: &Scenario) -> Result<&RealConfig, SetupError> {
    scenario.backend.real.as_ref().ok_or(SetupError::NotReal)
}

/// The drilling frame in the arm's base frame: at the configured circle centre, axes along
/// the base frame's.
pub fn drilling_frame(real: &RealConfig) -> Isometry3<f64> {
    let c = real.circle_centre_mm;
    Isometry3::from_parts(
        Translation3::new(c[0] * 1e-3, c[1] * 1e-3, c[2] * 1e-3),
        UnitQuaternion::identity(),
    )
}

/// The planner, the controller and the loop timing of a scenario.
pub fn loop_parts(scenario: &Scenario) -> Result<(Planner, Controller, SessionTiming), SetupError> {
    let real = real_config(scenario)?;
    let params = scenario
        .planner
        .params()
        .map_err(|e| SetupError::Parameters(format!("planner: {e}")))?;
    let controller = Controller::new(
        SerialChain::cvr038(),
        scenario.controller.clone(),
        params.period_s,
    )
    .map_err(|e| SetupError::Parameters(format!("controller: {e}")))?;
    let planner = Planner::new(params, scenario.planner.start_z_m())
        .map_err(|e| SetupError::Parameters(format!("planner: {e}")))?;
    let timing = SessionTiming {
        perception_hz: scenario.perception.perception_hz,
        max_time_s: real.max_time_min * 60.0,
    };
    Ok((planner, controller, timing))
}

/// Where the burr starts: the planner's first target, base frame.
pub fn start_goal(scenario: &Scenario) -> Result<ToolGoal, SetupError> {
    let (planner, _, _) = loop_parts(scenario)?;
    Ok(first_goal(real_config(scenario)?, &planner))
}

fn first_goal(real: &RealConfig, planner: &Planner) -> ToolGoal {
    ToolGoal::from_target(&drilling_frame(real), &planner.target())
}

/// Joints that put the burr at the start of the path with the drill along its axis (what the
/// operator jogs the arm to; a fake controller starts there).
pub fn start_pose(scenario: &Scenario) -> Result<[f64; 6], SetupError> {
    let (planner, controller, _) = loop_parts(scenario)?;
    let goal = first_goal(real_config(scenario)?, &planner);
    let home = poses::radians(poses::HOME_DEG);
    let (q, error) = reach(&controller, &home, goal.position_m, goal.axis, 5000);
    if error > 1e-6 {
        return Err(SetupError::Parameters(format!(
            "the arm cannot reach the start of the path ({:.1} µm short)",
            error * 1e6
        )));
    }
    let mut out = [0.0; 6];
    out.copy_from_slice(&q);
    Ok(out)
}

/// The box and depth limit around the circle.
pub fn envelope(scenario: &Scenario) -> Result<Envelope, SetupError> {
    let real = real_config(scenario)?;
    Ok(Envelope::new(
        SerialChain::cvr038(),
        drilling_frame(real),
        (scenario.planner.radius_mm + real.workspace_margin_mm) * 1e-3,
        real.clearance_mm * 1e-3,
        real.depth_limit_mm * 1e-3,
    ))
}

/// The controller's socket address.
pub fn controller_addr(real: &RealConfig) -> SocketAddr {
    SocketAddr::new(real.address, real.port)
}

/// Opens the b-CAP session (no motion, no arm taken).
pub fn connect(real: &RealConfig) -> Result<CobottaLink, DriverError> {
    let protocol = match real.protocol {
        TransportKind::Udp => Protocol::Udp,
        TransportKind::Tcp => Protocol::Tcp,
    };
    // Set-up calls may take seconds (motor power); short timeouts come with slave mode.
    let client = Client::connect(controller_addr(real), protocol, ClientConfig::default())?;
    CobottaLink::open(
        client,
        &LinkConfig {
            controller_watchdog_ms: real.controller_watchdog_ms,
            invoke_timeout_ms: 180_000,
            ext_speed_percent: real.ext_speed_percent as f32,
            settle: Duration::from_millis(real.settle_ms),
        },
    )
}

/// How far the burr at joints `q` is from the start of the path, metres.
pub fn distance_from_start(scenario: &Scenario, q: &[f64]) -> Result<f64, SetupError> {
    distance_to(&start_goal(scenario)?, q)
}

fn distance_to(goal: &ToolGoal, q: &[f64]) -> Result<f64, SetupError> {
    let tip = SerialChain::cvr038()
        .forward(q)
        .map_err(|e| SetupError::Parameters(e.to_string()))?;
    Ok((tip.translation.vector - goal.position_m).norm())
}

/// Refuses to start unless the burr is within the start tolerance.
pub fn check_at_start(scenario: &Scenario, q: &[f64]) -> Result<(), SetupError> {
    let real = real_config(scenario)?;
    let goal = start_goal(scenario)?;
    let d = distance_to(&goal, q)?;
    if d * 1e3 > real.start_tolerance_mm {
        let p = goal.position_m * 1e3;
        return Err(SetupError::NotAtStart {
            distance_mm: d * 1e3,
            tolerance_mm: real.start_tolerance_mm,
            x: p.x,
            y: p.y,
            z: p.z,
        });
    }
    Ok(())
}

/// The scenario's camera, its model in the arm's base frame from `[camera]`.
pub fn open_camera(scenario: &Scenario) -> Result<Box<dyn Camera>, SetupError> {
    let real = real_config(scenario)?;
    let model = scenario.camera.model_in_drilling_frame().ok_or_else(|| {
        CameraError::Unavailable("the camera offset puts it in the drilling plane".into())
    })?;
    let mut model = model;
    model.pose = drilling_frame(real) * model.pose;
    match &real.camera {
        RealCameraConfig::Folder { path, fps } => {
            Ok(Box::new(FolderCamera::open(path, *fps, model)?))
        }
        #[cfg(feature = "v4l2")]
        RealCameraConfig::V4l2 {
            device,
            fourcc,
            width_px,
            height_px,
        } => Ok(Box::new(crate::camera::V4l2Camera::open(
            device, *width_px, *height_px, fourcc, model,
        )?)),
        #[cfg(not(feature = "v4l2"))]
        RealCameraConfig::V4l2 { device, .. } => Err(CameraError::Unavailable(format!(
            "{} is a V4L2 camera: build trepan with `--features v4l2`",
            device.display()
        ))
        .into()),
    }
}

/// The slave-mode cycle settings.
pub fn cycle_config(real: &RealConfig) -> CycleConfig {
    CycleConfig {
        cycle: Duration::from_secs_f64(real.cycle_ms * 1e-3),
        command_deadline: Duration::from_secs_f64(real.command_deadline_ms * 1e-3),
        max_buf_full: real.max_buf_full,
        client: ClientConfig {
            timeout: Duration::from_secs_f64(real.reply_timeout_ms * 1e-3),
            retries: real.retries,
            invoke_timeout: Duration::from_secs_f64(real.command_deadline_ms * 1e-3),
        },
    }
}

/// The COBOTTA and camera as core's [`Platform`], in real time: a tick waits for the next
/// control period on a fixed schedule from the start.
pub struct RealPlatform {
    arm: CobottaArm,
    camera: Box<dyn Camera>,
    frame: Isometry3<f64>,
    started: Instant,
    ticks: u64,
    interrupted: Arc<AtomicBool>,
}

impl RealPlatform {
    /// The platform over a running arm. `interrupted` (set by a Ctrl-C handler) halts it.
    pub fn new(
        arm: CobottaArm,
        camera: Box<dyn Camera>,
        frame: Isometry3<f64>,
        interrupted: Arc<AtomicBool>,
    ) -> Self {
        Self {
            arm,
            camera,
            frame,
            started: Instant::now(),
            ticks: 0,
            interrupted,
        }
    }

    /// The arm, to [`finish`](CobottaArm::finish) it: stop the cycle and shut down.
    pub fn into_arm(self) -> CobottaArm {
        self.arm
    }
}

impl Platform for RealPlatform {
    fn arm(&self) -> &dyn Arm {
        &self.arm
    }

    fn arm_mut(&mut self) -> &mut dyn Arm {
        &mut self.arm
    }

    fn time_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn drilling_frame(&self) -> Isometry3<f64> {
        self.frame
    }

    fn observe(&mut self) -> Result<Observation, PlatformError> {
        let frame = self
            .camera
            .capture()
            .map_err(|e| PlatformError::Other(format!("camera: {e}")))?;
        Ok(Observation {
            time_s: self.time_s(),
            true_completion: None,
            frame: Some(frame),
            drilling_frame: self.frame,
        })
    }

    fn tick(&mut self, period_s: f64) -> Result<(), PlatformError> {
        self.ticks += 1;
        let due = self.started + Duration::from_secs_f64(period_s * self.ticks as f64);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        match self.arm.fault() {
            Some(fault) => Err(PlatformError::Arm(ArmError::Link(fault.to_string()))),
            None => Ok(()),
        }
    }

    fn halted(&self) -> Option<String> {
        if self.interrupted.load(Ordering::SeqCst) {
            return Some("stopped by the operator (Ctrl-C)".into());
        }
        self.arm.fault().map(|f| format!("arm fault: {f}"))
    }
}
