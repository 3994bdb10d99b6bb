//! The scenario file: typed TOML, validated after parsing.
//!
//! A scenario says which platform runs (`[backend]`), the planner's path (`[planner]`), the
//! method that lowers it (`[method]`: a preset and what differs from it),
//! which specimen is drilled (`[specimen]`: an egg drawn from `[egg]`, or a mouse skull from
//! `[skull]`), how completion is estimated (`[perception]`) and how many
//! trials run from which seed (`[trials]`). Fields carry their unit in their name
//! (`radius_mm`); [`PlannerConfig::params`] and friends convert to SI for the code.
//!
//! Loading never half-succeeds: [`Scenario::load`] returns a [`Scenario`] whose every field has
//! been checked, or a [`ScenarioError`] that names the file, the field path (`planner.radius_mm`)
//! and, where the TOML gives it, the line and column. Path fields are resolved relative to the
//! directory of the scenario file.
//!
//! The commented default scenario is `scenarios/paper-egg.toml`, the paper's experiment; it is
//! embedded here as [`DEFAULT_SCENARIO_TOML`].
//!
//! A file may extend another (`extends = "paper-egg.toml"`) and say only what differs
//! ([`ScenarioFiles`]).
//!
//! The rooms: the sections' types ([`sections`]), the specimen's ([`specimen`]), the real
//! backend's settings ([`real`]), the
//! checks of values and relations (`validate`) and the errors with their file locations
//! ([`error`]).

mod error;
mod layers;
pub mod method;
pub mod real;
pub mod sections;
pub mod specimen;
#[cfg(test)]
mod tests;
mod validate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::control::ControllerConfig;

pub use error::{FieldProblem, Location, ScenarioError};
pub use layers::{EXTENDS, ExtendsProblem, ScenarioFiles};
pub use method::{MethodConfig, MethodConfigError};
pub use real::{NetFtSensorConfig, RealCameraConfig, RealConfig, TransportKind};
pub use sections::{
    CameraConfig, Dist, EggConfig, ForceSensorConfig, PerceptionConfig, PerceptionKind,
    PlannerConfig, SimConfig, TrialsConfig,
};

pub use specimen::{SkullConfig, SpecimenConfig, SpecimenKind};

use error::{backticked, join};

/// The commented default scenario (the paper's 20-egg experiment), as TOML text.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../../scenarios/paper-egg.toml");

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
        let origin = files.layers[0].path.clone();
        let invalid = |mut problems: Vec<FieldProblem>| {
            for p in problems.iter_mut().filter(|p| p.location.is_none()) {
                let (file, location) = files.locate(&p.field);
                p.location = location;
                p.file = (file != origin).then_some(file);
            }
            // File order, the scenario's own file first; problems with fields no file sets
            // (defaults) last.
            problems.sort_by_key(|p| {
                p.location.map_or((usize::MAX, 0, 0), |l| {
                    let file = p.file.as_deref().map_or(0, |f| files.rank(f));
                    (file, l.line, l.column)
                })
            });
            ScenarioError::Invalid {
                path: origin.clone(),
                problems,
            }
        };

        let document = toml::Value::Table(files.merged.clone());
        let mut scenario: Scenario = serde_path_to_error::deserialize(document).map_err(|e| {
            let mut field = e.path().to_string();
            if field == "." {
                field.clear();
            }
            let message = e.into_inner().message().trim().to_owned();
            // serde names a missing field only in its message; put it in the path. An unknown
            // field is located at its own line, the path still naming its table.
            let mut place = field.clone();
            if let Some(name) = backticked(&message, "missing field `") {
                field = join(&field, name);
                place = field.clone();
            } else if let Some(name) = backticked(&message, "unknown field `") {
                place = join(&field, name);
            }
            let (file, location) = files.locate(&place);
            invalid(vec![FieldProblem {
                field,
                message,
                location,
                file: (file != origin).then_some(file),
            }])
        })?;

        let problems = scenario.validate();
        if !problems.is_empty() {
            return Err(invalid(problems));
        }
        let resolve = |path: &mut PathBuf, field: &str| {
            if path.is_relative() {
                *path = files.dir_of(field).join(&*path);
            }
        };
        if let Some(model) = &mut scenario.perception.model {
            resolve(model, "perception.model");
        }
        if let Some(model) = &mut scenario.perception.force_model {
            resolve(model, "perception.force_model");
        }
        if let Backend::Real(real) = &mut scenario.backend
            && let RealCameraConfig::Folder { path, .. } = &mut real.camera
        {
            resolve(path, "backend.real.camera.path");
        }
        Ok(scenario)
    }

    /// The settings of scenario text without its comments and layout: the TOML document
    /// written back canonically (tables and keys in sorted order). Two files with the same
    /// settings give the same text; `None` if the text is not TOML. For a file that extends
    /// others, [`ScenarioFiles::settings_text`] gives the whole chain's.
    pub fn settings_text(text: &str) -> Option<String> {
        let table: toml::Table = text.parse().ok()?;
        toml::to_string(&table).ok()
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
            Backend::Sim => self.sim.max_time_min * 60.0,
            Backend::Real(real) => real.max_time_min * 60.0,
        }
    }

    /// The weight hung on the force sensor, newtons, where the scenario knows it: the
    /// simulator's handpiece (`[sim.force_sensor] handpiece_mass_g`, what a scale would say
    /// of a real one); the real backend has no force sensor yet.
    pub fn tool_weight_n(&self) -> Option<f64> {
        match &self.backend {
            Backend::Sim => Some(self.sim.force_sensor.handpiece_mass_g * 1e-3 * STANDARD_GRAVITY),
            Backend::Real(_) => None,
        }
    }
}

/// Standard gravity, m/s² (the simulated sensor's weight uses the same).
pub const STANDARD_GRAVITY: f64 = 9.80665;
