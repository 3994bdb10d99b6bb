//! The scenario file's machinery and the drilling loop's sections: typed TOML, validated
//! after parsing.
//!
//! A scenario says which platform runs (`[backend]`), the planner's path (`[planner]`), the
//! method that lowers it (`[method]`: a preset and what differs from it), how completion is
//! estimated (`[perception]`, `[camera]`) and how many trials run from which seed
//! (`[trials]`); the backends add their own sections (the simulator's `[sim]`, `[egg]`,
//! `[specimen]`, `[skull]` in trepan-sim; the real arm's `[backend.real]` in trepan-hw), and the
//! binary composes them into one scenario type ([`Settings`]). Fields carry their unit in their
//! name (`radius_mm`); [`PlannerConfig::params`] and friends convert to SI for the code.
//!
//! Loading never half-succeeds: [`ScenarioFiles::typed`] returns settings whose every field has
//! been checked, or a [`ScenarioError`] that names the file, the field path (`planner.radius_mm`)
//! and, where the TOML gives it, the line and column. Every section checks itself beside its
//! type through one [`Validator`].
//!
//! A file may extend another (`extends = "paper-egg.toml"`) and say only what differs
//! ([`ScenarioFiles`]). The commented default scenario is `scenarios/paper-egg.toml`, the
//! paper's experiment; it is embedded here as [`DEFAULT_SCENARIO_TOML`].
//!
//! The rooms: the sections' types ([`sections`], [`method`]), what the drilling loop reads of
//! them ([`Drilling`]), the checks (`validate`), files that extend each other (`layers`) and
//! the errors with their file locations (`error`).

mod drilling;
mod error;
mod layers;
pub mod method;
pub mod sections;
mod validate;

use std::path::PathBuf;

use serde::de::DeserializeOwned;

pub use drilling::Drilling;
pub use error::{FieldProblem, Location, ScenarioError};
pub use layers::{EXTENDS, ExtendsProblem, ScenarioFiles};
pub use method::{MethodConfig, MethodConfigError};
pub use sections::{
    CameraConfig, Dist, PerceptionConfig, PerceptionKind, PlannerConfig, TrialsConfig,
};
pub use validate::{Range, Validator};

use error::{backticked, join};

/// The commented default scenario (the paper's 20-egg experiment), as TOML text.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../../scenarios/paper-egg.toml");

/// A section of the paper scenario ([`DEFAULT_SCENARIO_TOML`]), typed, its relative paths as
/// the file writes them; `None` where the file leaves the section out (its default applies).
///
/// # Panics
/// If the section does not type as `T` (the embedded file is tested).
pub fn paper_section<T: DeserializeOwned>(name: &str) -> Option<T> {
    // Parsed once: every left-out `[egg]` and each paper test fixture reads a section of it.
    static PAPER: std::sync::LazyLock<toml::Table> = std::sync::LazyLock::new(|| {
        DEFAULT_SCENARIO_TOML
            .parse()
            .expect("the embedded default scenario is TOML")
    });
    let section = PAPER.get(name)?.clone();
    Some(
        section
            .try_into()
            .unwrap_or_else(|e| panic!("the paper scenario's [{name}]: {e}")),
    )
}

/// The settings a chain of scenario files types into: the whole scenario of a program, each
/// section checking itself.
pub trait Settings: DeserializeOwned {
    /// Every value and relation check; the problems found (empty when valid), each naming its
    /// dotted field.
    fn problems(&self) -> Vec<FieldProblem>;

    /// Each relative path field, with its dotted name, for resolving against the directory
    /// of the file that set it. None by default.
    fn path_fields(&mut self) -> Vec<(&mut PathBuf, &'static str)> {
        Vec::new()
    }
}

impl ScenarioFiles {
    /// Types and validates the merged settings of a chain of files. Each relative path is
    /// resolved against the directory of the file that set it.
    pub fn typed<T: Settings>(&self) -> Result<T, ScenarioError> {
        let files = self;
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
        let mut scenario: T = serde_path_to_error::deserialize(document).map_err(|e| {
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

        let problems = scenario.problems();
        if !problems.is_empty() {
            return Err(invalid(problems));
        }
        for (path, field) in scenario.path_fields() {
            if path.is_relative() {
                *path = files.dir_of(field).join(&*path);
            }
        }
        Ok(scenario)
    }
}

/// Scenario text without its comments and layout: the TOML document written back canonically
/// (tables and keys in sorted order). Two files with the same settings give the same text;
/// `None` if the text is not TOML. For a file that extends others,
/// [`ScenarioFiles::settings_text`] gives the whole chain's.
pub fn settings_text(text: &str) -> Option<String> {
    let table: toml::Table = text.parse().ok()?;
    toml::to_string(&table).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_text_ignores_comments_and_layout() {
        let plain = settings_text(DEFAULT_SCENARIO_TOML).unwrap();
        let commented = format!("# Another comment.\n\n{DEFAULT_SCENARIO_TOML}");
        assert_eq!(settings_text(&commented).unwrap(), plain);
        let changed = DEFAULT_SCENARIO_TOML.replacen("v0_um_per_s = 6.0", "v0_um_per_s = 6.5", 1);
        assert_ne!(changed, DEFAULT_SCENARIO_TOML);
        assert_ne!(settings_text(&changed).unwrap(), plain);
        assert!(settings_text("[planner").is_none());
    }

    #[test]
    fn the_paper_sections_type() {
        let planner: PlannerConfig = paper_section("planner").unwrap();
        assert_eq!(planner.radius_mm, 8.0);
        assert!(paper_section::<PlannerConfig>("no_such_section").is_none());
    }
}
