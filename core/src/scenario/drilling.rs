//! What the drilling loop reads of a scenario, whichever platform runs it.

use crate::control::ControllerConfig;
use crate::scenario::{CameraConfig, MethodConfig, PerceptionConfig, PlannerConfig, paper_section};

/// The drilling loop's sections of a scenario and the session's limits, which the backend
/// sets: the simulator from `[sim]`, the real arm from `[backend.real]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Drilling {
    /// `[planner]`.
    pub planner: PlannerConfig,
    /// `[method]`.
    pub method: MethodConfig,
    /// `[controller]`.
    pub controller: ControllerConfig,
    /// `[perception]`.
    pub perception: PerceptionConfig,
    /// `[camera]`: where the camera looks from. The simulator renders through it; the real
    /// backend starts from its placement and takes the image size from its frames.
    pub camera: CameraConfig,
    /// The backend's time limit for one session, seconds.
    pub max_time_s: f64,
    /// The weight hung on the force sensor, newtons, where the backend knows it.
    pub tool_weight_n: Option<f64>,
}

impl Drilling {
    /// The paper scenario's drilling sections as its file gives them (relative paths
    /// unresolved), with the backend's limits given.
    pub fn paper(max_time_s: f64, tool_weight_n: Option<f64>) -> Self {
        const TESTED: &str = "the paper scenario has the section (tested)";
        Self {
            planner: paper_section("planner").expect(TESTED),
            method: paper_section("method").unwrap_or_default(),
            controller: paper_section("controller").unwrap_or_default(),
            perception: paper_section("perception").expect(TESTED),
            camera: paper_section("camera").unwrap_or_default(),
            max_time_s,
            tool_weight_n,
        }
    }
}
