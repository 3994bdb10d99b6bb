//! The COBOTTA over b-CAP in slave mode (docs/hardware.md, "The protocol as trepan speaks
//! it"): [`CobottaLink`] makes SmartArmStack's call sequence, and [`CobottaArm`] runs the
//! slave-mode cycle on its own thread, integrating joint velocity commands into `slvMove`
//! targets under the safety envelope and a command watchdog.

use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use trepan_core::arm::{Arm, ArmError, check_command};
use trepan_core::error::chain;

use crate::bcap::{Array, BcapError, Client, ClientConfig, Hresult, Variant};
use trepan_core::envelope::{Envelope, SafetyViolation};

/// The provider string of an RC8 controller.
pub const PROVIDER: &str = "caoProv.DENSO.VRC";
/// Slave mode: joint targets (pose type J), asynchronous `slvMove` (SmartArmStack's 0x102).
pub const SLAVE_JOINT_ASYNC: i32 = 0x102;
/// Joints of the COBOTTA.
pub const DOF: usize = 6;
/// The calls [`CobottaLink::shutdown`] makes, in order, from slave mode with the motor on
/// (as a controller logs them: Robot_Execute commands by name).
pub const SHUTDOWN_CALLS: [&str; 7] = [
    "slvChangeMode",
    "ExtSpeed",
    "Motor",
    "GiveArm",
    "Robot_Release",
    "Controller_Disconnect",
    "ServiceStop",
];

/// Why the driver stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    /// A b-CAP call failed.
    #[error(transparent)]
    Bcap(#[from] BcapError),
    /// A target would have left the safety envelope; it was not sent.
    #[error("safety")]
    Safety(#[from] SafetyViolation),
    /// The controller kept refusing targets with a full buffer.
    #[error("the controller answered E_BUF_FULL {streak} cycles in a row")]
    BufferFull {
        /// Consecutive refusals.
        streak: u32,
    },
    /// A reply without the joint positions it should carry.
    #[error("{call}: expected at least 6 joint angles, got {got}")]
    BadJoints {
        /// The call.
        call: &'static str,
        /// What came.
        got: String,
    },
    /// The control thread could not be started or died.
    #[error("control thread: {0}")]
    Thread(String),
}

/// What each shutdown step did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ShutdownReport {
    /// `(step, Ok or the error)` in the order tried.
    pub steps: Vec<(String, Result<(), String>)>,
}

impl ShutdownReport {
    /// Whether every step succeeded.
    pub fn complete(&self) -> bool {
        self.steps.iter().all(|(_, r)| r.is_ok())
    }
}

/// Timing of the session calls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// The controller's watchdog (`ServiceStart` `WDT=`), ms, ≥ 80.
    pub controller_watchdog_ms: u64,
    /// `InvokeTimeout=`, ms.
    pub invoke_timeout_ms: u64,
    /// `ExtSpeed` speed, percent (accel and decel the same).
    pub ext_speed_percent: f32,
    /// Wait after each power-up step (SmartArmStack waits 6 s) and half that after each
    /// shutdown step.
    pub settle: Duration,
}

/// A b-CAP session with a COBOTTA: service, controller and robot handles, and what has been
/// switched on, so that [`shutdown`](Self::shutdown) undoes exactly that.
pub struct CobottaLink {
    client: Client,
    settle: Duration,
    controller: Option<i32>,
    robot: Option<i32>,
    arm_taken: bool,
    motor_on: bool,
    slave: bool,
}

fn joints_of(reply: Option<Variant>, call: &'static str) -> Result<[f64; DOF], DriverError> {
    let values = reply.as_ref().and_then(Variant::as_f64s);
    match values {
        Some(v) if v.len() >= DOF && v[..DOF].iter().all(|x| x.is_finite()) => {
            let mut q = [0.0; DOF];
            for (q, deg) in q.iter_mut().zip(&v) {
                *q = deg.to_radians();
            }
            Ok(q)
        }
        _ => Err(DriverError::BadJoints {
            call,
            got: format!("{reply:?}"),
        }),
    }
}

impl CobottaLink {
    /// `ServiceStart` with the watchdog, `Controller_Connect` to the RC8 provider and
    /// `Controller_GetRobot`. Sends no motion and takes no arm. On failure whatever was opened
    /// is closed again.
    pub fn open(client: Client, config: &LinkConfig) -> Result<Self, DriverError> {
        let mut link = Self {
            client,
            settle: config.settle,
            controller: None,
            robot: None,
            arm_taken: false,
            motor_on: false,
            slave: false,
        };
        let opened = (|| -> Result<(), DriverError> {
            link.client.service_start(&format!(
                ",WDT={},InvokeTimeout={}",
                config.controller_watchdog_ms, config.invoke_timeout_ms
            ))?;
            let controller = link
                .client
                .controller_connect("", PROVIDER, "localhost", "")?;
            link.controller = Some(controller);
            link.robot = Some(link.client.controller_get_robot(controller, "", "")?);
            Ok(())
        })();
        match opened {
            Ok(()) => Ok(link),
            Err(e) => {
                link.shutdown();
                Err(e)
            }
        }
    }

    fn robot(&self) -> i32 {
        self.robot.expect("open() returns only with a robot handle")
    }

    /// The measured joints (`CurJnt`), radians.
    pub fn joints(&mut self) -> Result<[f64; DOF], DriverError> {
        let reply = self
            .client
            .robot_execute(self.robot(), "CurJnt", Variant::Empty)?;
        joints_of(reply, "CurJnt")
    }

    /// Takes the arm, powers the motors, sets `ExtSpeed` and enters joint slave mode, each
    /// step followed by the settle time. After this the controller expects a `slvMove`
    /// every cycle.
    pub fn engage(&mut self, ext_speed_percent: f32) -> Result<(), DriverError> {
        let robot = self.robot();
        self.client
            .robot_execute(robot, "TakeArm", Variant::Empty)?;
        self.arm_taken = true;
        self.client
            .robot_execute(robot, "Motor", Variant::Array(Array::I4(vec![1, 0])))?;
        self.motor_on = true;
        thread::sleep(self.settle);
        let s = ext_speed_percent;
        self.client
            .robot_execute(robot, "ExtSpeed", Variant::Array(Array::R4(vec![s, s, s])))?;
        thread::sleep(self.settle);
        self.client
            .robot_execute(robot, "slvChangeMode", Variant::I4(SLAVE_JOINT_ASYNC))?;
        self.slave = true;
        thread::sleep(self.settle);
        Ok(())
    }

    /// One slave-mode target (radians; sent in degrees with two option words); returns the
    /// joints the reply carries, if any.
    pub fn slv_move(&mut self, q: &[f64; DOF]) -> Result<Option<[f64; DOF]>, DriverError> {
        let mut deg: Vec<f64> = q.iter().map(|x| x.to_degrees()).collect();
        deg.extend([0.0, 0.0]);
        let reply =
            self.client
                .robot_execute(self.robot(), "slvMove", Variant::Array(Array::R8(deg)))?;
        match reply {
            None | Some(Variant::Empty) => Ok(None),
            some => joints_of(some, "slvMove").map(Some),
        }
    }

    /// Leaves slave mode, slows and powers down, gives the arm back, releases the handles and
    /// stops the service: every step that applies is attempted, whatever failed before.
    pub fn shutdown(&mut self) -> ShutdownReport {
        // A dead or garbled link must not hold the shutdown for the long set-up timeouts.
        let quick = ClientConfig {
            timeout: Duration::from_millis(300),
            retries: 2,
            invoke_timeout: Duration::from_secs(10),
        };
        self.client.set_config(quick);
        let mut report = ShutdownReport::default();
        let pause = self.settle / 2;
        let mut step = |name: &str, result: Result<Option<Variant>, BcapError>| {
            report
                .steps
                .push((name.to_owned(), result.map(drop).map_err(|e| chain(&e))));
        };
        if let Some(robot) = self.robot {
            if self.slave {
                step(
                    "slvChangeMode 0",
                    self.client
                        .robot_execute(robot, "slvChangeMode", Variant::I4(0)),
                );
                self.slave = false;
                thread::sleep(pause);
            }
            if self.motor_on {
                step(
                    "ExtSpeed 1",
                    self.client.robot_execute(
                        robot,
                        "ExtSpeed",
                        Variant::Array(Array::R4(vec![1.0, 1.0, 1.0])),
                    ),
                );
                thread::sleep(pause);
                step(
                    "Motor off",
                    self.client.robot_execute(
                        robot,
                        "Motor",
                        Variant::Array(Array::I4(vec![0, 1])),
                    ),
                );
                self.motor_on = false;
                thread::sleep(pause);
            }
            if self.arm_taken {
                step(
                    "GiveArm",
                    self.client.robot_execute(robot, "GiveArm", Variant::Empty),
                );
                self.arm_taken = false;
            }
            step(
                "Robot_Release",
                self.client.robot_release(robot).map(|()| None),
            );
            self.robot = None;
        }
        if let Some(controller) = self.controller.take() {
            step(
                "Controller_Disconnect",
                self.client.controller_disconnect(controller).map(|()| None),
            );
        }
        step("ServiceStop", self.client.service_stop().map(|()| None));
        report
    }

    /// Sets the client's timeouts.
    pub fn set_client_config(&mut self, config: ClientConfig) {
        self.client.set_config(config);
    }
}

/// The slave-mode cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleConfig {
    /// Time between `slvMove` targets, 4–8 ms (the COBOTTA's servo period is 8 ms).
    pub cycle: Duration,
    /// A command older than this is dropped and the arm holds (u = 0).
    pub command_deadline: Duration,
    /// Consecutive `E_BUF_FULL` replies tolerated before the driver stops.
    pub max_buf_full: u32,
    /// Reply timeout and retries for `slvMove`.
    pub client: ClientConfig,
}

/// Counters of the control thread.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleStats {
    /// Cycles run.
    pub cycles: u64,
    /// `slvMove` targets the controller took.
    pub slv_moves: u64,
    /// Times the watchdog found the command stale and held the arm.
    pub watchdog_holds: u64,
    /// `E_BUF_FULL` replies.
    pub buf_full: u64,
    /// Cycles that started more than one cycle late.
    pub overruns: u64,
    /// Whether the cycle thread got real-time scheduling ([`crate::realtime`]).
    pub realtime: bool,
}

struct ArmState {
    u: [f64; DOF],
    commanded_at: Instant,
    measured: [f64; DOF],
    stop: bool,
    fault: Option<Arc<DriverError>>,
    stats: CycleStats,
    shutdown: Option<ShutdownReport>,
}

/// The COBOTTA as core's velocity-controlled [`Arm`]; the slave-mode cycle runs on its own
/// thread from [`start`](Self::start) until [`finish`](Self::finish) or a fault.
///
/// After a fault (a failed call, a target outside the envelope, a full buffer for too long)
/// no further `slvMove` is sent, the shutdown sequence runs, and every later command is
/// refused with the fault's message.
pub struct CobottaArm {
    state: Arc<Mutex<ArmState>>,
    thread: Option<JoinHandle<()>>,
    velocity_limits: Vec<f64>,
}

fn lock(state: &Mutex<ArmState>) -> MutexGuard<'_, ArmState> {
    state.lock().unwrap_or_else(|p| p.into_inner())
}

impl CobottaArm {
    /// Starts the cycle on an engaged link (see [`CobottaLink::engage`]), holding the measured
    /// joints as the first target.
    pub fn start(
        mut link: CobottaLink,
        envelope: Envelope,
        velocity_limits: &[f64],
        config: CycleConfig,
    ) -> Result<Self, (DriverError, ShutdownReport)> {
        let q0 = match link.joints().and_then(|q| {
            envelope.check_position(&q)?;
            Ok(q)
        }) {
            Ok(q) => q,
            Err(e) => {
                let report = link.shutdown();
                return Err((e, report));
            }
        };
        link.set_client_config(config.client);
        let state = Arc::new(Mutex::new(ArmState {
            u: [0.0; DOF],
            commanded_at: Instant::now(),
            measured: q0,
            stop: false,
            fault: None,
            stats: CycleStats::default(),
            shutdown: None,
        }));
        let shared = state.clone();
        let thread = thread::Builder::new()
            .name("cobotta-slave".into())
            .spawn(move || {
                let realtime =
                    crate::realtime::raise_current_thread(crate::realtime::CYCLE_PRIORITY).is_ok();
                lock(&shared).stats.realtime = realtime;
                run_cycle(link, envelope, config, q0, &shared)
            })
            .map_err(|e| {
                (
                    DriverError::Thread(e.to_string()),
                    ShutdownReport::default(),
                )
            })?;
        Ok(Self {
            state,
            thread: Some(thread),
            velocity_limits: velocity_limits.to_vec(),
        })
    }

    /// The fault that stopped the cycle, if one did.
    pub fn fault(&self) -> Option<Arc<DriverError>> {
        lock(&self.state).fault.clone()
    }

    /// The counters so far.
    pub fn stats(&self) -> CycleStats {
        lock(&self.state).stats
    }

    /// Whether the shutdown sequence has run (after a fault it runs at once).
    pub fn shut_down(&self) -> Option<ShutdownReport> {
        lock(&self.state).shutdown.clone()
    }

    /// Stops the cycle (holding first), runs the shutdown sequence if a fault has not already,
    /// and reports.
    pub fn finish(mut self) -> (ShutdownReport, CycleStats, Option<Arc<DriverError>>) {
        self.stop_thread();
        let s = lock(&self.state);
        (
            s.shutdown.clone().unwrap_or_default(),
            s.stats,
            s.fault.clone(),
        )
    }

    fn stop_thread(&mut self) {
        lock(&self.state).stop = true;
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            let mut s = lock(&self.state);
            s.fault
                .get_or_insert_with(|| Arc::new(DriverError::Thread("panicked".into())));
        }
    }
}

impl Drop for CobottaArm {
    fn drop(&mut self) {
        self.stop_thread();
    }
}

impl Arm for CobottaArm {
    fn dof(&self) -> usize {
        DOF
    }

    fn joint_positions(&self) -> Vec<f64> {
        lock(&self.state).measured.to_vec()
    }

    fn command(&mut self, u: &[f64]) -> Result<(), ArmError> {
        let checked = check_command(u, &self.velocity_limits);
        let mut s = lock(&self.state);
        if let Some(fault) = s.fault.as_deref().map(|f| chain(f)) {
            s.u = [0.0; DOF];
            return Err(ArmError::Link(fault));
        }
        match checked {
            Ok(()) => s.u.copy_from_slice(u),
            Err(_) => s.u = [0.0; DOF],
        }
        s.commanded_at = Instant::now();
        checked
    }
}

/// The control thread: one target per cycle until told to stop or a fault, then shutdown.
fn run_cycle(
    mut link: CobottaLink,
    envelope: Envelope,
    config: CycleConfig,
    q0: [f64; DOF],
    state: &Mutex<ArmState>,
) {
    let dt = config.cycle.as_secs_f64();
    let mut target = q0;
    let mut next = Instant::now();
    let mut buf_full_streak = 0;
    let fault = loop {
        next += config.cycle;
        let now = Instant::now();
        if next > now {
            thread::sleep(next - now);
        } else {
            // Late (a slow reply): start the schedule again from now rather than bunching.
            if now - next > config.cycle {
                lock(state).stats.overruns += 1;
            }
            next = now;
        }
        let u = {
            let mut s = lock(state);
            if s.stop {
                break None;
            }
            s.stats.cycles += 1;
            if s.commanded_at.elapsed() > config.command_deadline && s.u.iter().any(|&x| x != 0.0) {
                s.u = [0.0; DOF];
                s.stats.watchdog_holds += 1;
            }
            s.u
        };
        let mut candidate = target;
        for (q, v) in candidate.iter_mut().zip(&u) {
            *q += v * dt;
        }
        if let Err(v) = envelope.check_step(&target, &candidate, dt) {
            break Some(DriverError::Safety(v));
        }
        match link.slv_move(&candidate) {
            Ok(measured) => {
                buf_full_streak = 0;
                target = candidate;
                let mut s = lock(state);
                s.measured = measured.unwrap_or(candidate);
                s.stats.slv_moves += 1;
            }
            Err(DriverError::Bcap(e)) if e.hresult() == Some(Hresult::E_BUF_FULL) => {
                // Non-fatal for DENSO's driver: the target was not taken; send it again.
                buf_full_streak += 1;
                lock(state).stats.buf_full += 1;
                if buf_full_streak > config.max_buf_full {
                    break Some(DriverError::BufferFull {
                        streak: buf_full_streak,
                    });
                }
            }
            Err(e) => break Some(e),
        }
    };
    if let Some(e) = fault {
        let mut s = lock(state);
        s.u = [0.0; DOF];
        s.fault = Some(Arc::new(e));
    }
    let report = link.shutdown();
    lock(state).shutdown = Some(report);
}
