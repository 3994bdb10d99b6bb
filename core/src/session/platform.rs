//! What the loop runs on: a platform that owns an arm, knows the time, shows the estimator an
//! observation and lets one control period pass.

use nalgebra::Isometry3;

use crate::arm::{Arm, ArmError};
use crate::camera::Frame;
use crate::force::ForceSample;

/// What the platform shows the estimator at one instant: what real sensors give, never the
/// simulator's truth ([`Platform::truth`] is read beside it).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Platform time, seconds.
    pub time_s: f64,
    /// The camera image, when the platform has a camera feeding the estimator (its camera
    /// model is in the arm's base frame).
    pub frame: Option<Frame>,
    /// The drilling frame in the arm's base frame.
    pub drilling_frame: Isometry3<f64>,
    /// The force/torque sensor's samples since the previous observation, oldest first
    /// ([`crate::force`]); empty on a platform without a sensor.
    pub force: Vec<ForceSample>,
}

/// Why a platform could not go on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlatformError {
    /// The arm refused a command or lost its link.
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// The camera gave no image.
    #[error("camera")]
    Camera(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// The force/torque sensor's stream failed.
    #[error("force/torque sensor")]
    Force(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// Anything else the platform reports (physics blew up, …).
    #[error("{0}")]
    Other(String),
}

/// Something that owns an arm, knows the time, and lets time pass.
///
/// The drilling frame is not the platform's to say: it comes with the loop's set-up
/// ([`LoopParts`](crate::session::LoopParts)), and the platform is built around it.
///
/// # Implementation
/// - `tick(T)` advances the platform by one control period: the simulator steps its physics
///   and material removal; real hardware waits for the next cycle. The arm holds the last
///   command during the tick.
/// - `observe` must not change what the arm or the specimen do (it may render or capture);
///   its [`Observation::drilling_frame`] is the frame the platform was built around.
/// - `truth` must not change the platform; like `observe`, it reads the state the last tick
///   left.
/// - `halted` lets a simulator end a trial early once its outcome is decided (a ruptured
///   membrane) and real hardware stop on the operator's word or a fault.
pub trait Platform {
    /// The arm, to read and command it.
    fn arm(&mut self) -> &mut dyn Arm;
    /// Platform time, seconds since the trial started.
    fn time_s(&self) -> f64;
    /// What the estimator may look at now.
    fn observe(&mut self) -> Result<Observation, PlatformError>;
    /// Lets one control period pass.
    fn tick(&mut self, period_s: f64) -> Result<(), PlatformError>;
    /// Why the platform ended the trial, if it did.
    fn halted(&self) -> Option<String> {
        None
    }
    /// The evaluation probe: the exact completion at the planner's point angles now, where
    /// the platform knows it (a simulator; `None` on real hardware). The session reads it
    /// beside each observation for what it reports and labels, and shows it only to the
    /// estimators that evaluate ([`CompletionEstimator::see_truth`]).
    ///
    /// [`CompletionEstimator::see_truth`]: crate::session::CompletionEstimator::see_truth
    fn truth(&self) -> Option<Vec<f64>> {
        None
    }
}
