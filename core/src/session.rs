//! The closed loop of `../shared/DESIGN.md` §2: every control period the estimator reads the
//! platform, the planner turns the monotone completion into a tool target, the controller turns
//! the target into joint velocities, the arm takes them, and the platform lets one period pass.
//! Observers get a read-only record of each tick.

use nalgebra::{Isometry3, Vector3};

use crate::arm::{Arm, ArmError};
use crate::camera::Frame;
use crate::control::{ControlOutput, Controller, ToolGoal};
use crate::planner::{Planner, PlannerError};

/// What the platform shows the estimator at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Platform time, seconds.
    pub time_s: f64,
    /// The simulator's exact completion at the planner's point angles; `None` on real hardware.
    pub true_completion: Option<Vec<f64>>,
    /// The camera image, when the platform has a camera feeding the estimator (its camera
    /// model is in the arm's base frame).
    pub frame: Option<Frame>,
    /// The drilling frame in the arm's base frame (as [`Platform::drilling_frame`]).
    pub drilling_frame: Isometry3<f64>,
}

/// Why a platform could not go on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlatformError {
    /// The arm refused a command or lost its link.
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// Anything else the platform reports (physics blew up, camera gone, …).
    #[error("{0}")]
    Other(String),
}

/// Something that owns an arm, knows the time, and lets time pass.
///
/// # Implementation
/// - `tick(T)` advances the platform by one control period: the simulator steps its physics
///   and material removal; real hardware waits for the next cycle. The arm holds the last
///   command during the tick.
/// - `observe` must not change the platform's state (it may render or capture).
/// - `drilling_frame` is the pose of the drilling frame (origin at the circle centre, at the
///   planner's z = 0; z up) in the arm's base frame; it does not change during a trial.
/// - `halted` lets a simulator end a trial early once its outcome is decided (a ruptured
///   membrane); real hardware returns `None`.
pub trait Platform {
    /// The arm.
    fn arm(&self) -> &dyn Arm;
    /// The arm, to command it.
    fn arm_mut(&mut self) -> &mut dyn Arm;
    /// Platform time, seconds since the trial started.
    fn time_s(&self) -> f64;
    /// The drilling frame in the arm's base frame.
    fn drilling_frame(&self) -> Isometry3<f64>;
    /// What the estimator may look at now.
    fn observe(&mut self) -> Result<Observation, PlatformError>;
    /// Lets one control period pass.
    fn tick(&mut self, period_s: f64) -> Result<(), PlatformError>;
    /// Why the platform ended the trial, if it did.
    fn halted(&self) -> Option<String> {
        None
    }
}

/// Why an estimator produced no estimate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EstimatorError {
    /// The observation lacks what the estimator reads.
    #[error("the estimator needs {0}, which this platform does not provide")]
    Missing(&'static str),
    /// Anything else.
    #[error("{0}")]
    Other(String),
}

/// Turns an observation into a completion estimate c_i ∈ [0, 1], one per planner point.
///
/// # Implementation
/// Return exactly one value per point of the circle it was built for, each in [0, 1]; values
/// may go down between calls (the planner keeps the running maximum).
pub trait CompletionEstimator {
    /// The estimate for this observation.
    fn estimate(&mut self, observation: &Observation) -> Result<Vec<f64>, EstimatorError>;
}

/// The estimator that reads the simulator's exact completion.
#[derive(Debug, Clone, Copy, Default)]
pub struct OracleEstimator;

impl CompletionEstimator for OracleEstimator {
    fn estimate(&mut self, observation: &Observation) -> Result<Vec<f64>, EstimatorError> {
        observation
            .true_completion
            .clone()
            .ok_or(EstimatorError::Missing("the simulator's ground truth"))
    }
}

/// Wraps an estimator and measures how far what the planner would keep from it (the running
/// maximum per point) is from the simulator's truth, observation by observation.
pub struct Agreement<'a> {
    inner: &'a mut dyn CompletionEstimator,
    running: Vec<f64>,
    sum_abs: f64,
    values: usize,
    observations: usize,
}

impl<'a> Agreement<'a> {
    /// Measures `inner`.
    pub fn new(inner: &'a mut dyn CompletionEstimator) -> Self {
        Self {
            inner,
            running: Vec::new(),
            sum_abs: 0.0,
            values: 0,
            observations: 0,
        }
    }

    /// Mean |c_i − truth_i| over every point of every observation that had a truth, and the
    /// number of those observations; `None` before the first.
    pub fn mean_abs_error(&self) -> Option<(f64, usize)> {
        (self.values > 0).then(|| (self.sum_abs / self.values as f64, self.observations))
    }
}

impl CompletionEstimator for Agreement<'_> {
    fn estimate(&mut self, observation: &Observation) -> Result<Vec<f64>, EstimatorError> {
        let c = self.inner.estimate(observation)?;
        if self.running.len() != c.len() {
            self.running = vec![0.0; c.len()];
        }
        for (r, v) in self.running.iter_mut().zip(&c) {
            *r = r.max(*v);
        }
        if let Some(truth) = &observation.true_completion {
            for (r, t) in self.running.iter().zip(truth) {
                self.sum_abs += (r - t).abs();
                self.values += 1;
            }
            self.observations += 1;
        }
        Ok(c)
    }
}

/// A read-only record of one control tick.
#[derive(Debug)]
pub struct TickRecord<'a> {
    /// Tick number, from 0.
    pub tick: u64,
    /// Platform time at the start of the tick.
    pub time_s: f64,
    /// The monotone completion c_i.
    pub completion: &'a [f64],
    /// The points' z_i, drilling frame.
    pub depths: &'a [f64],
    /// The arm's joint positions at the start of the tick, radians.
    pub joint_positions: &'a [f64],
    /// The goal given to the controller, base frame.
    pub goal: &'a ToolGoal,
    /// The controller's output.
    pub control: &'a ControlOutput,
}

/// A sink for tick records. It never feeds anything back.
pub trait Observer {
    /// Called once per tick.
    fn on_tick(&mut self, record: &TickRecord<'_>);
}

/// How a session ended.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionEnd {
    /// The planner's stop rule held.
    StopRule,
    /// The time limit passed first.
    Timeout,
    /// The platform ended the trial (reason given).
    Halted(String),
    /// Something failed (message given).
    Error(String),
}

/// What a session did.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionReport {
    /// How it ended.
    pub end: SessionEnd,
    /// Platform time when it ended, seconds.
    pub drilling_time_s: f64,
    /// Control ticks run.
    pub ticks: u64,
    /// Largest distance of the burr from its goal, metres, over the ticks after the first lap.
    pub max_tracking_error_m: f64,
    /// Final monotone completion.
    pub completion: Vec<f64>,
}

/// Timing of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionTiming {
    /// Estimates per second (at most one per control tick).
    pub perception_hz: f64,
    /// Give up after this long, seconds.
    pub max_time_s: f64,
}

/// The closed loop over one platform.
pub struct DrillingSession<'a> {
    planner: Planner,
    controller: &'a Controller,
    estimator: &'a mut dyn CompletionEstimator,
    timing: SessionTiming,
    observers: Vec<&'a mut dyn Observer>,
    /// Largest position error after the first lap so far.
    max_tracking_m: f64,
}

impl<'a> DrillingSession<'a> {
    /// A session; the planner must be fresh (tick 0).
    pub fn new(
        planner: Planner,
        controller: &'a Controller,
        estimator: &'a mut dyn CompletionEstimator,
        timing: SessionTiming,
    ) -> Self {
        Self {
            planner,
            controller,
            estimator,
            timing,
            observers: Vec::new(),
            max_tracking_m: 0.0,
        }
    }

    /// Adds an observer.
    pub fn observe_with(mut self, observer: &'a mut dyn Observer) -> Self {
        self.observers.push(observer);
        self
    }

    /// The planner (its state after [`run`](Self::run)).
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// Runs until the stop rule, the time limit, a halt or an error.
    pub fn run(&mut self, platform: &mut dyn Platform) -> SessionReport {
        let end = loop {
            if let Some(end) = self.step(platform) {
                break end;
            }
        };
        self.finish(end, platform)
    }

    /// [`run`](Self::run), showing `watch` the platform after every tick (to draw what the
    /// tick records do not hold, such as a simulator's material). `watch` only reads.
    pub fn run_watching<P: Platform>(
        &mut self,
        platform: &mut P,
        mut watch: impl FnMut(&P),
    ) -> SessionReport {
        let end = loop {
            if let Some(end) = self.step(platform) {
                break end;
            }
            watch(platform);
        };
        self.finish(end, platform)
    }

    /// Stops the arm and reports.
    fn finish(&self, end: SessionEnd, platform: &mut dyn Platform) -> SessionReport {
        let stop = vec![0.0; platform.arm().dof()];
        let _ = platform.arm_mut().command(&stop);
        SessionReport {
            end,
            drilling_time_s: platform.time_s(),
            ticks: self.planner.ticks(),
            max_tracking_error_m: self.max_tracking_m,
            completion: self.planner.completion().to_vec(),
        }
    }

    /// One control tick: estimate (every k-th tick, k·T ≤ 1/perception_hz), plan, control,
    /// command, let the period pass. Returns how the session ends when it does, having then
    /// done nothing; [`run`](Self::run) loops this and stops the arm.
    pub fn step(&mut self, platform: &mut dyn Platform) -> Option<SessionEnd> {
        let tick = self.planner.ticks();
        if let Some(reason) = platform.halted() {
            return Some(SessionEnd::Halted(reason));
        }
        if self.planner.is_done() {
            return Some(SessionEnd::StopRule);
        }
        if platform.time_s() >= self.timing.max_time_s {
            return Some(SessionEnd::Timeout);
        }
        let period = self.planner.params().period_s;
        let every = ((1.0 / self.timing.perception_hz) / period + 1e-9)
            .floor()
            .max(1.0) as u64;
        if tick.is_multiple_of(every) {
            let estimate = platform
                .observe()
                .map_err(|e| e.to_string())
                .and_then(|o| self.estimator.estimate(&o).map_err(|e| e.to_string()))
                .and_then(|c| {
                    self.planner
                        .observe(&c)
                        .map_err(|e: PlannerError| e.to_string())
                });
            if let Err(e) = estimate {
                return Some(SessionEnd::Error(format!("estimation: {e}")));
            }
        }
        let target = self.planner.target();
        let goal = ToolGoal::from_target(&platform.drilling_frame(), &target);
        let q = platform.arm().joint_positions();
        let control = self.controller.step(&q, &goal, None);
        if target.lap >= 1 {
            self.max_tracking_m = self.max_tracking_m.max(control.position_error_m);
        }
        let time_s = platform.time_s();
        for observer in &mut self.observers {
            observer.on_tick(&TickRecord {
                tick,
                time_s,
                completion: self.planner.completion(),
                depths: self.planner.depths(),
                joint_positions: &q,
                goal: &goal,
                control: &control,
            });
        }
        let commanded = platform.arm_mut().command(&control.u);
        if let Some(fault) = control.fault {
            // u = 0 was sent; a controller fault ends the trial.
            let _ = platform.arm_mut().command(&vec![0.0; control.u.len()]);
            return Some(SessionEnd::Error(format!("controller: {fault}")));
        }
        if let Err(e) = commanded {
            return Some(SessionEnd::Error(format!("arm: {e}")));
        }
        if let Err(e) = platform.tick(period) {
            return Some(SessionEnd::Error(format!("platform: {e}")));
        }
        self.planner.tick();
        None
    }
}

/// Joint positions that put the burr at `position` with the drill along `axis`, found by
/// running `controller` on an ideal arm from `q0` (damped least squares under the joint
/// limits). Returns the joints and the remaining position error, metres.
pub fn reach(
    controller: &Controller,
    q0: &[f64],
    position: Vector3<f64>,
    axis: nalgebra::Unit<Vector3<f64>>,
    max_ticks: usize,
) -> (Vec<f64>, f64) {
    let goal = ToolGoal::at_rest(position, axis);
    let mut arm = crate::arm::IdealArm::new(q0, controller.velocity_bounds());
    let mut error = f64::INFINITY;
    for _ in 0..max_ticks {
        let out = controller.step(&arm.joint_positions(), &goal, None);
        error = out.position_error_m;
        if out.fault.is_some() || (error < 1e-9 && out.axis_error_rad < 1e-9) {
            break;
        }
        if arm.command(&out.u).is_err() {
            break;
        }
        arm.advance(controller.period_s());
    }
    (arm.joint_positions(), error)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::IdealArm;
    use crate::control::ControllerConfig;
    use crate::kinematics::{SerialChain, poses};
    use crate::planner::{PlannerParams, StopRule};
    use crate::spline::SplineKind;
    use nalgebra::{Translation3, UnitQuaternion};

    /// An ideal arm over a flat "shell" whose completion grows with how far below z = 0 the
    /// burr has been at each point: enough to exercise the loop without a simulator.
    struct FlatPlatform {
        arm: IdealArm,
        chain: SerialChain,
        frame: Isometry3<f64>,
        time: f64,
        deepest: Vec<f64>,
        thickness: f64,
    }

    impl Platform for FlatPlatform {
        fn arm(&self) -> &dyn Arm {
            &self.arm
        }
        fn arm_mut(&mut self) -> &mut dyn Arm {
            &mut self.arm
        }
        fn time_s(&self) -> f64 {
            self.time
        }
        fn drilling_frame(&self) -> Isometry3<f64> {
            self.frame
        }
        fn observe(&mut self) -> Result<Observation, PlatformError> {
            Ok(Observation {
                time_s: self.time,
                true_completion: Some(
                    self.deepest
                        .iter()
                        .map(|d| (d / self.thickness).clamp(0.0, 1.0))
                        .collect(),
                ),
                frame: None,
                drilling_frame: self.frame,
            })
        }
        fn tick(&mut self, period_s: f64) -> Result<(), PlatformError> {
            self.arm.advance(period_s);
            self.time += period_s;
            let tip = self.chain.forward(&self.arm.joint_positions()).unwrap();
            let local = self
                .frame
                .inverse_transform_point(&tip.translation.vector.into());
            let n = self.deepest.len();
            let angle = local.y.atan2(local.x).rem_euclid(std::f64::consts::TAU);
            let i = ((angle / std::f64::consts::TAU * n as f64).round() as usize) % n;
            self.deepest[i] = self.deepest[i].max(-local.z);
            Ok(())
        }
    }

    #[test]
    fn loop_drills_until_the_stop_rule() {
        let chain = SerialChain::cvr038();
        let period = 1.0 / 30.0;
        let controller =
            Controller::new(chain.clone(), ControllerConfig::default(), period).unwrap();
        let q_home = poses::radians(poses::HOME_DEG);
        let home_tip = chain.forward(&q_home).unwrap().translation.vector;
        let frame = Isometry3::from_parts(Translation3::from(home_tip), UnitQuaternion::identity());
        let params = PlannerParams {
            n_points: 30,
            radius_m: 8e-3,
            v0_m_per_s: 20e-6,
            period_s: period,
            tangential_speed_m_per_s: 4e-3,
            stop: StopRule::new(0.8, 0.85).unwrap(),
            interpolation: SplineKind::Constrained,
            tool_axis: -Vector3::z_axis(),
        };
        let planner = Planner::new(params, 0.0).unwrap();
        let start = frame * nalgebra::Point3::from(planner.target().position_m);
        let (q0, error) = reach(&controller, &q_home, start.coords, -Vector3::z_axis(), 600);
        assert!(error < 1e-6, "reach error {error}");
        let mut platform = FlatPlatform {
            arm: IdealArm::new(&q0, controller.velocity_bounds()),
            chain,
            frame,
            time: 0.0,
            deepest: vec![0.0; 30],
            thickness: 100e-6,
        };
        let mut oracle = OracleEstimator;
        let timing = SessionTiming {
            perception_hz: 10.0,
            max_time_s: 600.0,
        };
        let mut session = DrillingSession::new(planner, &controller, &mut oracle, timing);
        let report = session.run(&mut platform);
        assert_eq!(report.end, SessionEnd::StopRule, "{report:?}");
        let done = report.completion.iter().filter(|&&c| c >= 0.85).count();
        assert!(done >= 24);
        assert!(report.drilling_time_s > 5.0 && report.drilling_time_s < 600.0);
        assert!(
            report.max_tracking_error_m < 20e-6,
            "{}",
            report.max_tracking_error_m
        );
    }

    #[test]
    fn oracle_without_ground_truth_is_an_error() {
        let mut oracle = OracleEstimator;
        let err = oracle
            .estimate(&Observation {
                time_s: 0.0,
                true_completion: None,
                frame: None,
                drilling_frame: Isometry3::identity(),
            })
            .unwrap_err();
        assert!(err.to_string().contains("ground truth"));
    }
}
