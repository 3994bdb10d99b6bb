//! What a recorder of one trial takes from the trial (`src/trial.rs`): the trait that the rerun
//! recording (`src/record.rs`, the `rerun` feature) implements, and where it goes.

use std::path::Path;

use trepan_core::kinematics::SerialChain;
use trepan_core::outcome::TrialReport;
use trepan_core::session::{CompletionEstimator, Observer};
use trepan_core::spline::SplineKind;
use trepan_sim::platform::SimPlatform;

/// Where `trepan trial --save FILE` / `--spawn` sends a recording.
pub enum Sink<'a> {
    /// An .rrd file.
    File(&'a Path),
    /// A viewer started for it (needs the `rerun` viewer on PATH).
    Spawn,
}

/// What a recorder of one trial takes from `run_trial` (`src/trial.rs`): the rerun recording of
/// `src/record.rs`, built with the `rerun` feature. Logging must not change the trial: the
/// observer only reads the ticks and the estimator passes the estimates through unchanged.
pub trait TrialLog {
    /// What stays for the whole trial: the arm's geometry from `urdf`, the drilling frame and
    /// its circle of `radius_m`.
    fn log_setup(
        &self,
        urdf: &str,
        drilling_frame: &nalgebra::Isometry3<f64>,
        radius_m: f64,
    ) -> anyhow::Result<()>;
    /// An observer that logs the loop's ticks: the circle of `radius_m`, the planner's spline
    /// of `kind`, the arm of `chain`.
    fn observer(
        &self,
        radius_m: f64,
        kind: SplineKind,
        chain: SerialChain,
    ) -> Box<dyn Observer + '_>;
    /// `inner`, also logging each camera frame and what `inner` saw.
    fn estimator<'a>(
        &'a self,
        inner: Box<dyn CompletionEstimator + 'a>,
    ) -> Box<dyn CompletionEstimator + 'a>;
    /// The band's removed voxels, every `stride`-th.
    fn log_band(&self, platform: &SimPlatform, stride: usize) -> anyhow::Result<()>;
    /// The trial's outcome.
    fn log_outcome(&self, report: &TrialReport) -> anyhow::Result<()>;
    /// Flushes and closes the recording.
    fn close(self: Box<Self>) -> anyhow::Result<()>;
}
