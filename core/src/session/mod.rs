//! The closed loop (docs/design.md, "The loop"): every control period the estimator reads the
//! platform, the planner turns the monotone completion into a tool target, the controller turns
//! the target into joint velocities, the arm takes them, and the platform lets one period pass.
//! Observers get a read-only record of each tick. A method that reads force has its samples
//! turned into the planner's inputs by the force-sensing stage (`sensing`); the simulator's
//! truth is read beside each observation ([`Platform::truth`]), never inside it.
//!
//! The loop's parts come from the scenario once ([`LoopParts`]), the same for the simulator and
//! the real arm; the platform ([`Platform`]) and the estimator ([`CompletionEstimator`]) are
//! what differ.

mod asynchronous;
mod estimator;
mod platform;
mod sensing;
mod setup;

pub use asynchronous::{AsyncEstimator, PlatformClock};

pub use estimator::{
    Agreement, CompletionEstimator, Estimate, EstimatorError, ForceEstimate, ForceEstimator,
    Inspection, OracleEstimator,
};
pub use platform::{Observation, Platform, PlatformError};
pub use setup::{LoopParts, LoopSetupError};

use nalgebra::Vector3;

use std::collections::VecDeque;

use crate::arm::{Arm, ArmError, VelocityArm};
use crate::control::{ControlError, ControlOutput, Controller, ToolGoal};
use crate::force_window::LabelledWindow;
use crate::planner::{Planner, PlannerError, PlannerInput};
use sensing::{ForceSensing, PathRecord};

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

/// Why a session stopped on an error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SessionError {
    /// The platform could not be observed.
    #[error("estimation")]
    Observe(#[source] PlatformError),
    /// The estimator gave no estimate.
    #[error("estimation")]
    Estimate(#[source] EstimatorError),
    /// The planner refused the estimate (wrong length, out of range, NaN).
    #[error("estimation")]
    Plan(#[source] PlannerError),
    /// The controller found no command (it sent u = 0).
    #[error("controller")]
    Control(#[source] ControlError),
    /// The arm refused the command.
    #[error("arm")]
    Arm(#[source] ArmError),
    /// The platform could not let the period pass.
    #[error("platform")]
    Platform(#[source] PlatformError),
    /// The method reads a force sensor and the platform sends no samples.
    #[error("the method \"{0}\" reads a force sensor, and the platform sent no force samples")]
    NoForce(&'static str),
}

/// How a session ended.
#[derive(Debug)]
pub enum SessionEnd {
    /// The planner's stop rule held.
    StopRule,
    /// The time limit passed first.
    Timeout,
    /// The platform ended the trial (reason given).
    Halted(String),
    /// Something failed.
    Error(SessionError),
}

/// What a session did.
#[derive(Debug)]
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
    /// When the force showed a breakthrough, seconds (a method that reads force).
    pub breakthroughs_s: Vec<f64>,
    /// The force window of every pass over a point (a method that reads force), labelled
    /// with the true completion where the platform knows it.
    pub pass_windows: Vec<LabelledWindow>,
    /// Each point's true completion when the method held it (trepan, on a platform that
    /// knows the truth; `None` for a point never held): how far through a point was when the
    /// method believed it was.
    pub held_truth: Vec<Option<f64>>,
}

/// Timing of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionTiming {
    /// Estimates per second (at most one per control tick).
    pub perception_hz: f64,
    /// Each estimate reaches the planner this long after its observation, platform time
    /// (0: at once).
    pub latency_s: f64,
    /// Give up after this long, seconds.
    pub max_time_s: f64,
}

/// The closed loop over one platform.
pub struct DrillingSession<'a> {
    parts: LoopParts,
    estimator: &'a mut dyn CompletionEstimator,
    observers: Vec<&'a mut dyn Observer>,
    /// Control ticks per estimate.
    estimate_every: u64,
    /// Largest position error after the first lap so far.
    max_tracking_m: f64,
    /// The force-sensing stage, for a method that reads force.
    sensing: Option<ForceSensing<'a>>,
    /// Estimates read but not yet due at the planner (a latency), oldest first.
    pending: VecDeque<PendingEstimate>,
    /// Each point's true completion when it was first seen held.
    held_truth: Vec<Option<f64>>,
}

/// An estimate on its way to the planner.
#[derive(Debug, Clone)]
struct PendingEstimate {
    due_s: f64,
    estimate: Estimate,
}

impl<'a> DrillingSession<'a> {
    /// A session over `parts` (their planner fresh, at tick 0).
    pub fn new(parts: LoopParts, estimator: &'a mut dyn CompletionEstimator) -> Self {
        let period = parts.planner.params().period_s;
        let circle = *parts.planner.circle();
        let estimate_every = ((1.0 / parts.timing.perception_hz) / period + 1e-9)
            .floor()
            .max(1.0) as u64;
        let sensing = parts
            .planner
            .params()
            .method
            .needs_force()
            .then(|| ForceSensing::new(parts.contact, circle));
        Self {
            parts,
            estimator,
            observers: Vec::new(),
            estimate_every,
            max_tracking_m: 0.0,
            sensing,
            pending: VecDeque::new(),
            held_truth: vec![None; circle.len()],
        }
    }

    /// Reads each pass's force window with `estimator` and gives the planner its completion
    /// ([`PlannerInput::ForceReading`]); a method that reads no force ignores it.
    pub fn with_force_estimator(mut self, estimator: &'a mut dyn ForceEstimator) -> Self {
        if let Some(sensing) = self.sensing.as_mut() {
            sensing.set_estimator(estimator);
        }
        self
    }

    /// Adds an observer.
    pub fn observe_with(mut self, observer: &'a mut dyn Observer) -> Self {
        self.observers.push(observer);
        self
    }

    /// The planner (its state after [`run`](Self::run)).
    pub fn planner(&self) -> &Planner {
        &self.parts.planner
    }

    /// Runs until the stop rule, the time limit, a halt or an error.
    pub fn run(&mut self, platform: &mut dyn Platform) -> SessionReport {
        self.run_watching(platform, |_| {})
    }

    /// [`run`](Self::run), showing `watch` the platform after every tick (to draw what the
    /// tick records do not hold, such as a simulator's material). `watch` only reads.
    pub fn run_watching<P: Platform + ?Sized>(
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
    fn finish<P: Platform + ?Sized>(&self, end: SessionEnd, platform: &mut P) -> SessionReport {
        let arm = platform.arm();
        let stop = vec![0.0; arm.dof()];
        let _ = arm.command(&stop);
        let planner = &self.parts.planner;
        SessionReport {
            end,
            drilling_time_s: platform.time_s(),
            ticks: planner.ticks(),
            max_tracking_error_m: self.max_tracking_m,
            completion: planner.completion().to_vec(),
            breakthroughs_s: self
                .sensing
                .as_ref()
                .map_or_else(Vec::new, |s| s.breakthroughs_s().to_vec()),
            pass_windows: self
                .sensing
                .as_ref()
                .map_or_else(Vec::new, |s| s.pass_windows().to_vec()),
            held_truth: self.held_truth.clone(),
        }
    }

    /// Estimates c_i from an observation and gives it to the planner.
    fn estimate<P: Platform + ?Sized>(&mut self, platform: &mut P) -> Result<(), SessionError> {
        let observation = platform.observe().map_err(SessionError::Observe)?;
        // The evaluation probe, beside the observation: it labels and reports, and only the
        // estimators that evaluate look at it.
        let truth = platform.truth();
        if let Some(sensing) = self.sensing.as_mut() {
            sensing.take(&observation, truth.as_deref(), &mut self.parts.planner)?;
        }
        if let Some(truth) = &truth {
            self.estimator.see_truth(truth);
        }
        let estimate = self
            .estimator
            .estimate(&observation)
            .map_err(SessionError::Estimate)?;
        let latency = self.parts.timing.latency_s;
        if latency <= 0.0 {
            self.parts
                .planner
                .take(PlannerInput::Estimate(&estimate))
                .map_err(SessionError::Plan)?;
        } else {
            self.pending.push_back(PendingEstimate {
                due_s: observation.time_s + latency,
                estimate,
            });
        }
        self.note_holds(truth.as_deref());
        Ok(())
    }

    /// Keeps the truth of the points held since the last observation (a point held by a
    /// delayed estimate or a breakthrough is noted at the next observation, ≤ one perception
    /// period later).
    fn note_holds(&mut self, truth: Option<&[f64]>) {
        let (Some(truth), Some(state)) = (truth, self.parts.planner.method_state()) else {
            return;
        };
        for (i, kept) in self.held_truth.iter_mut().enumerate() {
            if kept.is_none() && state.is_held(i) {
                *kept = truth.get(i).copied();
            }
        }
    }

    /// Gives the planner the estimates whose latency has passed by `now_s`.
    fn deliver_due(&mut self, now_s: f64) -> Result<(), SessionError> {
        while self
            .pending
            .front()
            .is_some_and(|p| p.due_s <= now_s + 1e-9)
        {
            let p = self.pending.pop_front().expect("checked");
            self.parts
                .planner
                .take(PlannerInput::Estimate(&p.estimate))
                .map_err(SessionError::Plan)?;
        }
        Ok(())
    }

    /// One control tick: estimate (every k-th tick, k·T ≤ 1/perception_hz), plan, control,
    /// command, let the period pass. Returns how the session ends when it does, having then
    /// done nothing; [`run`](Self::run) loops this and stops the arm.
    pub fn step<P: Platform + ?Sized>(&mut self, platform: &mut P) -> Option<SessionEnd> {
        let tick = self.parts.planner.ticks();
        if let Some(reason) = platform.halted() {
            return Some(SessionEnd::Halted(reason));
        }
        if self.parts.planner.is_done() {
            return Some(SessionEnd::StopRule);
        }
        if platform.time_s() >= self.parts.timing.max_time_s {
            return Some(SessionEnd::Timeout);
        }
        if tick.is_multiple_of(self.estimate_every)
            && let Err(e) = self.estimate(platform)
        {
            return Some(SessionEnd::Error(e));
        }
        if let Err(e) = self.deliver_due(platform.time_s()) {
            return Some(SessionEnd::Error(e));
        }
        let planner = &self.parts.planner;
        let target = planner.target();
        let q = platform.arm().joint_positions();
        let goal = ToolGoal::from_target(&self.parts.drilling_frame, &target);
        let control = self.parts.controller.step(&q, &goal, None);
        // The tool's orientation the controller found (a fault ends the tick below).
        if let Some(sensing) = self.sensing.as_mut()
            && let Some(tool) = control.tool_rotation
        {
            sensing.record(PathRecord {
                time_s: platform.time_s(),
                angle_rad: target.angle_rad,
                z_m: target.position_m.z,
                lap: target.lap,
                tool,
            });
        }
        if target.lap >= 1 {
            self.max_tracking_m = self.max_tracking_m.max(control.position_error_m);
        }
        let time_s = platform.time_s();
        for observer in &mut self.observers {
            observer.on_tick(&TickRecord {
                tick,
                time_s,
                completion: planner.completion(),
                depths: planner.depths(),
                joint_positions: &q,
                goal: &goal,
                control: &control,
            });
        }
        let arm = platform.arm();
        let commanded = arm.command(&control.u);
        if let Some(fault) = control.fault {
            // u = 0 was sent; a controller fault ends the trial.
            let _ = arm.command(&vec![0.0; control.u.len()]);
            return Some(SessionEnd::Error(SessionError::Control(fault)));
        }
        if let Err(e) = commanded {
            return Some(SessionEnd::Error(SessionError::Arm(e)));
        }
        if let Err(e) = platform.tick(self.parts.planner.params().period_s) {
            return Some(SessionEnd::Error(SessionError::Platform(e)));
        }
        self.parts.planner.tick();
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
    let mut arm = VelocityArm::new(q0, controller.velocity_bounds());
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
    use crate::control::ControllerConfig;
    use crate::kinematics::{SerialChain, poses};
    use crate::planner::PlannerParams;
    use crate::spline::SplineKind;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    /// An ideal arm over a flat "shell" whose completion grows with how far below z = 0 the
    /// burr has been at each point: enough to exercise the loop without a simulator.
    struct FlatPlatform {
        arm: VelocityArm,
        chain: SerialChain,
        frame: Isometry3<f64>,
        time: f64,
        deepest: Vec<f64>,
        thickness: f64,
    }

    impl Platform for FlatPlatform {
        fn arm(&mut self) -> &mut dyn Arm {
            &mut self.arm
        }
        fn time_s(&self) -> f64 {
            self.time
        }
        fn observe(&mut self) -> Result<Observation, PlatformError> {
            Ok(Observation {
                time_s: self.time,
                frame: None,
                drilling_frame: self.frame,
                force: Vec::new(),
            })
        }
        fn truth(&self) -> Option<Vec<f64>> {
            Some(
                self.deepest
                    .iter()
                    .map(|d| (d / self.thickness).clamp(0.0, 1.0))
                    .collect(),
            )
        }
        fn tick(&mut self, period_s: f64) -> Result<(), PlatformError> {
            self.arm.advance(period_s);
            self.time += period_s;
            let local = self
                .chain
                .tip_in_frame(&self.arm.joint_positions(), &self.frame)
                .unwrap();
            let n = self.deepest.len();
            let angle = local.y.atan2(local.x).rem_euclid(std::f64::consts::TAU);
            let i = ((angle / std::f64::consts::TAU * n as f64).round() as usize) % n;
            self.deepest[i] = self.deepest[i].max(-local.z);
            Ok(())
        }
    }

    /// The loop's parts over a frame at the burr's home position, and a flat platform whose
    /// arm starts at the start of the path.
    fn flat(perception_hz: f64) -> (LoopParts, FlatPlatform) {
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
            interpolation: SplineKind::Constrained,
            tool_axis: -Vector3::z_axis(),
            method: crate::method::MethodRules::paper(),
        };
        let parts = LoopParts {
            planner: Planner::new(params, 0.0).unwrap(),
            controller,
            timing: SessionTiming {
                perception_hz,
                latency_s: 0.0,
                max_time_s: 600.0,
            },
            drilling_frame: frame,
            contact: crate::contact::ContactParams::default(),
        };
        let q0 = parts.start_pose().unwrap();
        let platform = FlatPlatform {
            arm: VelocityArm::new(&q0, parts.controller.velocity_bounds()),
            chain,
            frame,
            time: 0.0,
            deepest: vec![0.0; 30],
            thickness: 100e-6,
        };
        (parts, platform)
    }

    #[test]
    fn loop_drills_until_the_stop_rule() {
        let (parts, mut platform) = flat(10.0);
        let mut oracle = OracleEstimator::new();
        let mut session = DrillingSession::new(parts, &mut oracle);
        let report = session.run(&mut platform);
        assert!(matches!(report.end, SessionEnd::StopRule), "{report:?}");
        let done = report.completion.iter().filter(|&&c| c >= 0.85).count();
        assert!(done >= 24);
        assert!(report.drilling_time_s > 5.0 && report.drilling_time_s < 600.0);
        assert!(
            report.max_tracking_error_m < 20e-6,
            "{}",
            report.max_tracking_error_m
        );
        // 30 Hz control, 10 Hz estimates: every third tick.
        assert_eq!(session.estimate_every, 3);
    }

    #[test]
    fn a_latency_keeps_each_estimate_from_the_planner_for_that_long() {
        // The oracle's reading of tick k reaches the planner at the first tick at or after
        // k·T + latency: the delayed planner's completion at time t is the prompt one's at
        // the estimate's time, never anything newer.
        let run = |latency_s: f64| {
            let (mut parts, mut platform) = flat(10.0);
            parts.timing.latency_s = latency_s;
            let mut oracle = OracleEstimator::new();
            let mut session = DrillingSession::new(parts, &mut oracle);
            let mut seen = Vec::new();
            for _ in 0..900 {
                if session.step(&mut platform).is_some() {
                    break;
                }
                seen.push((platform.time, session.planner().completion()[0]));
            }
            seen
        };
        let prompt = run(0.0);
        let late = run(1.0);
        // Nothing reaches the delayed planner in its first second.
        assert!(
            late.iter()
                .take_while(|(t, _)| *t < 0.99)
                .all(|(_, c)| *c == 0.0)
        );
        assert!(prompt.last().unwrap().1 > 0.2, "the prompt run drilled");
        let mean = |v: &[(f64, f64)]| v.iter().map(|x| x.1).sum::<f64>() / v.len() as f64;
        assert!(mean(&late) < mean(&prompt), "a late planner knows less");
        // The trial is not the same trial once the planner hears later: it drills on longer
        // before it sees a point done (deeper at the same time).
        assert_ne!(prompt, late);
    }

    /// Says one estimate of the wrong length.
    struct TooShort;

    impl CompletionEstimator for TooShort {
        fn estimate(&mut self, _: &Observation) -> Result<Estimate, EstimatorError> {
            Ok(Estimate::new(vec![0.5; 3]))
        }
    }

    #[test]
    fn a_refused_estimate_ends_the_session_with_the_planners_error() {
        let (parts, mut platform) = flat(10.0);
        let mut estimator = TooShort;
        let report = DrillingSession::new(parts, &mut estimator).run(&mut platform);
        match &report.end {
            SessionEnd::Error(SessionError::Plan(PlannerError::CompletionLength {
                expected,
                got,
            })) => {
                assert_eq!((*expected, *got), (30, 3))
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(report.ticks, 0);
        // The arm was told to stop.
        assert!(platform.arm.velocity().iter().all(|&u| u == 0.0));
    }

    #[test]
    fn a_missing_truth_ends_the_session_with_the_estimators_error() {
        struct Blind(FlatPlatform);
        impl Platform for Blind {
            fn arm(&mut self) -> &mut dyn Arm {
                self.0.arm()
            }
            fn time_s(&self) -> f64 {
                self.0.time_s()
            }
            fn observe(&mut self) -> Result<Observation, PlatformError> {
                self.0.observe()
            }
            fn tick(&mut self, period_s: f64) -> Result<(), PlatformError> {
                self.0.tick(period_s)
            }
        }
        let (parts, platform) = flat(10.0);
        let mut oracle = OracleEstimator::new();
        let report = DrillingSession::new(parts, &mut oracle).run(&mut Blind(platform));
        assert!(
            matches!(
                report.end,
                SessionEnd::Error(SessionError::Estimate(EstimatorError::Missing(_)))
            ),
            "{report:?}"
        );
    }
}
