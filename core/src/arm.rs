//! The arm as the method sees it: joint positions out, joint velocity commands in (paper
//! premise I); the arm that holds a checked velocity between commands ([`VelocityArm`], the
//! kinematic ideal and the simulator's measured joints alike); and the safety envelope laid
//! over any arm ([`Guarded`]).

use crate::envelope::{Envelope, SafetyViolation};

/// Why an arm refused a command or could not report its state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// A command with the wrong number of joints.
    #[error("command has {got} joint velocities, the arm has {expected} joints")]
    WrongDof {
        /// Joints of the arm.
        expected: usize,
        /// Values in the command.
        got: usize,
    },
    /// A NaN or infinite velocity.
    #[error("joint {joint} velocity {value} is not finite")]
    NotFinite {
        /// Joint index.
        joint: usize,
        /// The value.
        value: f64,
    },
    /// A velocity beyond the joint's limit.
    #[error("joint {joint} velocity {value} rad/s exceeds its limit {limit} rad/s")]
    VelocityLimit {
        /// Joint index.
        joint: usize,
        /// The value.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// The link to the arm failed (real hardware).
    #[error("arm link: {0}")]
    Link(String),
    /// Held for one period, the command would take the arm out of its safety envelope.
    #[error("safety envelope: {0}")]
    Envelope(SafetyViolation),
}

/// A velocity-controlled arm.
///
/// # Implementation
/// - `command(u)` sets the joint velocities (rad/s) the arm holds until the next command.
/// - A zero command is always accepted and stops the arm (premise II); any refused command
///   also leaves the arm commanded to zero, never at its previous velocity.
/// - `joint_positions` reports the latest measured positions (rad), in URDF joint order.
/// - Time passes outside the arm (the platform's tick), so neither call blocks for long.
pub trait Arm {
    /// Number of joints.
    fn dof(&self) -> usize;

    /// The measured joint positions, radians.
    fn joint_positions(&self) -> Vec<f64>;

    /// Commands joint velocities, rad/s.
    fn command(&mut self, u: &[f64]) -> Result<(), ArmError>;
}

/// Checks a command against the arm's joint count and velocity limits.
pub fn check_command(u: &[f64], velocity_limits: &[f64]) -> Result<(), ArmError> {
    if u.len() != velocity_limits.len() {
        return Err(ArmError::WrongDof {
            expected: velocity_limits.len(),
            got: u.len(),
        });
    }
    for (joint, (&value, &limit)) in u.iter().zip(velocity_limits).enumerate() {
        if !value.is_finite() {
            return Err(ArmError::NotFinite { joint, value });
        }
        // A relative slack of 1e-9 absorbs the solver's rounding, nothing more.
        if value.abs() > limit * (1.0 + 1e-9) {
            return Err(ArmError::VelocityLimit {
                joint,
                value,
                limit,
            });
        }
    }
    Ok(())
}

/// An arm that holds the last accepted joint velocity until the next command: each command is
/// checked against the joint count and velocity limits, and a refused one leaves the arm
/// commanded to zero. Its joints either integrate the command exactly,
/// q(t + dt) = q(t) + u·dt ([`advance`](Self::advance): the kinematic ideal arm, for testing
/// the controller and the planner in closed loop), or are measured elsewhere and written in
/// ([`set_joint_positions`](Self::set_joint_positions): the simulator's multibody).
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityArm {
    q: Vec<f64>,
    u: Vec<f64>,
    velocity_limits: Vec<f64>,
}

impl VelocityArm {
    /// An arm at rest at `q0` with these velocity limits (rad/s, one per joint).
    pub fn new(q0: &[f64], velocity_limits: &[f64]) -> Self {
        assert_eq!(q0.len(), velocity_limits.len(), "one limit per joint");
        Self {
            q: q0.to_vec(),
            u: vec![0.0; q0.len()],
            velocity_limits: velocity_limits.to_vec(),
        }
    }

    /// Lets `dt_s` seconds pass at the commanded velocity.
    pub fn advance(&mut self, dt_s: f64) {
        for (q, u) in self.q.iter_mut().zip(&self.u) {
            *q += u * dt_s;
        }
    }

    /// Writes the joints as measured by whatever moves them (one per joint, radians).
    pub fn set_joint_positions(&mut self, q: &[f64]) {
        self.q.copy_from_slice(q);
    }

    /// The joints, radians, without a copy.
    pub fn joints(&self) -> &[f64] {
        &self.q
    }

    /// The velocity being held.
    pub fn velocity(&self) -> &[f64] {
        &self.u
    }
}

impl Arm for VelocityArm {
    fn dof(&self) -> usize {
        self.q.len()
    }

    fn joint_positions(&self) -> Vec<f64> {
        self.q.clone()
    }

    fn command(&mut self, u: &[f64]) -> Result<(), ArmError> {
        let checked = check_command(u, &self.velocity_limits);
        match checked {
            Ok(()) => self.u.copy_from_slice(u),
            Err(_) => self.u.fill(0.0),
        }
        checked
    }
}

/// Any arm under a safety envelope: a command that, held for one control period from the
/// measured joints, would leave the envelope (the box, the depth limit, a joint's range)
/// never reaches the arm, which is commanded to zero instead. A zero command always
/// passes (premise II: stopping is always allowed, even outside the envelope).
#[derive(Debug, Clone)]
pub struct Guarded<A> {
    arm: A,
    envelope: Envelope,
    period_s: f64,
    tripped: Option<SafetyViolation>,
}

impl<A: Arm> Guarded<A> {
    /// `arm` under `envelope`, commanded every `period_s` seconds.
    pub fn new(arm: A, envelope: Envelope, period_s: f64) -> Self {
        assert!(period_s > 0.0, "a control period is positive");
        Self {
            arm,
            envelope,
            period_s,
            tripped: None,
        }
    }

    /// The arm inside.
    pub fn inner(&self) -> &A {
        &self.arm
    }

    /// The arm inside, to let time pass on it.
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.arm
    }

    /// The envelope.
    pub fn envelope(&self) -> &Envelope {
        &self.envelope
    }

    /// The first command the envelope refused, if any.
    pub fn tripped(&self) -> Option<&SafetyViolation> {
        self.tripped.as_ref()
    }
}

impl<A: Arm> Arm for Guarded<A> {
    fn dof(&self) -> usize {
        self.arm.dof()
    }

    fn joint_positions(&self) -> Vec<f64> {
        self.arm.joint_positions()
    }

    fn command(&mut self, u: &[f64]) -> Result<(), ArmError> {
        let q = self.arm.joint_positions();
        // A malformed or too fast command is the arm's to refuse, with its own error.
        let well_formed = u.len() == q.len() && u.iter().all(|v| v.is_finite());
        if well_formed && u.iter().any(|&v| v != 0.0) {
            let target: Vec<f64> = q
                .iter()
                .zip(u)
                .map(|(q, u)| q + u * self.period_s)
                .collect();
            if let Err(violation) = self.envelope.check_position(&target) {
                self.arm.command(&vec![0.0; q.len()])?;
                self.tripped.get_or_insert_with(|| violation.clone());
                return Err(ArmError::Envelope(violation));
            }
        }
        self.arm.command(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_exactly() {
        let mut arm = VelocityArm::new(&[0.0, 1.0], &[1.0, 1.0]);
        arm.command(&[0.5, -0.25]).unwrap();
        arm.advance(0.5);
        assert_eq!(arm.joint_positions(), vec![0.25, 0.875]);
    }

    #[test]
    fn refused_commands_stop_the_arm() {
        let mut arm = VelocityArm::new(&[0.0, 0.0], &[1.0, 1.0]);
        arm.command(&[0.5, 0.5]).unwrap();
        for bad in [&[2.0, 0.0][..], &[f64::NAN, 0.0], &[0.1]] {
            arm.command(&[0.5, 0.5]).unwrap();
            let e = arm.command(bad).unwrap_err();
            let expected = match bad.len() {
                1 => matches!(
                    e,
                    ArmError::WrongDof {
                        expected: 2,
                        got: 1
                    }
                ),
                _ if bad[0].is_nan() => matches!(e, ArmError::NotFinite { joint: 0, .. }),
                _ => matches!(e, ArmError::VelocityLimit { joint: 0, .. }),
            };
            assert!(expected, "{bad:?}: {e}");
            assert_eq!(arm.velocity(), &[0.0, 0.0]);
        }
        arm.command(&[0.0, 0.0]).unwrap();
    }

    #[test]
    fn the_envelope_stops_an_arm_before_it_goes_too_deep() {
        use crate::kinematics::{SerialChain, poses};
        use nalgebra::{Isometry3, Translation3, UnitQuaternion};

        let chain = SerialChain::cvr038();
        let q0 = poses::radians(poses::HOME_DEG).to_vec();
        let tip = chain.forward(&q0).unwrap().translation.vector;
        let frame = Isometry3::from_parts(Translation3::from(tip), UnitQuaternion::identity());
        let limits = chain.velocity_limits();
        let depth_limit = 0.002;
        let period = 0.008;
        let envelope = Envelope::new(chain, frame, 0.011, 0.01, depth_limit);
        let mut arm = Guarded::new(VelocityArm::new(&q0, &limits), envelope, period);
        // Joint 2 forward lowers the burr, a fraction of a millimetre a period.
        let mut down = vec![0.0; 6];
        down[1] = 0.05;
        let mut periods = 0;
        let error = loop {
            match arm.command(&down) {
                Ok(()) => arm.inner_mut().advance(period),
                Err(e) => break e,
            }
            periods += 1;
            assert!(periods < 10_000, "the envelope never stopped the arm");
        };
        assert!(
            matches!(error, ArmError::Envelope(SafetyViolation::TooDeep { .. })),
            "{error}"
        );
        assert_eq!(
            arm.inner().velocity(),
            &[0.0; 6],
            "stopped, not left moving"
        );
        assert!(arm.tripped().is_some());
        // Stopped short of the limit, by less than one period's travel.
        let depth = -arm
            .envelope()
            .burr_in_frame(arm.inner().joints())
            .unwrap()
            .z;
        assert!(
            depth <= depth_limit && depth > depth_limit - 0.5e-3,
            "{depth}"
        );
        // Stopping is always allowed, and so is going back up.
        arm.command(&[0.0; 6]).unwrap();
        let up: Vec<f64> = down.iter().map(|v| -v).collect();
        arm.command(&up).unwrap();
        // A malformed command is still the arm's to refuse, with its own error.
        assert!(matches!(
            arm.command(&[0.1]),
            Err(ArmError::WrongDof { .. })
        ));
        assert_eq!(arm.inner().velocity(), &[0.0; 6]);
    }
}
