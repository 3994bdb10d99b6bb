//! The loop's parts from a scenario, built once for either platform: the planner, the
//! controller over the CVR038 chain, the loop's timing, the drilling frame and where the path
//! starts.

use nalgebra::Isometry3;

use crate::contact::ContactParams;
use crate::control::{ControlError, Controller, ToolGoal};
use crate::kinematics::{KinematicsError, SerialChain, poses};
use crate::planner::{Planner, PlannerError};
use crate::scenario::Drilling;
use crate::session::{SessionTiming, reach};

/// Controller ticks allowed for bringing the burr to the start of the path on an ideal arm
/// (ample: from the home pose it converges well within this).
const REACH_TICKS: usize = 3000;

/// Why the loop could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoopSetupError {
    /// The planner's parameters.
    #[error("planner")]
    Planner(#[from] PlannerError),
    /// The scenario's `[method]` does not compose.
    #[error("method")]
    Method(#[from] crate::scenario::MethodConfigError),
    /// The controller's parameters.
    #[error("controller")]
    Controller(#[from] ControlError),
    /// The arm's kinematics refused a joint vector.
    #[error("kinematics")]
    Kinematics(#[from] KinematicsError),
    /// The arm cannot reach the start of the path.
    #[error("the arm cannot reach the start of the path ({error_um:.1} µm short)")]
    Unreachable {
        /// What was left of the distance, µm.
        error_um: f64,
    },
}

/// Everything the closed loop needs besides a platform and an estimator.
#[derive(Debug, Clone)]
pub struct LoopParts {
    /// The trajectory planner, fresh (tick 0).
    pub planner: Planner,
    /// The task-space controller over the arm's chain.
    pub controller: Controller,
    /// Estimation rate and time limit.
    pub timing: SessionTiming,
    /// The drilling frame in the arm's base frame.
    pub drilling_frame: Isometry3<f64>,
    /// How the force sensor's stream is read (methods that read force).
    pub contact: ContactParams,
}

impl LoopParts {
    /// The parts for a scenario's drilling sections with the drilling frame at
    /// `drilling_frame` (base frame): the simulator puts it over the drawn egg, the real
    /// backend takes it from `[backend.real] circle_centre_mm`. The time limit is the
    /// backend's.
    pub fn new(
        scenario: &Drilling,
        drilling_frame: Isometry3<f64>,
    ) -> Result<Self, LoopSetupError> {
        let params = scenario.planner.params(scenario.method.rules()?)?;
        let controller = Controller::new(
            SerialChain::cvr038(),
            scenario.controller.clone(),
            params.period_s,
        )?;
        let planner = Planner::new(params, scenario.planner.start_z_m())?;
        Ok(Self {
            planner,
            controller,
            timing: SessionTiming {
                perception_hz: scenario.perception.perception_hz,
                latency_s: scenario.perception.latency_ms * 1e-3,
                max_time_s: scenario.max_time_s,
            },
            drilling_frame,
            contact: ContactParams {
                tool_weight_n: scenario.tool_weight_n,
                ..ContactParams::default()
            },
        })
    }

    /// The arm's chain.
    pub fn chain(&self) -> &SerialChain {
        self.controller.chain()
    }

    /// Where the burr starts: the planner's first target, base frame.
    pub fn start_goal(&self) -> ToolGoal {
        ToolGoal::from_target(&self.drilling_frame, &self.planner.target())
    }

    /// Joints that put the burr at the start of the path with the drill along its axis,
    /// reached from the home pose on an ideal arm (what the operator jogs the arm to).
    pub fn start_pose(&self) -> Result<Vec<f64>, LoopSetupError> {
        let goal = self.start_goal();
        let home = poses::radians(poses::HOME_DEG);
        let (q, error) = reach(
            &self.controller,
            &home,
            goal.position_m,
            goal.axis,
            REACH_TICKS,
        );
        if error > 1e-6 {
            return Err(LoopSetupError::Unreachable {
                error_um: error * 1e6,
            });
        }
        Ok(q)
    }

    /// How far the burr at joints `q` is from the start of the path, metres.
    pub fn distance_from_start(&self, q: &[f64]) -> Result<f64, KinematicsError> {
        let burr = self.chain().forward(q)?.translation.vector;
        Ok((burr - self.start_goal().position_m).norm())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    fn over_home() -> Isometry3<f64> {
        let home = SerialChain::cvr038()
            .forward(&poses::radians(poses::HOME_DEG))
            .unwrap();
        // 5 mm below the burr at home: the start point (8 mm out on the circle) is nearby.
        Isometry3::from_parts(
            Translation3::from(home.translation.vector - nalgebra::Vector3::z() * 5e-3),
            nalgebra::UnitQuaternion::identity(),
        )
    }

    #[test]
    fn the_start_pose_puts_the_burr_on_the_start_of_the_path() {
        let scenario = Drilling::paper(1234.0, Some(1.2));
        let parts = LoopParts::new(&scenario, over_home()).unwrap();
        assert_eq!(parts.planner.ticks(), 0);
        assert_eq!(parts.timing.max_time_s, 1234.0);
        assert_eq!(parts.contact.tool_weight_n, Some(1.2));
        let q = parts.start_pose().unwrap();
        assert!(parts.distance_from_start(&q).unwrap() < 1e-6);
        let home = poses::radians(poses::HOME_DEG);
        assert!(parts.distance_from_start(&home).unwrap() > 1e-3);
    }

    #[test]
    fn a_start_out_of_reach_is_named() {
        let scenario = Drilling::paper(3600.0, None);
        let far = Isometry3::translation(2.0, 0.0, 0.0);
        let parts = LoopParts::new(&scenario, far).unwrap();
        let e = parts.start_pose().unwrap_err();
        assert!(
            matches!(e, LoopSetupError::Unreachable { error_um } if error_um > 1e5),
            "{e}"
        );
    }

    #[test]
    fn bad_parameters_keep_their_type_and_cause() {
        let mut scenario = Drilling::paper(3600.0, None);
        scenario.planner.n_points = 2;
        let e = LoopParts::new(&scenario, over_home()).unwrap_err();
        assert!(matches!(e, LoopSetupError::Planner(_)), "{e:?}");
        let cause = std::error::Error::source(&e).unwrap().to_string();
        assert!(cause.contains("at least 3 points"), "{cause}");
        assert!(!e.to_string().contains(&cause), "the cause is printed once");
        // A method that does not compose keeps its field.
        scenario.planner.n_points = 30;
        scenario.method.preset = "stereo".into();
        let e = LoopParts::new(&scenario, over_home()).unwrap_err();
        assert!(
            matches!(&e, LoopSetupError::Method(m) if m.field == "method.preset"),
            "{e:?}"
        );
        let cause = std::error::Error::source(&e).unwrap().to_string();
        assert!(!e.to_string().contains(&cause), "the cause is printed once");
    }
}
