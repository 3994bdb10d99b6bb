//! The real platform from a scenario's `[backend.real]`: the set-up built once
//! ([`RealSetup`]: the loop's parts, the safety envelope, the camera's model, the link's
//! settings) and [`RealPlatform`], which runs core's loop in real time.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use trepan_core::arm::{Arm, ArmError};
use trepan_core::camera::{Camera, CameraError, CameraModel};
use trepan_core::error::chain;
use trepan_core::force::ForceSource;
use trepan_core::kinematics::KinematicsError;
use trepan_core::scenario::Drilling;
use trepan_core::session::{LoopParts, LoopSetupError, Observation, Platform, PlatformError};

use crate::bcap::{Client, ClientConfig, Protocol};
use crate::camera::FolderCamera;
use crate::cobotta::{CobottaArm, CobottaLink, CycleConfig, DriverError, LinkConfig};
use crate::schedule::{PeriodStats, TickSchedule};
use crate::settings::{RealCameraConfig, RealConfig, TransportKind};
use trepan_core::envelope::Envelope;

/// Why the real platform could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// The loop's parts (planner, controller, the start of the path).
    #[error(transparent)]
    Loop(#[from] LoopSetupError),
    /// The arm's kinematics refused the joints read.
    #[error("kinematics")]
    Kinematics(#[from] KinematicsError),
    /// The camera.
    #[error("camera")]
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

/// Everything a real run needs from its scenario, built and checked once.
#[derive(Debug, Clone)]
pub struct RealSetup {
    real: RealConfig,
    parts: LoopParts,
    envelope: Envelope,
    camera_model: CameraModel,
}

impl RealSetup {
    /// The set-up of a scenario's drilling sections on the real arm of `real`: the loop's
    /// parts over the configured drilling frame, the box and depth limit around the circle,
    /// and the camera's model (from `[camera]`) in the arm's base frame.
    pub fn new(scenario: &Drilling, real: &RealConfig) -> Result<Self, SetupError> {
        let real = real.clone();
        let frame = real.drilling_frame();
        let parts = LoopParts::new(scenario, frame)?;
        let envelope = Envelope::new(
            parts.chain().clone(),
            frame,
            (scenario.planner.radius_mm + real.workspace_margin_mm) * 1e-3,
            real.clearance_mm * 1e-3,
            real.depth_limit_mm * 1e-3,
        );
        let mut camera_model = scenario.camera.model_in_drilling_frame().ok_or_else(|| {
            CameraError::Unavailable("the camera offset puts it in the drilling plane".into())
        })?;
        camera_model.pose = frame * camera_model.pose;
        Ok(Self {
            real,
            parts,
            envelope,
            camera_model,
        })
    }

    /// The scenario's `[backend.real]`.
    pub fn config(&self) -> &RealConfig {
        &self.real
    }

    /// The loop's parts (the planner fresh).
    pub fn parts(&self) -> &LoopParts {
        &self.parts
    }

    /// The drilling frame in the arm's base frame.
    pub fn drilling_frame(&self) -> Isometry3<f64> {
        self.parts.drilling_frame
    }

    /// The box and depth limit around the circle.
    pub fn envelope(&self) -> &Envelope {
        &self.envelope
    }

    /// Joints that put the burr at the start of the path with the drill along its axis (what
    /// the operator jogs the arm to; a fake controller starts there).
    pub fn start_pose(&self) -> Result<[f64; 6], SetupError> {
        let q = self.parts.start_pose()?;
        let mut out = [0.0; 6];
        out.copy_from_slice(&q);
        Ok(out)
    }

    /// How far the burr at joints `q` is from the start of the path, metres.
    pub fn distance_from_start(&self, q: &[f64]) -> Result<f64, SetupError> {
        Ok(self.parts.distance_from_start(q)?)
    }

    /// Refuses to start unless the burr at joints `q` is within the start tolerance.
    pub fn check_at_start(&self, q: &[f64]) -> Result<(), SetupError> {
        let d = self.distance_from_start(q)?;
        if d * 1e3 > self.real.start_tolerance_mm {
            let p = self.parts.start_goal().position_m * 1e3;
            return Err(SetupError::NotAtStart {
                distance_mm: d * 1e3,
                tolerance_mm: self.real.start_tolerance_mm,
                x: p.x,
                y: p.y,
                z: p.z,
            });
        }
        Ok(())
    }

    /// The controller's socket address.
    pub fn controller_addr(&self) -> SocketAddr {
        SocketAddr::new(self.real.address, self.real.port)
    }

    /// The controller as `udp:IP:PORT` or `tcp:IP:PORT`.
    pub fn controller_name(&self) -> String {
        format!("{}:{}", self.real.protocol.name(), self.controller_addr())
    }

    /// Opens the b-CAP session (no motion, no arm taken).
    pub fn connect(&self) -> Result<CobottaLink, DriverError> {
        let real = &self.real;
        let protocol = match real.protocol {
            TransportKind::Udp => Protocol::Udp,
            TransportKind::Tcp => Protocol::Tcp,
        };
        // Set-up calls may take seconds (motor power); short timeouts come with slave mode.
        let client = Client::connect(self.controller_addr(), protocol, ClientConfig::default())?;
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

    /// Biases the configured force/torque sensor and starts its stream, stamped by `clock`
    /// (`None` when the scenario has no `[backend.real.force_sensor]`).
    pub fn connect_force_sensor(
        &self,
        clock: trepan_core::session::PlatformClock,
    ) -> Option<Result<crate::netft::NetFtClient, crate::netft::NetFtError>> {
        let fs = self.real.force_sensor.as_ref()?;
        let config = crate::netft::NetFtConfig {
            addr: SocketAddr::new(fs.address, fs.port),
            counts_per_n: fs.counts_per_n,
            counts_per_n_m: fs.counts_per_n_m,
            stale_after: Duration::from_secs_f64(fs.stale_after_ms * 1e-3),
            max_lost: fs.max_lost,
        };
        Some(crate::netft::NetFtClient::connect(&config, clock))
    }

    /// The configured camera, with its model in the arm's base frame.
    pub fn open_camera(&self) -> Result<Box<dyn Camera + Send>, SetupError> {
        let model = self.camera_model;
        match &self.real.camera {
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
    pub fn cycle_config(&self) -> CycleConfig {
        let real = &self.real;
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
}

/// The COBOTTA (and, read on the loop's thread, the camera) as core's [`Platform`], in real
/// time: a tick waits for the next control period on a fixed schedule that restarts after an
/// overrun ([`TickSchedule`]).
pub struct RealPlatform {
    arm: CobottaArm,
    /// The camera when perception runs on the loop's thread; `None` when an
    /// [`AsyncEstimator`](trepan_core::session::AsyncEstimator) owns it.
    camera: Option<Box<dyn Camera>>,
    frame: Isometry3<f64>,
    /// The platform clock's zero.
    started: Instant,
    /// When the platform was built: the schedule's first period starts here.
    built: Instant,
    schedule: Option<TickSchedule>,
    /// The force/torque sensor's stream, if one is fitted.
    force: Option<Box<dyn ForceSource>>,
    interrupted: Arc<AtomicBool>,
}

impl RealPlatform {
    /// The platform over a running arm, its clock starting now. `camera` is read at each
    /// observation (perception on the loop's thread), or `None` where perception has its own
    /// thread. `interrupted` (set by a Ctrl-C handler) halts it.
    pub fn new(
        arm: CobottaArm,
        camera: Option<Box<dyn Camera>>,
        frame: Isometry3<f64>,
        interrupted: Arc<AtomicBool>,
    ) -> Self {
        Self::starting_at(Instant::now(), arm, camera, frame, interrupted)
    }

    /// [`new`](Self::new) with the platform clock's zero at `started` (shared with a
    /// perception worker through [`clock`](Self::clock_from)).
    pub fn starting_at(
        started: Instant,
        arm: CobottaArm,
        camera: Option<Box<dyn Camera>>,
        frame: Isometry3<f64>,
        interrupted: Arc<AtomicBool>,
    ) -> Self {
        Self {
            arm,
            camera,
            frame,
            started,
            built: Instant::now(),
            schedule: None,
            force: None,
            interrupted,
        }
    }

    /// Puts the force/torque sensor's samples (stamped by the same platform clock) into each
    /// observation; a failed stream is a platform error, which ends the run.
    pub fn with_force(mut self, source: Box<dyn ForceSource>) -> Self {
        self.force = Some(source);
        self
    }

    /// The platform clock of a platform started at `started`: seconds since then.
    pub fn clock_from(started: Instant) -> trepan_core::session::PlatformClock {
        Arc::new(move || started.elapsed().as_secs_f64())
    }

    /// The control periods the loop ran at so far (`None` before the first tick).
    pub fn period_stats(&self) -> Option<PeriodStats> {
        self.schedule.as_ref().map(TickSchedule::stats)
    }

    /// The arm, to [`finish`](CobottaArm::finish) it: stop the cycle and shut down.
    pub fn into_arm(self) -> CobottaArm {
        self.arm
    }
}

impl Platform for RealPlatform {
    fn arm(&mut self) -> &mut dyn Arm {
        &mut self.arm
    }

    fn time_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn observe(&mut self) -> Result<Observation, PlatformError> {
        let force = match self.force.as_mut() {
            Some(source) => source.take().map_err(PlatformError::Force)?,
            None => Vec::new(),
        };
        let frame = match self.camera.as_mut() {
            Some(camera) => {
                let mut frame = camera
                    .capture()
                    .map_err(|e| PlatformError::Camera(Box::new(e)))?;
                // Platform time, whatever the camera's own clock.
                frame.time_s = self.started.elapsed().as_secs_f64();
                Some(frame)
            }
            None => None,
        };
        Ok(Observation {
            time_s: self.time_s(),
            frame,
            drilling_frame: self.frame,
            force,
        })
    }

    fn tick(&mut self, period_s: f64) -> Result<(), PlatformError> {
        let built = self.built;
        let schedule = self
            .schedule
            .get_or_insert_with(|| TickSchedule::new(built, Duration::from_secs_f64(period_s)));
        let wait = schedule.wait_at(Instant::now());
        if !wait.is_zero() {
            std::thread::sleep(wait);
        }
        schedule.ticked(Instant::now());
        match self.arm.fault() {
            Some(fault) => Err(PlatformError::Arm(ArmError::Link(chain(&*fault)))),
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
