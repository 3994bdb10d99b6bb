//! The scenario file as the binary reads it: the drilling loop's sections (trepan-core), the
//! simulator's (trepan-sim) and the real arm's (trepan-hw), composed into one [`Scenario`]
//! with the backend chosen by `[backend] kind`.
//!
//! Loading never half-succeeds: [`Scenario::load`] returns a [`Scenario`] whose every field has
//! been checked (each section by its own crate's checks), or a [`ScenarioError`] that names the
//! file, the field path (`planner.radius_mm`) and, where the TOML gives it, the line and
//! column. Path fields are resolved relative to the directory of the file that set them; a
//! file may extend another ([`ScenarioFiles`]).

mod validate;

#[cfg(test)]
mod extends_tests;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use trepan_core::control::ControllerConfig;
use trepan_core::scenario::{
    CameraConfig, DEFAULT_SCENARIO_TOML, Drilling, FieldProblem, MethodConfig, PerceptionConfig,
    PlannerConfig, ScenarioError, ScenarioFiles, Settings, TrialsConfig,
};
use trepan_hw::settings::{RealCameraConfig, RealConfig};
use trepan_sim::settings::{EggConfig, SimConfig, SimScenario, SkullConfig, SpecimenConfig};

/// A complete, validated scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free text: what this scenario is for.
    #[serde(default)]
    pub description: String,
    /// Which platform runs the trials.
    pub backend: Backend,
    /// The trajectory planner.
    pub planner: PlannerConfig,
    /// The drilling method (the paper's when the section is left out).
    #[serde(default)]
    pub method: MethodConfig,
    /// The distributions eggs are drawn from (used by the simulator; the paper's eggs when
    /// the section is left out).
    #[serde(default)]
    pub egg: EggConfig,
    /// Which specimen the simulator drills (an egg when the section is left out).
    #[serde(default, skip_serializing_if = "SpecimenConfig::is_egg")]
    pub specimen: SpecimenConfig,
    /// The distributions mouse skulls are drawn from, for `specimen.kind = "mouse_skull"`
    /// (an adult C57BL/6 when left out: [`SkullConfig::default`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skull: Option<SkullConfig>,
    /// The task-space controller (defaults when the section is left out).
    #[serde(default)]
    pub controller: ControllerConfig,
    /// How completion is estimated.
    pub perception: PerceptionConfig,
    /// The simulator (defaults when the section is left out).
    #[serde(default)]
    pub sim: SimConfig,
    /// The camera above the egg (defaults when the section is left out).
    #[serde(default)]
    pub camera: CameraConfig,
    /// How many trials, from which seed.
    pub trials: TrialsConfig,
}

/// `[backend]`: which platform runs. In the file, `kind = "sim"`, or `kind = "real"` with its
/// `[backend.real]` table; a real backend without its table, or a simulator with one, is an
/// error when the file is read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "BackendTable", into = "BackendTable")]
pub enum Backend {
    /// The simulated arm, egg and camera.
    Sim,
    /// The real COBOTTA over b-CAP and a real camera.
    Real(Box<RealConfig>),
}

impl Backend {
    /// The name of the kind in the scenario file.
    pub fn name(&self) -> &'static str {
        match self {
            Backend::Sim => "sim",
            Backend::Real(_) => "real",
        }
    }

    /// The real backend's settings, if this is the real backend.
    pub fn real(&self) -> Option<&RealConfig> {
        match self {
            Backend::Sim => None,
            Backend::Real(real) => Some(real),
        }
    }
}

/// `[backend]` as written in the file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BackendTable {
    kind: BackendKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    real: Option<RealConfig>,
}

/// `[backend] kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum BackendKind {
    Sim,
    Real,
}

impl TryFrom<BackendTable> for Backend {
    type Error = String;

    fn try_from(table: BackendTable) -> Result<Self, String> {
        match (table.kind, table.real) {
            (BackendKind::Sim, None) => Ok(Backend::Sim),
            (BackendKind::Real, Some(real)) => Ok(Backend::Real(Box::new(real))),
            // serde's own words for a missing field, so that the field is named `backend.real`.
            (BackendKind::Real, None) => Err(
                "missing field `real`: kind = \"real\" needs a [backend.real] table (address, circle_centre_mm, depth_limit_mm, camera)".into(),
            ),
            (BackendKind::Sim, Some(_)) => Err(
                "a [backend.real] table is given but kind = \"sim\": set kind = \"real\" or remove the table".into(),
            ),
        }
    }
}

impl From<Backend> for BackendTable {
    fn from(backend: Backend) -> Self {
        match backend {
            Backend::Sim => BackendTable {
                kind: BackendKind::Sim,
                real: None,
            },
            Backend::Real(real) => BackendTable {
                kind: BackendKind::Real,
                real: Some(*real),
            },
        }
    }
}

impl Scenario {
    /// The skull's distributions: `[skull]`, or the adult C57BL/6 default.
    pub fn skull_config(&self) -> SkullConfig {
        self.skull.unwrap_or_default()
    }

    /// Reads, parses and validates a scenario file and the files it extends.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        Self::from_files(&ScenarioFiles::read(path.as_ref())?)
    }

    /// The default scenario: the paper's experiment, with paths relative to `base_dir`.
    pub fn default_with_base(base_dir: &Path) -> Self {
        Self::from_toml_str(
            DEFAULT_SCENARIO_TOML,
            Path::new("scenarios/paper-egg.toml"),
            base_dir,
        )
        .expect("the embedded default scenario is valid (tested)")
    }

    /// Parses and validates scenario text. `origin` names the text in errors; relative path
    /// fields (and the file it `extends`) are resolved against `base_dir`.
    pub fn from_toml_str(
        text: &str,
        origin: &Path,
        base_dir: &Path,
    ) -> Result<Self, ScenarioError> {
        Self::from_files(&ScenarioFiles::from_text(
            text.to_owned(),
            origin,
            base_dir,
        )?)
    }

    /// Types and validates the merged settings of a chain of files. Each relative path is
    /// resolved against the directory of the file that set it.
    pub fn from_files(files: &ScenarioFiles) -> Result<Self, ScenarioError> {
        files.typed()
    }

    /// The scenario with every default filled in and every path resolved, as TOML: what a
    /// chain of files amounts to (`trepan check --print-resolved`).
    pub fn resolved_toml(&self) -> String {
        let mut resolved = self.clone();
        if let Some(method) = self.method.resolved() {
            resolved.method = method;
        }
        toml::to_string(&resolved).expect("a scenario writes back as TOML")
    }

    /// The backend's time limit for one session, seconds: `[sim] max_time_min` in the
    /// simulator, `[backend.real] max_time_min` on the real arm.
    pub fn max_time_s(&self) -> f64 {
        match &self.backend {
            Backend::Sim => self.sim.max_time_s(),
            Backend::Real(real) => real.max_time_min * 60.0,
        }
    }

    /// The weight hung on the force sensor, newtons, where the scenario knows it: the
    /// simulator's handpiece (`[sim.force_sensor] handpiece_mass_g`, what a scale would say
    /// of a real one); the real backend has no force sensor weight yet.
    pub fn tool_weight_n(&self) -> Option<f64> {
        match &self.backend {
            Backend::Sim => Some(self.sim.tool_weight_n()),
            Backend::Real(_) => None,
        }
    }

    /// What the drilling loop reads, with the backend's limits.
    pub fn drilling(&self) -> Drilling {
        Drilling {
            planner: self.planner.clone(),
            method: self.method.clone(),
            controller: self.controller.clone(),
            perception: self.perception.clone(),
            camera: self.camera.clone(),
            max_time_s: self.max_time_s(),
            tool_weight_n: self.tool_weight_n(),
        }
    }

    /// The real arm's settings, for a scenario whose backend is `"real"`.
    pub fn real(&self) -> Result<&RealConfig, NotReal> {
        self.backend.real().ok_or(NotReal(self.backend.name()))
    }

    /// What a simulated trial reads.
    pub fn sim_scenario(&self) -> SimScenario {
        SimScenario {
            drilling: self.drilling(),
            sim: self.sim.clone(),
            egg: self.egg.clone(),
            specimen: self.specimen,
            skull: self.skull,
        }
    }
}

/// A scenario's backend is not the real arm, where a real run needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the scenario's backend is \"{0}\", not \"real\"")]
pub struct NotReal(pub &'static str);

impl Settings for Scenario {
    fn problems(&self) -> Vec<FieldProblem> {
        self.validate()
    }

    fn path_fields(&mut self) -> Vec<(&mut PathBuf, &'static str)> {
        let mut fields = Vec::new();
        if let Some(model) = &mut self.perception.model {
            fields.push((model, "perception.model"));
        }
        if let Some(model) = &mut self.perception.force_model {
            fields.push((model, "perception.force_model"));
        }
        if let Backend::Real(real) = &mut self.backend
            && let RealCameraConfig::Folder { path, .. } = &mut real.camera
        {
            fields.push((path, "backend.real.camera.path"));
        }
        fields
    }
}
