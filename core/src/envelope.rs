//! The safety envelope around the planned circle: a box around the circle, a depth limit
//! under it and the joints' ranges and speeds. Every target is checked before it reaches an
//! arm, the real one's joint targets ([`Envelope::check_step`]) and any arm's velocity
//! commands through [`Guarded`](crate::arm::Guarded), so a simulated trial runs under the
//! same guard as a real one.

use crate::kinematics::SerialChain;
use nalgebra::{Isometry3, Point3};

/// How far the box reaches beyond the circle in x and y, unless a scenario says otherwise.
pub const DEFAULT_WORKSPACE_MARGIN_M: f64 = 3e-3;
/// How far the box reaches above the drilling frame's origin, unless a scenario says otherwise.
pub const DEFAULT_CLEARANCE_M: f64 = 10e-3;

/// Why a target was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyViolation {
    /// The burr would leave the box around the circle.
    #[error(
        "the burr would leave the workspace box: ({x_mm:.2}, {y_mm:.2}, {z_mm:.2}) mm in the drilling frame, box ±{half_mm:.2} mm across, top {top_mm:.2} mm"
    )]
    OutsideWorkspace {
        /// Burr centre, drilling frame.
        x_mm: f64,
        /// Burr centre, drilling frame.
        y_mm: f64,
        /// Burr centre, drilling frame.
        z_mm: f64,
        /// Half-width of the box in x and y.
        half_mm: f64,
        /// Top of the box.
        top_mm: f64,
    },
    /// The burr would go deeper than the depth limit.
    #[error(
        "the burr would reach {depth_mm:.3} mm below the drilling frame, past the {limit_mm:.3} mm depth limit"
    )]
    TooDeep {
        /// Depth below z = 0.
        depth_mm: f64,
        /// The limit.
        limit_mm: f64,
    },
    /// A joint target outside the joint's range.
    #[error("joint {joint} target {value_deg:.3}° is outside [{lower_deg:.1}°, {upper_deg:.1}°]")]
    JointLimit {
        /// Joint index.
        joint: usize,
        /// The target.
        value_deg: f64,
        /// Lower limit.
        lower_deg: f64,
        /// Upper limit.
        upper_deg: f64,
    },
    /// A step between two targets faster than the joint may move.
    #[error(
        "joint {joint} would move {step_deg:.4}° in one cycle, more than its limit {limit_deg:.4}°"
    )]
    StepTooLarge {
        /// Joint index.
        joint: usize,
        /// The step.
        step_deg: f64,
        /// The most allowed.
        limit_deg: f64,
    },
    /// The target is not finite or the kinematics failed.
    #[error("bad target: {0}")]
    BadTarget(String),
}

/// The box, depth limit and joint limits.
#[derive(Debug, Clone)]
pub struct Envelope {
    chain: SerialChain,
    /// Drilling frame in the arm's base frame.
    frame: Isometry3<f64>,
    half_m: f64,
    top_m: f64,
    depth_limit_m: f64,
    lower: Vec<f64>,
    upper: Vec<f64>,
    velocity: Vec<f64>,
}

impl Envelope {
    /// A box ±`half_m` in x and y of the drilling frame, from the depth limit up to `top_m`.
    pub fn new(
        chain: SerialChain,
        frame: Isometry3<f64>,
        half_m: f64,
        top_m: f64,
        depth_limit_m: f64,
    ) -> Self {
        Self {
            lower: chain.lower_limits(),
            upper: chain.upper_limits(),
            velocity: chain.velocity_limits(),
            chain,
            frame,
            half_m,
            top_m,
            depth_limit_m,
        }
    }

    /// The burr centre in the drilling frame at joints `q` (rad).
    pub fn burr_in_frame(&self, q: &[f64]) -> Result<Point3<f64>, SafetyViolation> {
        self.chain
            .tip_in_frame(q, &self.frame)
            .map_err(|e| SafetyViolation::BadTarget(e.to_string()))
    }

    /// Checks a position target alone (rad): joint range, box and depth.
    pub fn check_position(&self, q: &[f64]) -> Result<(), SafetyViolation> {
        if q.len() != self.lower.len() || q.iter().any(|x| !x.is_finite()) {
            return Err(SafetyViolation::BadTarget(format!("{q:?}")));
        }
        for (joint, ((&v, &lo), &hi)) in q.iter().zip(&self.lower).zip(&self.upper).enumerate() {
            if v < lo || v > hi {
                return Err(SafetyViolation::JointLimit {
                    joint,
                    value_deg: v.to_degrees(),
                    lower_deg: lo.to_degrees(),
                    upper_deg: hi.to_degrees(),
                });
            }
        }
        let p = self.burr_in_frame(q)?;
        if -p.z > self.depth_limit_m {
            return Err(SafetyViolation::TooDeep {
                depth_mm: -p.z * 1e3,
                limit_mm: self.depth_limit_m * 1e3,
            });
        }
        if p.x.abs() > self.half_m || p.y.abs() > self.half_m || p.z > self.top_m {
            return Err(SafetyViolation::OutsideWorkspace {
                x_mm: p.x * 1e3,
                y_mm: p.y * 1e3,
                z_mm: p.z * 1e3,
                half_mm: self.half_m * 1e3,
                top_mm: self.top_m * 1e3,
            });
        }
        Ok(())
    }

    /// Checks the step from `from` to `to` (rad) over `dt_s` against the velocity limits, then
    /// `to` against [`check_position`](Self::check_position).
    pub fn check_step(&self, from: &[f64], to: &[f64], dt_s: f64) -> Result<(), SafetyViolation> {
        for (joint, ((&a, &b), &v)) in from.iter().zip(to).zip(&self.velocity).enumerate() {
            let limit = v * dt_s * (1.0 + 1e-9);
            if (b - a).abs() > limit {
                return Err(SafetyViolation::StepTooLarge {
                    joint,
                    step_deg: (b - a).abs().to_degrees(),
                    limit_deg: limit.to_degrees(),
                });
            }
        }
        self.check_position(to)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::poses;
    use nalgebra::{Translation3, UnitQuaternion};

    fn envelope_at_home() -> (Envelope, Vec<f64>) {
        let chain = SerialChain::cvr038();
        let q = poses::radians(poses::HOME_DEG).to_vec();
        let tip = chain.forward(&q).unwrap().translation.vector;
        let frame = Isometry3::from_parts(Translation3::from(tip), UnitQuaternion::identity());
        (Envelope::new(chain, frame, 0.011, 0.01, 0.002), q)
    }

    #[test]
    fn home_is_inside_and_moves_out_are_refused() {
        let (env, q) = envelope_at_home();
        env.check_position(&q).unwrap();
        // Joint 1 swings the burr sideways by ~0.23 m × angle: 5° is ~20 mm, out of the box.
        let mut out = q.clone();
        out[0] += 5f64.to_radians();
        assert!(matches!(
            env.check_position(&out),
            Err(SafetyViolation::OutsideWorkspace { .. })
        ));
        // Joint 2 forward lowers the burr: a degree is several mm, past the 2 mm limit.
        let mut deep = q.clone();
        deep[1] += 1f64.to_radians();
        assert!(
            matches!(
                env.check_position(&deep),
                Err(SafetyViolation::TooDeep { .. })
            ),
            "{:?}",
            env.check_position(&deep)
        );
        let mut beyond = q.clone();
        beyond[2] = 0.0;
        assert!(matches!(
            env.check_position(&beyond),
            Err(SafetyViolation::JointLimit { joint: 2, .. })
        ));
        let mut jump = q.clone();
        jump[5] += 0.1;
        assert!(matches!(
            env.check_step(&q, &jump, 0.008),
            Err(SafetyViolation::StepTooLarge { joint: 5, .. })
        ));
        assert!(matches!(
            env.check_position(&[f64::NAN; 6]),
            Err(SafetyViolation::BadTarget(_))
        ));
    }
}
