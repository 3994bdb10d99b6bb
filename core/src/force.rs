//! What a force/torque sensor between the arm's flange and the drill's handpiece reports.
//!
//! The wrench is the external load on the tool (the burr's contact with the specimen and the
//! handpiece's own weight), in the sensor frame: origin on the flange axis at the sensor, z
//! along the drill axis toward the burr (the tool frame's orientation). A platform without a
//! sensor reports no samples.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A force and a torque about the sensor's origin, sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, newtons.
    pub force_n: [f64; 3],
    /// Torque, newton metres.
    pub torque_n_m: [f64; 3],
}

impl Wrench {
    /// The wrench of `force_n` applied at `point_m` (both in the sensor frame), about the
    /// origin.
    pub fn of_force_at(force_n: Vector3<f64>, point_m: Vector3<f64>) -> Wrench {
        Wrench::new(force_n, point_m.cross(&force_n))
    }

    /// A wrench from its force and torque.
    pub fn new(force_n: Vector3<f64>, torque_n_m: Vector3<f64>) -> Wrench {
        Wrench {
            force_n: force_n.into(),
            torque_n_m: torque_n_m.into(),
        }
    }

    /// The force, newtons.
    pub fn force(&self) -> Vector3<f64> {
        self.force_n.into()
    }

    /// The torque, newton metres.
    pub fn torque(&self) -> Vector3<f64> {
        self.torque_n_m.into()
    }

    /// The sum of two wrenches about the same origin.
    pub fn plus(&self, other: &Wrench) -> Wrench {
        Wrench::new(self.force() + other.force(), self.torque() + other.torque())
    }
}

/// One filtered, quantised sample as the sensor outputs it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForceSample {
    /// Platform time of the sample, seconds.
    pub time_s: f64,
    /// The reading, sensor frame.
    pub wrench: Wrench,
}

/// A stream of samples from a real sensor's client, for a platform to put into its
/// observations.
///
/// # Implementation
/// `take` returns the samples received since the last call, oldest first, stamped in
/// platform time; once the stream has failed (lost or stale records, a sensor fault, a dead
/// link) it returns that failure on every call.
pub trait ForceSource: Send {
    /// The samples since the last call.
    fn take(&mut self) -> Result<Vec<ForceSample>, Box<dyn std::error::Error + Send + Sync>>;
}

/// How a trial loaded the tool, for the trial report: the true contact (what a perfect sensor
/// without the handpiece's weight would show) and what the sensor made of it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ForceSummary {
    /// Largest contact force along the drill axis (the thrust), mN.
    pub max_thrust_mn: f64,
    /// Largest cutting (tangential) force of the spinning burr, mN.
    pub max_cutting_mn: f64,
    /// Largest distance by which the commanded burr ran ahead of where the material let it
    /// be (arm, handpiece and shell compliance), µm.
    pub max_lag_um: f64,
    /// Largest deflection of the shell under the burr, µm.
    pub max_shell_deflection_um: f64,
    /// Largest wear at one place of the membrane, µm.
    pub max_membrane_wear_um: f64,
    /// Samples the sensor produced.
    pub samples: u64,
    /// Largest change of the sensed force from its first sample (bias, weight and all), mN.
    pub max_sensed_change_mn: f64,
    /// Breakthroughs the method's detector reported ([`crate::breakthrough`]; 0 for a method
    /// that reads no force, and in results written before it existed).
    #[serde(default)]
    pub breakthroughs_detected: u32,
}
/// A completion read from the force of one pass over a point
/// ([`crate::force_window::PassWindow`]), with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceEstimate {
    /// Completion in [0, 1].
    pub completion: f64,
    /// Its standard deviation (> 0).
    pub std: f64,
}
