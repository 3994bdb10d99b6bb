//! The drilling trajectory planner (paper §III-A; docs/design.md).
//!
//! All quantities are SI and expressed in the drilling frame F_R1: origin at the circle centre,
//! z up. The planner keeps n points on a circle of radius R, lowers each at
//! v_z,i = (1 − c_i)·v0 (eq. 1) by explicit integration z_i(t+T) = z_i(t) − v_z,i·T (eq. 2), joins
//! them with a closed spline in the angle and moves the drill target around it at a tangential
//! speed, lap after lap, until the stop rule holds.

use std::f64::consts::TAU;

use nalgebra::{Unit, Vector3};

pub use crate::circle::Circle;
use crate::circle::CircleError;
use crate::contact::ThrustReading;
pub use crate::control::ToolTarget;
use crate::estimate::Estimate;
use crate::force::ForceEstimate;
use crate::method::{BREAKTHROUGH_PLAUSIBLE_FROM, MethodRules, MethodState};
use crate::spline::{ClosedSpline, SplineError, SplineKind};

/// Why the planner refused its input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlannerError {
    /// A circle needs at least three points.
    #[error("the circle needs at least 3 points, got {n}")]
    TooFewPoints {
        /// The number asked for.
        n: usize,
    },
    /// A parameter that must be a finite positive number is not.
    #[error("{name} must be finite and > 0, got {value}")]
    NotPositive {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A parameter that must be finite is not.
    #[error("{name} must be finite, got {value}")]
    NotFinite {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// An estimate has the wrong number of points.
    #[error("a completion estimate must have {expected} values (one per point), got {got}")]
    CompletionLength {
        /// Points on the circle.
        expected: usize,
        /// Values in the estimate.
        got: usize,
    },
    /// A completion value is NaN or outside [0, 1]. Never clamped: it means the estimator is
    /// broken, and a silently clamped value would drive the drill on a guess.
    #[error("completion of point {index} is {value}, outside [0, 1]")]
    CompletionOutOfRange {
        /// Index of the point.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// The spline could not be built.
    #[error(transparent)]
    Spline(#[from] SplineError),
}

impl From<CircleError> for PlannerError {
    fn from(e: CircleError) -> Self {
        match e {
            CircleError::TooFewPoints { n } => PlannerError::TooFewPoints { n },
            CircleError::NotPositiveRadius { value } => PlannerError::NotPositive {
                name: "radius",
                value,
            },
        }
    }
}

fn positive(name: &'static str, value: f64) -> Result<f64, PlannerError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(PlannerError::NotPositive { name, value })
    }
}

/// One finite standard deviation ≥ 0 per point.
fn check_std(std: &[f64], n: usize) -> Result<(), PlannerError> {
    if std.len() != n {
        return Err(PlannerError::CompletionLength {
            expected: n,
            got: std.len(),
        });
    }
    match std.iter().find(|s| !(s.is_finite() && **s >= 0.0)) {
        Some(&value) => Err(PlannerError::NotFinite {
            name: "an estimate's standard deviation",
            value,
        }),
        None => Ok(()),
    }
}

/// The monotone completion c_i of each point: the running maximum of what the estimator said
/// (drilled material does not come back).
#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    levels: Vec<f64>,
}

impl Completion {
    /// All points at zero completion.
    pub fn new(n: usize) -> Self {
        Self {
            levels: vec![0.0; n],
        }
    }

    /// The current levels, each in [0, 1].
    pub fn levels(&self) -> &[f64] {
        &self.levels
    }

    /// Takes a new estimate: each level becomes the maximum of itself and the estimate. The
    /// estimate must pass [`check`](Self::check); otherwise nothing is changed.
    pub fn observe(&mut self, estimate: &[f64]) -> Result<(), PlannerError> {
        self.check(estimate)?;
        for (level, &c) in self.levels.iter_mut().zip(estimate) {
            *level = level.max(c);
        }
        Ok(())
    }

    /// Whether `estimate` has one value per point, each in [0, 1] and not NaN; the error names
    /// the first bad value.
    pub fn check(&self, estimate: &[f64]) -> Result<(), PlannerError> {
        if estimate.len() != self.levels.len() {
            return Err(PlannerError::CompletionLength {
                expected: self.levels.len(),
                got: estimate.len(),
            });
        }
        if let Some((index, &value)) = estimate
            .iter()
            .enumerate()
            .find(|(_, c)| !(0.0..=1.0).contains(*c))
        {
            return Err(PlannerError::CompletionOutOfRange { index, value });
        }
        Ok(())
    }
}

/// Neumaier-compensated running sum: a point's descent is the sum of tens of thousands of
/// tiny steps (30 Hz for half an hour), and compensation keeps it exact to a few ulps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct CompensatedSum {
    sum: f64,
    compensation: f64,
}

impl CompensatedSum {
    fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.compensation += (self.sum - t) + x;
        } else {
            self.compensation += (x - t) + self.sum;
        }
        self.sum = t;
    }

    fn value(&self) -> f64 {
        self.sum + self.compensation
    }
}

/// The depth law of eqs. 1–2 for all points.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthLaw {
    v0_m_per_s: f64,
    start_z_m: f64,
    /// Each point's start: the common start, moved by [`DepthLaw::move_to`].
    starts: Vec<f64>,
    descent: Vec<CompensatedSum>,
    z: Vec<f64>,
}

impl DepthLaw {
    /// n points, all starting at `start_z_m`, lowering at most at `v0_m_per_s`.
    pub fn new(n: usize, start_z_m: f64, v0_m_per_s: f64) -> Result<Self, PlannerError> {
        if !start_z_m.is_finite() {
            return Err(PlannerError::NotFinite {
                name: "start z",
                value: start_z_m,
            });
        }
        Ok(Self {
            v0_m_per_s: positive("v0", v0_m_per_s)?,
            start_z_m,
            starts: vec![start_z_m; n],
            descent: vec![CompensatedSum::default(); n],
            z: vec![start_z_m; n],
        })
    }

    /// One period: z_i ← z_i − (1 − c_i)·v0·T. `completion` must have one level per point in
    /// [0, 1] (a [`Completion`] guarantees that).
    pub fn step(&mut self, completion: &[f64], period_s: f64) {
        debug_assert_eq!(completion.len(), self.z.len());
        for (i, &c) in completion.iter().enumerate() {
            self.lower(i, (1.0 - c) * self.v0_m_per_s * period_s);
        }
    }

    /// One period in which point i sinks at `rates[i]`·v0 (each in [0, 1]).
    pub fn step_rates(&mut self, rates: &[f64], period_s: f64) {
        debug_assert_eq!(rates.len(), self.z.len());
        for (i, &rate) in rates.iter().enumerate() {
            self.lower(i, rate * self.v0_m_per_s * period_s);
        }
    }

    fn lower(&mut self, i: usize, by_m: f64) {
        self.descent[i].add(by_m);
        self.z[i] = self.starts[i] - self.descent[i].value();
    }

    /// Puts point `i` at `z_m` (up or down); it sinks on from there.
    pub fn move_to(&mut self, i: usize, z_m: f64) {
        if z_m.is_finite() {
            self.starts[i] += z_m - self.z[i];
            self.z[i] = self.starts[i] - self.descent[i].value();
        }
    }

    /// Raises point i by `by_m`: a held point off its floor, so that the burr no longer cuts
    /// or rubs there while the others finish.
    pub fn lift(&mut self, i: usize, by_m: f64) {
        let z = self.z[i];
        self.move_to(i, z + by_m);
    }

    /// Current z_i of every point.
    pub fn depths(&self) -> &[f64] {
        &self.z
    }

    /// The starting z all points shared.
    pub fn start_z_m(&self) -> f64 {
        self.start_z_m
    }
}

/// Motion around the circle at a constant tangential speed (measured in the x–y plane),
/// counter-clockwise seen from above, lap after lap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Traversal {
    angular_speed_rad_per_s: f64,
    angle_rad: f64,
    lap: u64,
}

impl Traversal {
    /// Starts at angle 0 on a circle of `radius_m` at `speed_m_per_s`.
    pub fn new(radius_m: f64, speed_m_per_s: f64) -> Result<Self, PlannerError> {
        Ok(Self {
            angular_speed_rad_per_s: positive("tangential speed", speed_m_per_s)?
                / positive("radius", radius_m)?,
            angle_rad: 0.0,
            lap: 0,
        })
    }

    /// Moves on by `dt_s` seconds.
    pub fn advance(&mut self, dt_s: f64) {
        let angle = self.angle_rad + self.angular_speed_rad_per_s * dt_s;
        let laps = (angle / TAU).floor();
        self.lap += laps as u64;
        self.angle_rad = angle - laps * TAU;
    }

    /// Current angle in [0, 2π).
    pub fn angle_rad(&self) -> f64 {
        self.angle_rad
    }

    /// Completed laps.
    pub fn lap(&self) -> u64 {
        self.lap
    }

    /// The target on `spline` (z) over `circle` (x, y) at the current angle, with the drill
    /// along `axis`.
    pub fn target(
        &self,
        circle: &Circle,
        spline: &ClosedSpline,
        axis: Unit<Vector3<f64>>,
    ) -> ToolTarget {
        let angle = self.angle_rad;
        let [x, y] = circle.xy(angle);
        let (z, dz_dangle) = spline.eval_with_slope(angle);
        let r = circle.radius_m();
        let (sin, cos) = angle.sin_cos();
        let d_dangle = Vector3::new(-r * sin, r * cos, dz_dangle);
        ToolTarget {
            position_m: Vector3::new(x, y, z),
            tangent: d_dangle.normalize(),
            velocity_m_per_s: d_dangle * self.angular_speed_rad_per_s,
            angle_rad: angle,
            lap: self.lap,
            axis,
        }
    }
}

/// The planner's parameters, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerParams {
    /// Points on the circle, n ≥ 3.
    pub n_points: usize,
    /// Circle radius R.
    pub radius_m: f64,
    /// Initial lowering speed v0 (eq. 1).
    pub v0_m_per_s: f64,
    /// Control period T = 1/f.
    pub period_s: f64,
    /// Speed of the drill along the circle (x–y plane).
    pub tangential_speed_m_per_s: f64,
    /// The spline joining the points.
    pub interpolation: SplineKind,
    /// Direction of the drill axis (handpiece toward burr) in the drilling frame; straight
    /// down is −z.
    pub tool_axis: Unit<Vector3<f64>>,
    /// The method: its composition of rules ([`crate::method`]).
    pub method: MethodRules,
}

/// What the planner takes in ([`Planner::take`]): the estimates, and the events the force
/// sensing turns the sensor's samples into.
#[derive(Debug, Clone, Copy)]
pub enum PlannerInput<'a> {
    /// A completion estimate, with its uncertainty where the estimator states it.
    Estimate(&'a Estimate),
    /// A thrust reading ([`crate::contact`]) with the burr at `angle_rad` on the path at
    /// `z_m`, in lap `lap`: methods that read force fit the surface from it and bring
    /// never-touched points down to it; the paper's ignores it.
    Thrust {
        /// Where the burr was along the circle.
        angle_rad: f64,
        /// The path's height there.
        z_m: f64,
        /// The lap.
        lap: u64,
        /// The reading.
        reading: &'a ThrustReading,
    },
    /// The force model's reading of point `point` after a pass
    /// ([`crate::session::ForceEstimator`]).
    ForceReading {
        /// The point.
        point: usize,
        /// Its reading.
        read: ForceEstimate,
    },
    /// The force showed a breakthrough with the burr at `angle_rad` ([`crate::breakthrough`]).
    Breakthrough {
        /// Where the burr was along the circle.
        angle_rad: f64,
    },
}

/// The whole planner: completion in, tool target out, once per control period.
#[derive(Debug, Clone)]
pub struct Planner {
    params: PlannerParams,
    circle: Circle,
    completion: Completion,
    depth: DepthLaw,
    spline: ClosedSpline,
    traversal: Traversal,
    ticks: u64,
    /// The per-point state of a method whose rules keep one; `None` for the paper's.
    state: Option<MethodState>,
}

impl Planner {
    /// All points start at `start_z_m` (the paper: p_z,i(0) = p_z(0) for all i).
    pub fn new(params: PlannerParams, start_z_m: f64) -> Result<Self, PlannerError> {
        let circle = Circle::new(params.n_points, params.radius_m)?;
        positive("control period", params.period_s)?;
        let depth = DepthLaw::new(params.n_points, start_z_m, params.v0_m_per_s)?;
        let spline = ClosedSpline::new(params.interpolation, depth.depths())?;
        Ok(Self {
            params,
            circle,
            completion: Completion::new(params.n_points),
            depth,
            spline,
            traversal: Traversal::new(params.radius_m, params.tangential_speed_m_per_s)?,
            ticks: 0,
            state: MethodState::new(params.method, &circle),
        })
    }

    /// A fresh planner (tick 0) with this one's parameters and start height, drilling by
    /// `method` instead: a composition that no scenario names can drill the same circle.
    pub fn with_method(&self, method: MethodRules) -> Result<Self, PlannerError> {
        Self::new(
            PlannerParams {
                method,
                ..self.params
            },
            self.depth.start_z_m(),
        )
    }

    /// Takes one input: every estimate and force event reaches the planner here. An estimate
    /// or a force reading it refuses changes nothing and is an error; the force events are
    /// always taken.
    pub fn take(&mut self, input: PlannerInput<'_>) -> Result<(), PlannerError> {
        match input {
            PlannerInput::Estimate(estimate) => self.observe(estimate),
            PlannerInput::Thrust {
                angle_rad,
                z_m,
                lap,
                reading,
            } => {
                self.sense(angle_rad, z_m, lap, reading);
                Ok(())
            }
            PlannerInput::ForceReading { point, read } => self.observe_force(point, read),
            PlannerInput::Breakthrough { angle_rad } => {
                self.broke_through(angle_rad);
                Ok(())
            }
        }
    }

    /// Takes a per-point completion estimate (see [`Completion::observe`]). A method that keeps
    /// per-point state passes it through its reading filter first ([`MethodState::fuse`]: with
    /// `weigh_force_model`, the values weighed against the force model's readings by their
    /// standard deviations where the estimate states them) and, with a hold, holds the points
    /// that reach the hold completion.
    fn observe(&mut self, estimate: &Estimate) -> Result<(), PlannerError> {
        let std = estimate.std.as_deref();
        let estimate = estimate.completion.as_slice();
        let Some(state) = self.state.as_mut() else {
            return self.completion.observe(estimate);
        };
        // Checked before fusing: the fusion must not mask a broken estimate.
        self.completion.check(estimate)?;
        if let Some(std) = std {
            check_std(std, estimate.len())?;
        }
        let fused = state.fuse(estimate, std, self.completion.levels());
        self.completion.observe(&fused)?;
        for i in state.hold(self.completion.levels()) {
            self.depth.lift(i, state.lift_of(i));
        }
        Ok(())
    }

    /// A thrust reading of the force sensor with the burr at `angle_rad` on the path at
    /// `z_m`, in lap `lap` ([`crate::contact`]). Methods that read force fit the surface from
    /// it and bring never-touched points down to it; the paper's ignores it.
    fn sense(&mut self, angle_rad: f64, z_m: f64, lap: u64, reading: &ThrustReading) {
        let Some(state) = self.state.as_mut() else {
            return;
        };
        let in_contact = reading.in_contact;
        let command_z = self.depth.depths()[self.circle.nearest(angle_rad)];
        state.on_near_force(angle_rad, reading.force_n, in_contact, command_z);
        let mut moved = false;
        for i in state
            .on_thrust(angle_rad, reading.force_n)
            .into_iter()
            .flatten()
        {
            // Pressing too hard: the path goes no deeper here and just ahead.
            if self.depth.depths()[i] < z_m {
                self.depth.move_to(i, z_m);
                moved = true;
            }
        }
        if !state
            .tracker_mut()
            .on_reading(angle_rad, z_m, lap, in_contact)
        {
            if moved {
                self.spline
                    .rebuild(self.depth.depths())
                    .expect("depths stay finite");
            }
            return;
        }
        for i in 0..self.circle.len() {
            if let Some(approach) = state.approach_z(i)
                && approach < self.depth.depths()[i]
            {
                self.depth.move_to(i, approach);
            }
        }
        self.spline
            .rebuild(self.depth.depths())
            .expect("depths stay finite");
    }

    /// The force model's reading of point `i` after a pass ([`crate::session::ForceEstimator`]),
    /// kept until the next pass by a reading filter that weighs it against the image at the
    /// next [`observe`](Self::observe); other methods ignore it.
    fn observe_force(&mut self, i: usize, read: ForceEstimate) -> Result<(), PlannerError> {
        let n = self.circle.len();
        if i >= n {
            return Err(PlannerError::CompletionLength {
                expected: n,
                got: i + 1,
            });
        }
        if !(0.0..=1.0).contains(&read.completion) {
            return Err(PlannerError::CompletionOutOfRange {
                index: i,
                value: read.completion,
            });
        }
        positive("force estimate's standard deviation", read.std)?;
        if let Some(state) = self.state.as_mut() {
            state.observe_force(i, read);
        }
        Ok(())
    }

    /// The force showed a breakthrough with the burr at `angle_rad` ([`crate::breakthrough`]):
    /// a method with a hold holds the point there and lifts it, as at the hold completion (the
    /// shell under the burr is gone; lowering it further would only press on the membrane),
    /// if its completion is at least [`BREAKTHROUGH_PLAUSIBLE_FROM`]. Other methods ignore it.
    fn broke_through(&mut self, angle_rad: f64) {
        let Some(state) = self.state.as_mut() else {
            return;
        };
        let i = self.circle.nearest(angle_rad);
        if self.completion.levels()[i] >= BREAKTHROUGH_PLAUSIBLE_FROM && state.hold_point(i) {
            self.depth.lift(i, state.lift_of(i));
            self.spline
                .rebuild(self.depth.depths())
                .expect("depths stay finite");
        }
    }

    /// Advances one control period: lowers the points, rebuilds the spline, moves along it, and
    /// returns the new target.
    pub fn tick(&mut self) -> ToolTarget {
        let period = self.params.period_s;
        match &mut self.state {
            Some(state) => {
                let rates: Vec<f64> = (0..self.circle.len())
                    .map(|i| {
                        let c = self.completion.levels()[i];
                        if state.is_held(i)
                            || !state.may_lower(i, c)
                            || state.awaits_settled_force(i, c)
                        {
                            0.0
                        } else {
                            1.0 - c
                        }
                    })
                    .collect();
                self.depth.step_rates(&rates, period);
                for i in 0..self.circle.len() {
                    let Some(floor) = state.floor_z(i) else {
                        continue;
                    };
                    if state.is_held(i) {
                        continue;
                    }
                    let z = self.depth.depths()[i];
                    if z < floor {
                        self.depth.move_to(i, floor);
                        state.reached_floor(i);
                    } else {
                        state.left_floor(i, z, floor);
                    }
                }
            }
            None => self.depth.step(self.completion.levels(), period),
        }
        self.spline
            .rebuild(self.depth.depths())
            .expect("depths stay finite: finite start, bounded steps");
        let before = self.traversal.angle_rad();
        self.traversal.advance(period);
        if let Some(state) = self.state.as_mut() {
            // The points the burr went past this period.
            let after = self.traversal.angle_rad();
            let n = self.circle.len();
            for i in 0..n {
                let a = self.circle.angle(i);
                let passed = if after >= before {
                    a > before && a <= after
                } else {
                    a > before || a <= after
                };
                if passed {
                    state.tracker_mut().passed(i, self.depth.depths()[i]);
                }
            }
        }
        self.ticks += 1;
        self.target()
    }

    /// The current target, without advancing.
    pub fn target(&self) -> ToolTarget {
        self.traversal
            .target(&self.circle, &self.spline, self.params.tool_axis)
    }

    /// Whether drilling is over: the method's stop rule holds, or, with a hold, every point
    /// is held.
    pub fn is_done(&self) -> bool {
        let rules = &self.params.method;
        let stopped = rules
            .stop
            .is_some_and(|stop| stop.is_met(self.completion.levels()));
        let all_held = rules.hold.is_some()
            && self
                .state
                .as_ref()
                .is_some_and(|state| (0..self.circle.len()).all(|i| state.is_held(i)));
        stopped || all_held
    }

    /// How far the path at `z_m`, with the burr at `angle_rad`, is under the surface sampled
    /// in that zone; `None` without a surface record or a sample there.
    pub fn depth_under_surface(&self, angle_rad: f64, z_m: f64) -> Option<f64> {
        let tracker = self.state.as_ref()?.tracker();
        tracker.surface_at(tracker.zone(angle_rad)).map(|s| s - z_m)
    }

    /// The per-point state of a method whose rules keep one.
    pub fn method_state(&self) -> Option<&MethodState> {
        self.state.as_ref()
    }

    /// Ticks so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Planner time, ticks × T.
    pub fn time_s(&self) -> f64 {
        self.ticks as f64 * self.params.period_s
    }

    /// The parameters.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }

    /// The circle.
    pub fn circle(&self) -> &Circle {
        &self.circle
    }

    /// The monotone completion c_i.
    pub fn completion(&self) -> &[f64] {
        self.completion.levels()
    }

    /// The current z_i.
    pub fn depths(&self) -> &[f64] {
        self.depth.depths()
    }

    /// The current spline.
    pub fn spline(&self) -> &ClosedSpline {
        &self.spline
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const V0: f64 = 6e-6;
    const T: f64 = 1.0 / 30.0;

    fn params(n: usize) -> PlannerParams {
        PlannerParams {
            n_points: n,
            radius_m: 8e-3,
            v0_m_per_s: V0,
            period_s: T,
            tangential_speed_m_per_s: 2e-3,
            interpolation: SplineKind::Constrained,
            tool_axis: -Vector3::z_axis(),
            method: MethodRules::paper(),
        }
    }

    /// [`params`] for the trepan method.
    fn trepan_params() -> PlannerParams {
        PlannerParams {
            method: MethodRules::trepan(),
            ..params(30)
        }
    }

    #[test]
    fn uncut_points_sink_at_v0() {
        for k in [1u64, 10, 1000, 54_000] {
            let mut law = DepthLaw::new(30, 0.0, V0).unwrap();
            let zero = vec![0.0; 30];
            for _ in 0..k {
                law.step(&zero, T);
            }
            let expected = k as f64 * V0 * T;
            for &z in law.depths() {
                let depth = -z;
                assert!(
                    ((depth - expected) / expected).abs() <= 1e-12,
                    "k={k}: {depth} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn finished_points_do_not_move() {
        let mut law = DepthLaw::new(12, 1.5e-3, V0).unwrap();
        for _ in 0..10_000 {
            law.step(&[1.0; 12], T);
        }
        assert!(law.depths().iter().all(|&z| z == 1.5e-3));
    }

    #[test]
    fn partly_cut_points_sink_proportionally() {
        let mut law = DepthLaw::new(3, 0.0, V0).unwrap();
        for _ in 0..300 {
            law.step(&[0.0, 0.5, 0.75], T);
        }
        let z = law.depths();
        let full = 300.0 * V0 * T;
        assert!((z[0] + full).abs() < 1e-18);
        assert!((z[1] + 0.5 * full).abs() < 1e-18);
        assert!((z[2] + 0.25 * full).abs() < 1e-18);
    }

    #[test]
    fn completion_is_a_running_maximum() {
        let mut c = Completion::new(3);
        c.observe(&[0.2, 0.5, 0.0]).unwrap();
        c.observe(&[0.1, 0.7, 0.0]).unwrap();
        assert_eq!(c.levels(), &[0.2, 0.7, 0.0]);
        c.observe(&[1.0, 0.0, 0.3]).unwrap();
        assert_eq!(c.levels(), &[1.0, 0.7, 0.3]);
    }

    #[test]
    fn bad_completion_is_an_error_and_changes_nothing() {
        let mut c = Completion::new(3);
        c.observe(&[0.2, 0.2, 0.2]).unwrap();
        for (bad, index) in [
            ([0.5, f64::NAN, 0.5], 1),
            ([0.5, 0.5, 1.5], 2),
            ([-0.01, 0.5, 0.5], 0),
            ([0.5, f64::INFINITY, 0.5], 1),
        ] {
            let err = c.observe(&bad).unwrap_err();
            assert!(
                matches!(err, PlannerError::CompletionOutOfRange { index: i, .. } if i == index),
                "{err}"
            );
            assert_eq!(c.levels(), &[0.2, 0.2, 0.2]);
        }
        assert_eq!(
            c.observe(&[0.5; 4]),
            Err(PlannerError::CompletionLength {
                expected: 3,
                got: 4
            })
        );
    }

    #[test]
    fn traversal_moves_at_the_tangential_speed_lap_after_lap() {
        let r = 8e-3;
        let speed = 2e-3;
        let lap_time = TAU * r / speed;
        let mut t = Traversal::new(r, speed).unwrap();
        t.advance(lap_time / 4.0);
        assert!((t.angle_rad() - TAU / 4.0).abs() < 1e-12);
        assert_eq!(t.lap(), 0);
        t.advance(lap_time);
        assert_eq!(t.lap(), 1);
        assert!((t.angle_rad() - TAU / 4.0).abs() < 1e-12);
        // Many small steps agree with one big one.
        let mut small = Traversal::new(r, speed).unwrap();
        let ticks = (30.0 * 3.5 * lap_time).round() as u64;
        for _ in 0..ticks {
            small.advance(T);
        }
        let total = ticks as f64 * T * speed / r;
        assert_eq!(small.lap(), (total / TAU).floor() as u64);
        assert_eq!(small.lap(), 3);
        assert!((small.angle_rad() - total.rem_euclid(TAU)).abs() < 1e-9);
    }

    #[test]
    fn target_is_on_the_circle_with_a_unit_tangent() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let depths: Vec<f64> = (0..30).map(|i| -1e-5 * (i % 4) as f64).collect();
        let spline = ClosedSpline::constrained(&depths).unwrap();
        let mut t = Traversal::new(8e-3, 2e-3).unwrap();
        for _ in 0..500 {
            t.advance(T);
            let target = t.target(&circle, &spline, -Vector3::z_axis());
            let p = target.position_m;
            assert!((p.x.hypot(p.y) - 8e-3).abs() < 1e-15);
            assert!((target.tangent.norm() - 1.0).abs() < 1e-12);
            let v = target.velocity_m_per_s;
            assert!(
                (v.xy().norm() - 2e-3).abs() < 1e-15,
                "x–y speed is the tangential speed"
            );
            assert!(v.normalize().dot(&target.tangent) > 1.0 - 1e-12);
            // Tangent is horizontal-ish and perpendicular to the radius.
            assert!(target.tangent.x * p.x + target.tangent.y * p.y < 1e-15);
            assert_eq!(p.z, spline.eval(target.angle_rad));
        }
    }

    #[test]
    fn planner_sinks_uncut_points_and_stops_on_the_rule() {
        let mut planner = Planner::new(params(30), 1e-3).unwrap();
        for _ in 0..30 {
            planner.tick();
        }
        let expected = 1e-3 - 30.0 * V0 * T;
        assert!(
            planner
                .depths()
                .iter()
                .all(|z| (z - expected).abs() < 1e-15)
        );
        assert!((planner.time_s() - 1.0).abs() < 1e-12);
        assert!(!planner.is_done());
        let mut estimate = vec![0.9; 30];
        estimate[..7].fill(0.0);
        planner.observe(&Estimate::new(estimate.clone())).unwrap();
        assert!(!planner.is_done(), "23 of 30 complete");
        estimate[6] = 0.85;
        planner.observe(&Estimate::new(estimate.clone())).unwrap();
        assert!(planner.is_done(), "24 of 30 complete");
        // Completed points hold still, the rest keep sinking.
        let before = planner.depths().to_vec();
        planner.tick();
        assert!((planner.depths()[10] - (before[10] - 0.1 * V0 * T)).abs() < 1e-18);
        assert!((planner.depths()[0] - (before[0] - V0 * T)).abs() < 1e-18);
    }

    #[test]
    fn planner_rejects_bad_parameters() {
        let mut p = params(2);
        assert!(matches!(
            Planner::new(p, 0.0),
            Err(PlannerError::TooFewPoints { n: 2 })
        ));
        p = params(30);
        p.radius_m = -1.0;
        assert!(matches!(
            Planner::new(p, 0.0),
            Err(PlannerError::NotPositive { value: -1.0, .. })
        ));
        p = params(30);
        p.period_s = 0.0;
        assert!(matches!(
            Planner::new(p, 0.0),
            Err(PlannerError::NotPositive {
                name: "control period",
                ..
            })
        ));
        assert!(matches!(
            Planner::new(params(30), f64::NAN),
            Err(PlannerError::NotFinite {
                name: "start z",
                ..
            })
        ));
    }

    #[test]
    fn a_broken_force_reading_or_uncertainty_is_refused() {
        let p = trepan_params();
        let mut planner = Planner::new(p, 0.0).unwrap();
        let read = |completion, std| ForceEstimate { completion, std };
        assert_eq!(
            planner.observe_force(2, read(1.2, 0.1)),
            Err(PlannerError::CompletionOutOfRange {
                index: 2,
                value: 1.2
            })
        );
        assert!(matches!(
            planner.observe_force(2, read(0.5, 0.0)),
            Err(PlannerError::NotPositive { .. })
        ));
        assert!(matches!(
            planner.observe_force(30, read(0.5, 0.1)),
            Err(PlannerError::CompletionLength { .. })
        ));
        assert!(planner.observe_force(2, read(0.5, 0.1)).is_ok());
        let image = vec![0.2; 30];
        let mut std = vec![0.1; 30];
        std[4] = f64::NAN;
        assert!(matches!(
            planner.observe(&Estimate::with_std(image.clone(), std.clone())),
            Err(PlannerError::NotFinite { .. })
        ));
        assert_eq!(planner.completion(), &[0.0; 30][..], "nothing taken");
        assert!(matches!(
            planner.observe(&Estimate::with_std(image.clone(), std[..29].to_vec())),
            Err(PlannerError::CompletionLength { .. })
        ));
    }

    #[test]
    fn a_breakthrough_holds_and_lifts_a_point_only_once_it_is_half_done() {
        let p = trepan_params();
        let mut planner = Planner::new(p, 0.0).unwrap();
        let angle = planner.circle().angle(4);
        let mut image = vec![0.2; 30];
        planner.observe(&Estimate::new(image.clone())).unwrap();
        planner.broke_through(angle);
        assert!(
            !planner.method_state().unwrap().is_held(4),
            "c = 0.2: not believed"
        );
        image[4] = 0.6;
        planner.observe(&Estimate::new(image.clone())).unwrap();
        let before = planner.depths()[4];
        planner.broke_through(angle);
        assert!(planner.method_state().unwrap().is_held(4));
        assert!((planner.depths()[4] - before - p.method.hold.unwrap().lift_m).abs() < 1e-12);
        // Held: it no longer sinks while the others do.
        let held = planner.depths()[4];
        planner.tick();
        assert_eq!(planner.depths()[4], held);
        assert!(planner.depths()[3] < 0.0);
    }

    #[test]
    fn a_held_point_is_lifted_clear_of_the_deflection_its_last_pass_pressed() {
        let mut p = trepan_params();
        p.method.hold.as_mut().unwrap().compliance_m_per_n = Some(1e-3); // 1 N/mm at the burr
        let mut planner = Planner::new(p, 0.0).unwrap();
        let angle = planner.circle().angle(4);
        // The burr cuts at point 4 pressing 60 mN: it rides 60 µm above its command.
        let reading = ThrustReading {
            time_s: 1.0,
            thrust_n: 0.05,
            force_n: 0.06,
            in_contact: true,
        };
        planner.sense(angle, -100e-6, 0, &reading);
        let before = planner.depths()[4];
        let mut image = vec![0.5; 30];
        image[4] = 0.95;
        planner.observe(&Estimate::new(image.clone())).unwrap();
        assert!(planner.method_state().unwrap().is_held(4));
        let lifted = planner.depths()[4] - before;
        assert!(
            (lifted - (p.method.hold.unwrap().lift_m + 60e-6)).abs() < 1e-12,
            "lifted {lifted} m"
        );
    }

    #[test]
    fn a_kept_point_is_held_once_its_force_stops_falling_and_not_lowered_before() {
        let mut p = trepan_params();
        p.method.hold.as_mut().unwrap().once_force_settles = true;
        let mut planner = Planner::new(p, 0.0).unwrap();
        let mut image = vec![0.5; 30];
        image[4] = 0.95;
        planner.observe(&Estimate::new(image.clone())).unwrap();
        let kept = planner.depths()[4];
        // The peak force over point 4, lap by lap: shell cut away under a still command
        // (60, 30 mN), then what does not give way (28 mN).
        let peak = [0.06, 0.03, 0.028, 0.028];
        let lap_ticks = (TAU * p.radius_m / p.tangential_speed_m_per_s / p.period_s) as usize;
        let mut held_in_lap = None;
        for _ in 0..4 * lap_ticks {
            let target = planner.tick();
            let lap = (target.lap as usize).min(peak.len() - 1);
            let reading = ThrustReading {
                time_s: 1.0,
                thrust_n: peak[lap],
                force_n: peak[lap],
                in_contact: true,
            };
            planner.sense(target.angle_rad, target.position_m.z, target.lap, &reading);
            planner.observe(&Estimate::new(image.clone())).unwrap();
            let state = planner.method_state().unwrap();
            if held_in_lap.is_none() && state.is_held(4) {
                held_in_lap = Some(target.lap);
            } else if !state.is_held(4) {
                assert_eq!(planner.depths()[4], kept, "a kept point is not lowered");
            }
        }
        // Kept before its first pass: lap 1's peak fell by half of lap 0's, lap 2's by a
        // fifteenth of lap 1's, so it is held after lap 2's pass and lifted by lift_m.
        assert_eq!(held_in_lap, Some(2));
        assert!(planner.depths()[3] < kept, "its neighbours sink");
        let lifted = planner.depths()[4] - kept;
        assert!(
            (lifted - p.method.hold.unwrap().lift_m).abs() < 1e-12,
            "lifted {lifted} m"
        );
    }

    /// A shell 300 µm thick on a plane tilted 2° about x through z = 0, and an image that
    /// never reads more than 0.8 (the network's under-read of a finished groove,
    /// docs/network.md): drills with `p` for at most 900 s, or until the planner is done.
    /// Returns the planner and how far below the surface any point was ever commanded.
    fn drill_under_reading_image(p: PlannerParams) -> (Planner, f64) {
        let slope = 2f64.to_radians().tan();
        let surface = |angle: f64| slope * 8e-3 * angle.sin();
        let mut planner = Planner::new(p, surface(TAU / 4.0) + 100e-6).unwrap();
        let n = planner.circle().len();
        let mut deepest_cut = vec![0.0f64; n];
        let mut lowest_below_surface = f64::NEG_INFINITY;
        for tick in 0..(30 * 900) {
            let target = planner.target();
            let z = target.position_m.z;
            let s = surface(target.angle_rad);
            let reading = ThrustReading {
                time_s: tick as f64 / 30.0,
                thrust_n: 0.0,
                force_n: 0.0,
                in_contact: z < s,
            };
            planner.sense(target.angle_rad, z, target.lap, &reading);
            let i = ((target.angle_rad / TAU * n as f64).round() as usize) % n;
            deepest_cut[i] = deepest_cut[i].max(s - z);
            if tick % 6 == 0 {
                // An image that never reads above 0.8 (below the hold completion): only the
                // cap stops the points.
                let image: Vec<f64> = deepest_cut
                    .iter()
                    .map(|d| (d / UNDER_READ_SHELL_M).clamp(0.0, 0.8))
                    .collect();
                planner.observe(&Estimate::new(image.clone())).unwrap();
            }
            if planner.is_done() {
                break;
            }
            planner.tick();
            for (i, &z) in planner.depths().iter().enumerate() {
                let below = surface(planner.circle().angle(i)) - z;
                lowest_below_surface = lowest_below_surface.max(below);
            }
        }
        (planner, lowest_below_surface)
    }

    const UNDER_READ_SHELL_M: f64 = 300e-6;

    /// With [`drill_under_reading_image`], the trepan method's geometry finishes every point,
    /// and no point is ever commanded below the surface by more than the thickness estimate
    /// (the depth cap).
    #[test]
    fn trepan_never_commands_a_point_below_its_depth_cap() {
        const SHELL: f64 = UNDER_READ_SHELL_M;
        let (planner, lowest_below_surface) = drill_under_reading_image(trepan_params());
        let state = planner.method_state().unwrap();
        let t = state.thickness().expect("a trusted thickness");
        // Within 10 %: the test reads a zone's deepest cut, a little deeper than at its point.
        assert!((t.median_m - SHELL).abs() < 0.1 * SHELL, "{t:?}");
        // The cap is the sampled surface (a few µm off the true one) less the estimate.
        assert!(
            lowest_below_surface <= t.median_m + 15e-6,
            "commanded {lowest_below_surface} below the surface, thickness {}",
            t.median_m
        );
        // The points did reach the cap: it, not the image, stopped them.
        assert!(
            lowest_below_surface >= t.median_m - 15e-6,
            "{lowest_below_surface}"
        );
        assert!(
            !planner.is_done(),
            "the under-reading image never holds a point"
        );
    }

    /// With the hold [`once_force_settles`](crate::method::Hold::once_force_settles), a point
    /// at its depth cap is kept there and held once its force settles (here no force at all),
    /// whatever the image reads: the under-reading image no longer keeps the trial going for
    /// good.
    #[test]
    fn with_the_settled_hold_points_at_their_cap_are_held_and_drilling_ends() {
        let mut p = trepan_params();
        p.method.hold.as_mut().unwrap().once_force_settles = true;
        let (planner, lowest_below_surface) = drill_under_reading_image(p);
        assert!(planner.is_done(), "every point held at its cap");
        let t = planner.method_state().unwrap().thickness().unwrap();
        assert!(
            (lowest_below_surface - t.median_m).abs() <= 15e-6,
            "held at the cap: {lowest_below_surface} below the surface, thickness {}",
            t.median_m
        );
        assert!(planner.completion().iter().all(|&c| c <= 0.8));
    }
}
