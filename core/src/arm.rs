//! The arm as the method sees it: joint positions out, joint velocity commands in (paper
//! premise I), and the kinematic ideal arm that integrates commands exactly.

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

/// The joint velocity an arm holds between commands: each new command is checked against the
/// joint count and velocity limits, and a refused one leaves the arm commanded to zero.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldVelocity {
    u: Vec<f64>,
    velocity_limits: Vec<f64>,
}

impl HeldVelocity {
    /// At rest, with these limits (rad/s, one per joint).
    pub fn new(velocity_limits: &[f64]) -> Self {
        Self {
            u: vec![0.0; velocity_limits.len()],
            velocity_limits: velocity_limits.to_vec(),
        }
    }

    /// Takes a command (see [`Arm::command`]).
    pub fn set(&mut self, u: &[f64]) -> Result<(), ArmError> {
        let checked = check_command(u, &self.velocity_limits);
        match checked {
            Ok(()) => self.u.copy_from_slice(u),
            Err(_) => self.u.fill(0.0),
        }
        checked
    }

    /// The velocity being held.
    pub fn get(&self) -> &[f64] {
        &self.u
    }
}

/// A kinematic arm without dynamics: positions integrate the commanded velocities exactly,
/// q(t + dt) = q(t) + u·dt. For testing the controller and the planner in closed loop.
#[derive(Debug, Clone, PartialEq)]
pub struct IdealArm {
    q: Vec<f64>,
    held: HeldVelocity,
}

impl IdealArm {
    /// An arm at `q0` with these velocity limits (one per joint).
    pub fn new(q0: &[f64], velocity_limits: &[f64]) -> Self {
        assert_eq!(q0.len(), velocity_limits.len(), "one limit per joint");
        Self {
            q: q0.to_vec(),
            held: HeldVelocity::new(velocity_limits),
        }
    }

    /// Lets `dt_s` seconds pass at the commanded velocity.
    pub fn advance(&mut self, dt_s: f64) {
        for (q, u) in self.q.iter_mut().zip(self.held.get()) {
            *q += u * dt_s;
        }
    }

    /// The velocity being held.
    pub fn velocity(&self) -> &[f64] {
        self.held.get()
    }
}

impl Arm for IdealArm {
    fn dof(&self) -> usize {
        self.q.len()
    }

    fn joint_positions(&self) -> Vec<f64> {
        self.q.clone()
    }

    fn command(&mut self, u: &[f64]) -> Result<(), ArmError> {
        self.held.set(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_exactly() {
        let mut arm = IdealArm::new(&[0.0, 1.0], &[1.0, 1.0]);
        arm.command(&[0.5, -0.25]).unwrap();
        arm.advance(0.5);
        assert_eq!(arm.joint_positions(), vec![0.25, 0.875]);
    }

    #[test]
    fn refused_commands_stop_the_arm() {
        let mut arm = IdealArm::new(&[0.0, 0.0], &[1.0, 1.0]);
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
}
