//! How a trial ended, as the judge says it.

use serde::{Deserialize, Serialize};

/// Success or failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The patch lifts out and the membrane is intact.
    Success,
    /// Anything else.
    Failure,
}

/// Why a trial failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The burr broke the membrane (too deep, or rubbing one place too long).
    MembraneRuptured,
    /// Drilling stopped with shell left somewhere along the circle: the patch stays.
    PatchNotRemovable,
    /// The stop rule never held within the time limit.
    Timeout,
    /// The trial could not run (a fault in the loop, the physics or the estimator).
    Error,
}

impl Cause {
    /// The name used in results files.
    pub fn name(self) -> &'static str {
        match self {
            Cause::MembraneRuptured => "membrane_ruptured",
            Cause::PatchNotRemovable => "patch_not_removable",
            Cause::Timeout => "timeout",
            Cause::Error => "error",
        }
    }
}
