//! The force-sensing stage: the sensor's samples become the planner's inputs. Each sample is
//! tared into a thrust reading with where the path was at its time; a breakthrough in that
//! force, and the force window of each pass (read by the force estimator), follow from it. Each
//! input goes to the planner as it arises, in sample order: a window's depth is read under the
//! surface that the thrust readings before it updated.

use std::collections::VecDeque;

use nalgebra::UnitQuaternion;

use crate::breakthrough::{BreakthroughDetector, BreakthroughParams};
use crate::circle::Circle;
use crate::contact::{ContactParams, ThrustMonitor};
use crate::force_window::{LabelledWindow, PassWindows};
use crate::planner::{Planner, PlannerInput};
use crate::session::{ForceEstimator, Observation, SessionError};

/// Where the path and the tool were at one tick, for the force samples taken during it.
#[derive(Debug, Clone, Copy)]
pub(super) struct PathRecord {
    pub time_s: f64,
    pub angle_rad: f64,
    pub z_m: f64,
    pub lap: u64,
    /// The tool's (the force sensor's) orientation in the arm's base frame.
    pub tool: UnitQuaternion<f64>,
}

/// The stage, for a method that reads force.
pub(super) struct ForceSensing<'a> {
    thrust: ThrustMonitor,
    breakthrough: BreakthroughDetector,
    /// When breakthroughs were detected.
    breakthroughs_s: Vec<f64>,
    windows: PassWindows,
    /// The windows so far, labelled with the truth where the platform gives it.
    pass_windows: Vec<LabelledWindow>,
    /// Reads a point's completion from its window (optional).
    estimator: Option<&'a mut dyn ForceEstimator>,
    /// Where the path and the tool were at the ticks since the last observation.
    path: VecDeque<PathRecord>,
}

impl<'a> ForceSensing<'a> {
    /// For the points of `circle`, the sensor read as `contact` says.
    pub fn new(contact: ContactParams, circle: Circle) -> Self {
        Self {
            thrust: ThrustMonitor::new(contact),
            breakthrough: BreakthroughDetector::new(BreakthroughParams::default()),
            breakthroughs_s: Vec::new(),
            windows: PassWindows::new(circle),
            pass_windows: Vec::new(),
            estimator: None,
            path: VecDeque::new(),
        }
    }

    /// Reads each pass's window with `estimator`.
    pub fn set_estimator(&mut self, estimator: &'a mut dyn ForceEstimator) {
        self.estimator = Some(estimator);
    }

    /// Notes where the path and the tool are at a tick.
    pub fn record(&mut self, at: PathRecord) {
        self.path.push_back(at);
    }

    /// When breakthroughs were detected, seconds.
    pub fn breakthroughs_s(&self) -> &[f64] {
        &self.breakthroughs_s
    }

    /// The windows so far.
    pub fn pass_windows(&self) -> &[LabelledWindow] {
        &self.pass_windows
    }

    /// Turns the observation's force samples into the planner's inputs; `truth` (the
    /// platform's, beside the observation) labels the windows.
    pub fn take(
        &mut self,
        observation: &Observation,
        truth: Option<&[f64]>,
        planner: &mut Planner,
    ) -> Result<(), SessionError> {
        if observation.force.is_empty() && self.thrust.tare().is_none() && observation.time_s > 1.0
        {
            return Err(SessionError::NoForce(planner.params().method.name));
        }
        for sample in &observation.force {
            // The path's place at the last tick that began at or before the sample.
            while self.path.len() > 1 && self.path[1].time_s <= sample.time_s {
                self.path.pop_front();
            }
            let Some(&PathRecord {
                angle_rad: angle,
                z_m: z,
                lap,
                tool,
                ..
            }) = self.path.front()
            else {
                continue;
            };
            let Some(reading) = self.thrust.push(sample, &tool) else {
                continue;
            };
            let thrust = PlannerInput::Thrust {
                angle_rad: angle,
                z_m: z,
                lap,
                reading: &reading,
            };
            planner.take(thrust).map_err(SessionError::Plan)?;
            if let Some(found) = self.breakthrough.push(&reading) {
                self.breakthroughs_s.push(found.time_s);
                let breakthrough = PlannerInput::Breakthrough { angle_rad: angle };
                planner.take(breakthrough).map_err(SessionError::Plan)?;
            }
            let depth = planner.depth_under_surface(angle, z);
            if let Some(window) = self.windows.push(&reading, angle, depth) {
                if let Some(estimator) = self.estimator.as_mut() {
                    let read = estimator
                        .estimate(&window)
                        .map_err(SessionError::Estimate)?;
                    let read = PlannerInput::ForceReading {
                        point: window.point,
                        read,
                    };
                    planner.take(read).map_err(SessionError::Plan)?;
                }
                let truth = truth.and_then(|t| t.get(window.point).copied());
                self.pass_windows.push(LabelledWindow { window, truth });
            }
        }
        Ok(())
    }
}
