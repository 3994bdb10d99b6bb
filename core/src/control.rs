//! The task-space velocity controller (docs/design.md, "The method"): each period, the joint
//! velocities u that solve
//!
//! ```text
//! minimise  ‖J u − v‖² + λ‖u‖²,   v = [ṗ_d + K_p (p_d − p) ;  K_a (a_d − a)]
//! subject to  max(−u_max, min(0, (q_min − q)/T)) ≤ u ≤ min(u_max, max(0, (q_max − q)/T))
//!             nᵀ J_p u ≥ −η · max(0, nᵀ(p − p₀))          (optional half-space)
//! ```
//!
//! p is the burr centre, a the drill axis (the tip frame's z), J = [J_p ; −[a]× J_ω] the
//! Jacobian of both, ṗ_d the target's velocity (feed-forward). The first constraint is the
//! joint velocity limit and the position limit reached in at most one period; the second is a
//! vector-field inequality that keeps the burr on the normal side of a plane. Both bounds
//! always contain u = 0 (paper premise II), even when a joint or the burr has already crossed
//! its limit: then only motion back is allowed. The problem is a small strictly convex QP:
//! when its unconstrained minimiser satisfies the constraints it is the answer (and exact);
//! otherwise clarabel solves it. If clarabel fails, the output is u = 0 with the error.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::kinematics::{KinematicsError, SerialChain};

/// Where the drill should be: a point of the closed path and the unit tangent of travel there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolTarget {
    /// Position in the drilling frame, metres.
    pub position_m: Vector3<f64>,
    /// Unit tangent of the path in the direction of travel.
    pub tangent: Vector3<f64>,
    /// Velocity of the target along the path at the tangential speed, m/s (the slow sinking
    /// of the points is left to feedback).
    pub velocity_m_per_s: Vector3<f64>,
    /// Angle around the circle, in [0, 2π).
    pub angle_rad: f64,
    /// Completed laps before this point.
    pub lap: u64,
    /// Direction of the drill axis, drilling frame.
    pub axis: Unit<Vector3<f64>>,
}

/// The controller's gains and limits (scenario section `[controller]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// K_p: how fast the position error closes.
    pub position_gain_per_s: f64,
    /// K_a: how fast the drill axis turns to its target direction.
    pub axis_gain_per_s: f64,
    /// λ: damping of the least-squares step (keeps u bounded near singularities).
    pub damping: f64,
    /// Fraction of each joint's URDF velocity limit the controller may use, in (0, 1].
    pub velocity_limit_fraction: f64,
    /// η of the half-space constraint: the burr may approach the plane at most at η times its
    /// distance per second.
    pub safety_gain_per_s: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            position_gain_per_s: 10.0,
            axis_gain_per_s: 10.0,
            damping: 1e-6,
            velocity_limit_fraction: 1.0,
            safety_gain_per_s: 5.0,
        }
    }
}

impl ControllerConfig {
    /// Problems with these values at a control period `period_s`, as (field, message).
    pub fn problems(&self, period_s: f64) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        let mut gain = |name: &'static str, k: f64| {
            if !(k.is_finite() && k > 0.0) {
                out.push((name, format!("must be finite and > 0, got {k}")));
            } else if k * period_s > 1.0 {
                out.push((
                    name,
                    format!(
                        "{k}/s times the control period {period_s} s is above 1: the loop would overshoot"
                    ),
                ));
            }
        };
        gain("position_gain_per_s", self.position_gain_per_s);
        gain("axis_gain_per_s", self.axis_gain_per_s);
        gain("safety_gain_per_s", self.safety_gain_per_s);
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            out.push((
                "damping",
                format!("must be finite and ≥ 0, got {}", self.damping),
            ));
        }
        let f = self.velocity_limit_fraction;
        if !(f > 0.0 && f <= 1.0) {
            out.push((
                "velocity_limit_fraction",
                format!("must lie in (0, 1], got {f}"),
            ));
        }
        out
    }
}

/// Why the controller could not compute a command (it then commands u = 0).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// Invalid configuration.
    #[error("controller.{field}: {message}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The kinematics refused the joint vector.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A joint position, the goal or the plane is NaN or infinite.
    #[error("non-finite input: {0}")]
    NotFinite(&'static str),
    /// The QP solver did not reach a solution.
    #[error("QP solver stopped with status {0}")]
    Solver(String),
}

/// Where the tool should be and how it moves, in the arm's base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolGoal {
    /// Target burr centre, metres.
    pub position_m: Vector3<f64>,
    /// Target velocity (feed-forward), m/s.
    pub velocity_m_per_s: Vector3<f64>,
    /// Target direction of the drill axis (from the handpiece toward the burr).
    pub axis: Unit<Vector3<f64>>,
}

impl ToolGoal {
    /// The goal for a planner target, with the drilling frame's pose in the base frame.
    pub fn from_target(drilling_frame: &Isometry3<f64>, target: &ToolTarget) -> Self {
        Self {
            position_m: drilling_frame
                .transform_point(&nalgebra::Point3::from(target.position_m))
                .coords,
            velocity_m_per_s: drilling_frame.rotation * target.velocity_m_per_s,
            axis: drilling_frame.rotation * target.axis,
        }
    }

    /// A goal at rest.
    pub fn at_rest(position_m: Vector3<f64>, axis: Unit<Vector3<f64>>) -> Self {
        Self {
            position_m,
            velocity_m_per_s: Vector3::zeros(),
            axis,
        }
    }
}

/// A plane the burr centre must not cross: the allowed side is where `normal` points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfSpace {
    /// A point on the plane, base frame, metres.
    pub point_m: Vector3<f64>,
    /// Unit normal toward the allowed side.
    pub normal: Unit<Vector3<f64>>,
}

impl HalfSpace {
    /// Signed distance of `p` from the plane, positive on the allowed side.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(&(p - self.point_m))
    }
}

/// How the command was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolvePath {
    /// The unconstrained least-squares step was feasible, hence optimal.
    Unconstrained,
    /// A constraint was active; clarabel solved the QP.
    Qp,
    /// No solution: u = 0.
    Failed,
}

/// One period's output. `u` is always safe to send.
#[derive(Debug)]
pub struct ControlOutput {
    /// Joint velocities, rad/s; all zero on a fault.
    pub u: Vec<f64>,
    /// Burr position before the command, base frame.
    pub tip_m: Vector3<f64>,
    /// The tool's orientation before the command, base frame (none when the kinematics
    /// failed).
    pub tool_rotation: Option<UnitQuaternion<f64>>,
    /// |p_d − p| before the command, metres.
    pub position_error_m: f64,
    /// Angle between the drill axis and its target before the command, radians.
    pub axis_error_rad: f64,
    /// How u was found.
    pub path: SolvePath,
    /// What went wrong, if anything.
    pub fault: Option<ControlError>,
}

/// The task-space QP controller for one serial chain at one control period.
#[derive(Debug, Clone)]
pub struct Controller {
    chain: SerialChain,
    config: ControllerConfig,
    period_s: f64,
    u_max: Vec<f64>,
}

impl Controller {
    /// A controller for `chain` (its tip is the burr centre, its tip z axis the drill axis)
    /// running every `period_s` seconds.
    pub fn new(
        chain: SerialChain,
        config: ControllerConfig,
        period_s: f64,
    ) -> Result<Self, ControlError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(ControlError::Config {
                field: "period",
                message: format!("must be finite and > 0, got {period_s}"),
            });
        }
        if let Some((field, message)) = config.problems(period_s).into_iter().next() {
            return Err(ControlError::Config { field, message });
        }
        let u_max = chain
            .velocity_limits()
            .iter()
            .map(|v| v * config.velocity_limit_fraction)
            .collect();
        Ok(Self {
            chain,
            config,
            period_s,
            u_max,
        })
    }

    /// The chain.
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// The control period.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The largest |u_i| this controller commands.
    pub fn velocity_bounds(&self) -> &[f64] {
        &self.u_max
    }

    /// The command for one period from joint positions `q`.
    pub fn step(
        &self,
        q: &[f64],
        goal: &ToolGoal,
        half_space: Option<&HalfSpace>,
    ) -> ControlOutput {
        match self.solve(q, goal, half_space) {
            Ok(out) => out,
            Err((fault, tip)) => {
                let (tip_m, position_error_m, axis_error_rad) =
                    tip.unwrap_or((Vector3::repeat(f64::NAN), f64::NAN, f64::NAN));
                ControlOutput {
                    u: vec![0.0; self.chain.dof()],
                    tip_m,
                    tool_rotation: None,
                    position_error_m,
                    axis_error_rad,
                    path: SolvePath::Failed,
                    fault: Some(fault),
                }
            }
        }
    }

    /// Tip pose and the errors to `goal` at `q`.
    pub fn errors(
        &self,
        q: &[f64],
        goal: &ToolGoal,
    ) -> Result<(Isometry3<f64>, f64, f64), ControlError> {
        let tip = self.chain.forward(q)?;
        let axis = tip.rotation * Vector3::z();
        Ok((
            tip,
            (goal.position_m - tip.translation.vector).norm(),
            axis.angle(&goal.axis),
        ))
    }

    #[allow(clippy::type_complexity)]
    fn solve(
        &self,
        q: &[f64],
        goal: &ToolGoal,
        half_space: Option<&HalfSpace>,
    ) -> Result<ControlOutput, (ControlError, Option<(Vector3<f64>, f64, f64)>)> {
        let n = self.chain.dof();
        if q.iter().any(|x| !x.is_finite()) {
            return Err((ControlError::NotFinite("joint positions"), None));
        }
        let (tip, jac) = self.chain.jacobian(q).map_err(|e| (e.into(), None))?;
        let p = tip.translation.vector;
        let a = tip.rotation * Vector3::z();
        let position_error = goal.position_m - p;
        let diagnostics = (p, position_error.norm(), a.angle(&goal.axis));
        let fail = |e| Err((e, Some(diagnostics)));
        let goal_finite = goal
            .position_m
            .iter()
            .chain(goal.velocity_m_per_s.iter())
            .all(|x| x.is_finite())
            && goal.axis.iter().all(|x| x.is_finite());
        if !goal_finite {
            return fail(ControlError::NotFinite("goal"));
        }

        // Task Jacobian [J_p; −[a]× J_ω] (6×n) and desired task velocity v.
        let j_p = jac.fixed_rows::<3>(0);
        let j_a = -skew(&a) * jac.fixed_rows::<3>(3);
        let mut task = DMatrix::zeros(6, n);
        task.view_mut((0, 0), (3, n)).copy_from(&j_p);
        task.view_mut((3, 0), (3, n)).copy_from(&j_a);
        let v_p = goal.velocity_m_per_s + self.config.position_gain_per_s * position_error;
        let v_a = self.config.axis_gain_per_s * (goal.axis.into_inner() - a);
        let v = DVector::from_iterator(6, v_p.iter().chain(v_a.iter()).copied());

        // Bounds on u that always contain 0.
        let t = self.period_s;
        let (lo, hi): (Vec<f64>, Vec<f64>) = self
            .chain
            .joints()
            .iter()
            .zip(q)
            .zip(&self.u_max)
            .map(|((joint, &qi), &umax)| {
                let down = ((joint.lower - qi) / t).min(0.0);
                let up = ((joint.upper - qi) / t).max(0.0);
                ((-umax).max(down), umax.min(up))
            })
            .unzip();

        // Half-space row: −nᵀ J_p u ≤ η·max(0, d).
        let plane = match half_space {
            Some(h) => {
                if !(h
                    .point_m
                    .iter()
                    .chain(h.normal.iter())
                    .all(|x| x.is_finite()))
                {
                    return fail(ControlError::NotFinite("half-space"));
                }
                let row = -(h.normal.transpose() * j_p);
                let rhs = self.config.safety_gain_per_s * h.distance(&p).max(0.0);
                Some((row, rhs))
            }
            None => None,
        };

        let hessian = task.transpose() * &task + DMatrix::identity(n, n) * self.config.damping;
        let gradient = task.transpose() * &v;
        let feasible = |u: &DVector<f64>| {
            u.iter()
                .zip(lo.iter().zip(&hi))
                .all(|(x, (l, h))| x >= l && x <= h)
                && plane.as_ref().is_none_or(|(row, rhs)| (row * u)[0] <= *rhs)
        };

        let unconstrained = hessian.clone().cholesky().map(|c| c.solve(&gradient));
        let (u, path) = match unconstrained {
            Some(u) if u.iter().all(|x| x.is_finite()) && feasible(&u) => {
                (u, SolvePath::Unconstrained)
            }
            _ => {
                let u = match solve_qp(&hessian, &gradient, &lo, &hi, plane.as_ref()) {
                    Ok(u) => u,
                    Err(e) => return fail(e),
                };
                (u, SolvePath::Qp)
            }
        };
        // The box is exact: project the interior-point solution onto it.
        let u: Vec<f64> = u
            .iter()
            .zip(lo.iter().zip(&hi))
            .map(|(x, (l, h))| x.clamp(*l, *h))
            .collect();
        if u.iter().any(|x| !x.is_finite()) {
            return fail(ControlError::NotFinite("solver output"));
        }
        Ok(ControlOutput {
            u,
            tip_m: p,
            tool_rotation: Some(tip.rotation),
            position_error_m: diagnostics.1,
            axis_error_rad: diagnostics.2,
            path,
            fault: None,
        })
    }
}

/// [a]×, the matrix of the cross product a × ·.
fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// minimise ½ uᵀ(2H)u − 2gᵀu  s.t. lo ≤ u ≤ hi and the optional row ≤ rhs, with clarabel.
fn solve_qp(
    hessian: &DMatrix<f64>,
    gradient: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
    plane: Option<&(nalgebra::RowDVector<f64>, f64)>,
) -> Result<DVector<f64>, ControlError> {
    let n = gradient.len();
    // clarabel takes the upper triangle of P in compressed columns.
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for c in 0..n {
        for r in 0..=c {
            rowval.push(r);
            nzval.push(2.0 * hessian[(r, c)]);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let q: Vec<f64> = gradient.iter().map(|g| -2.0 * g).collect();

    // Rows: u ≤ hi (n), −u ≤ −lo (n), plane (0 or 1); column-major.
    let m = 2 * n + plane.is_some() as usize;
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for c in 0..n {
        rowval.extend([c, n + c]);
        nzval.extend([1.0, -1.0]);
        if let Some((row, _)) = plane {
            rowval.push(2 * n);
            nzval.push(row[c]);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, n, colptr, rowval, nzval);
    let mut b: Vec<f64> = hi.iter().copied().chain(lo.iter().map(|l| -l)).collect();
    if let Some((_, rhs)) = plane {
        b.push(*rhs);
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .map_err(|e| ControlError::Solver(format!("settings: {e:?}")))?;
    let cones = [NonnegativeConeT(m)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| ControlError::Solver(format!("setup: {e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Ok(DVector::from_vec(solver.solution.x.clone()))
        }
        status => Err(ControlError::Solver(format!("{status:?}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::{Arm, VelocityArm};
    use crate::kinematics::poses;
    use proptest::prelude::*;

    const T: f64 = 1.0 / 30.0;

    fn controller() -> Controller {
        Controller::new(SerialChain::cvr038(), ControllerConfig::default(), T).unwrap()
    }

    fn down() -> Unit<Vector3<f64>> {
        -Vector3::z_axis()
    }

    fn home() -> Vec<f64> {
        poses::radians(poses::HOME_DEG).to_vec()
    }

    /// Runs `ticks` periods on an ideal arm, returning the position error after each.
    fn run(
        c: &Controller,
        arm: &mut VelocityArm,
        goal: &ToolGoal,
        plane: Option<&HalfSpace>,
        ticks: usize,
        mut each: impl FnMut(&ControlOutput, &[f64]),
    ) -> Vec<f64> {
        (0..ticks)
            .map(|_| {
                let q = arm.joint_positions();
                let out = c.step(&q, goal, plane);
                assert!(out.fault.is_none(), "{:?}", out.fault);
                each(&out, &q);
                arm.command(&out.u).expect("commands respect the limits");
                arm.advance(T);
                c.errors(&arm.joint_positions(), goal).unwrap().1
            })
            .collect()
    }

    #[test]
    fn reaches_a_target_5_mm_away_within_2_s() {
        let c = controller();
        let q0 = home();
        let start = c.chain().forward(&q0).unwrap().translation.vector;
        let offset = Vector3::new(3.0, -3.0, 2.0).normalize() * 5e-3;
        let goal = ToolGoal::at_rest(start + offset, down());
        let mut arm = VelocityArm::new(&q0, c.velocity_bounds());
        let errors = run(&c, &mut arm, &goal, None, 120, |_, _| {});
        let first = errors.iter().position(|&e| e < 10e-6).expect("converges") + 1;
        println!("5 mm step: below 10 µm after {:.3} s", first as f64 * T);
        assert!(
            first as f64 * T <= 2.0,
            "below 10 µm after {} s",
            first as f64 * T
        );
        assert!(
            errors[first..].iter().all(|&e| e < 10e-6),
            "stays below 10 µm"
        );
        // At the target the command is zero.
        let out = c.step(&arm.joint_positions(), &goal, None);
        assert!(out.u.iter().all(|u| u.abs() < 1e-9), "{:?}", out.u);
        let at_target =
            ToolGoal::at_rest(c.chain().forward(&q0).unwrap().translation.vector, down());
        let out = c.step(&q0, &at_target, None);
        // The only error left is the rounding of FK itself (the home axis is −z to 1e-16).
        assert!(out.u.iter().all(|u| u.abs() < 1e-12), "{:?}", out.u);
        assert_eq!(out.path, SolvePath::Unconstrained);
        let exact = ToolGoal::at_rest(c.chain().forward(&q0).unwrap().translation.vector, {
            Unit::new_normalize(c.chain().forward(&q0).unwrap().rotation * Vector3::z())
        });
        assert!(c.step(&q0, &exact, None).u.iter().all(|u| u.abs() < 1e-15));
    }

    #[test]
    fn half_space_holds_the_burr_above_the_plane() {
        let c = controller();
        let q0 = home();
        let start = c.chain().forward(&q0).unwrap().translation.vector;
        let plane = HalfSpace {
            point_m: start - Vector3::new(0.0, 0.0, 1e-3),
            normal: Vector3::z_axis(),
        };
        // Target 4 mm down: 3 mm below the plane.
        let goal = ToolGoal::at_rest(start - Vector3::new(0.0, 0.0, 4e-3), down());
        let mut arm = VelocityArm::new(&q0, c.velocity_bounds());
        let mut qp_used = false;
        run(&c, &mut arm, &goal, Some(&plane), 300, |out, _| {
            qp_used |= out.path == SolvePath::Qp;
            assert!(
                plane.distance(&out.tip_m) >= -1e-6,
                "crossed: {}",
                plane.distance(&out.tip_m)
            );
        });
        assert!(qp_used);
        let tip = c
            .chain()
            .forward(&arm.joint_positions())
            .unwrap()
            .translation
            .vector;
        let d = plane.distance(&tip);
        assert!((-1e-6..20e-6).contains(&d), "rests at {d} m from the plane");
    }

    #[test]
    fn faults_give_zero_and_an_error() {
        let c = controller();
        let goal = ToolGoal::at_rest(Vector3::new(0.2, 0.0, 0.1), down());
        let out = c.step(&[0.1; 5], &goal, None);
        assert!(matches!(out.fault, Some(ControlError::Kinematics(_))));
        assert_eq!(out.u, vec![0.0; 6]);
        let mut nan = home();
        nan[2] = f64::NAN;
        let out = c.step(&nan, &goal, None);
        assert!(matches!(out.fault, Some(ControlError::NotFinite(_))));
        assert_eq!(out.u, vec![0.0; 6]);
        let bad = ToolGoal::at_rest(Vector3::new(f64::NAN, 0.0, 0.1), down());
        let out = c.step(&home(), &bad, None);
        assert!(out.fault.is_some() && out.u == vec![0.0; 6]);
    }

    #[test]
    fn config_is_checked_against_the_period() {
        let config = ControllerConfig {
            position_gain_per_s: 40.0,
            ..Default::default()
        };
        let e = Controller::new(SerialChain::cvr038(), config, T).unwrap_err();
        assert!(e.to_string().contains("position_gain_per_s"), "{e}");
        let config = ControllerConfig {
            velocity_limit_fraction: 0.0,
            ..Default::default()
        };
        let e = Controller::new(SerialChain::cvr038(), config, T).unwrap_err();
        assert!(
            matches!(
                e,
                ControlError::Config {
                    field: "velocity_limit_fraction",
                    ..
                }
            ),
            "{e}"
        );
    }

    fn start_and_target() -> impl Strategy<Value = ([f64; 6], [f64; 3], bool)> {
        let chain = SerialChain::cvr038();
        let r: Vec<_> = chain.joints().iter().map(|j| j.lower..=j.upper).collect();
        (
            (
                r[0].clone(),
                r[1].clone(),
                r[2].clone(),
                r[3].clone(),
                r[4].clone(),
                r[5].clone(),
            ),
            [-0.05f64..0.05, -0.05f64..0.05, -0.05f64..0.05],
            any::<bool>(),
        )
            .prop_map(|((a, b, c, d, e, f), t, plane)| ([a, b, c, d, e, f], t, plane))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]

        #[test]
        fn commands_respect_velocity_and_position_limits((q0, offset, with_plane) in start_and_target()) {
            let c = controller();
            let chain = c.chain();
            let start = chain.forward(&q0).unwrap();
            let goal = ToolGoal::at_rest(
                start.translation.vector + Vector3::from(offset),
                down(),
            );
            let plane = HalfSpace {
                point_m: start.translation.vector - Vector3::new(0.0, 0.0, 0.01),
                normal: Vector3::z_axis(),
            };
            let plane = with_plane.then_some(&plane);
            let mut arm = VelocityArm::new(&q0, c.velocity_bounds());
            for _ in 0..8 {
                let q = arm.joint_positions();
                let out = c.step(&q, &goal, plane);
                prop_assert!(out.fault.is_none(), "{:?}", out.fault);
                for (u, umax) in out.u.iter().zip(c.velocity_bounds()) {
                    prop_assert!(u.abs() <= *umax, "u {} beyond {}", u, umax);
                }
                prop_assert!(arm.command(&out.u).is_ok());
                arm.advance(T);
                let q = arm.joint_positions();
                for (x, j) in q.iter().zip(chain.joints()) {
                    prop_assert!(*x >= j.lower - 1e-12 && *x <= j.upper + 1e-12,
                        "{} at {} outside [{}, {}]", j.name, x, j.lower, j.upper);
                }
            }
        }
    }
}
