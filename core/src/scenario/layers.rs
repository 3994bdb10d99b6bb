//! Scenario files that extend each other.
//!
//! A file that says `extends = "paper-egg.toml"` (relative to its own directory) is laid over
//! that file, which may itself extend another. The merge is by table: a section or subsection
//! merges key by key, and any other value replaces the one it extends. A table that names a
//! different variant than the one it extends (another `kind`, or another `dist`) replaces it
//! whole, since the variants' fields differ. A file already in the chain (a cycle) and a file
//! that cannot be read are refused with the chain of files named.

use std::fmt;
use std::path::{Path, PathBuf};

use super::error::{FieldProblem, Location, ScenarioError, location_of};

/// The key that names the file a scenario extends.
pub const EXTENDS: &str = "extends";

/// Keys whose differing values make two tables different variants of one enum.
const VARIANT_TAGS: [&str; 2] = ["kind", "dist"];

/// One file of a chain: where it is, and what it says.
#[derive(Debug, Clone)]
pub(super) struct Layer {
    /// The file, as named (by the user, or joined from the file that extends it).
    pub(super) path: PathBuf,
    /// The directory its relative paths are relative to.
    pub(super) dir: PathBuf,
    /// Its text.
    pub(super) text: String,
    /// Its settings (`extends` among them; the merge leaves it out).
    pub(super) table: toml::Table,
}

/// A scenario's files, the most derived first, and their settings merged.
///
/// ```
/// use trepan_core::scenario::{DEFAULT_SCENARIO_TOML, FieldProblem, ScenarioFiles};
/// use trepan_core::scenario::{PlannerConfig, Settings, TrialsConfig};
///
/// // A program's settings: here two sections (the others are ignored).
/// #[derive(serde::Deserialize)]
/// struct Counted {
///     planner: PlannerConfig,
///     trials: TrialsConfig,
/// }
/// impl Settings for Counted {
///     fn problems(&self) -> Vec<FieldProblem> {
///         Vec::new()
///     }
/// }
///
/// let dir = tempfile::tempdir().unwrap();
/// std::fs::write(dir.path().join("paper-egg.toml"), DEFAULT_SCENARIO_TOML).unwrap();
/// let delta = "extends = \"paper-egg.toml\"\n\n[trials]\ncount = 100\n";
/// std::fs::write(dir.path().join("hundred.toml"), delta).unwrap();
///
/// let files = ScenarioFiles::read(&dir.path().join("hundred.toml")).unwrap();
/// assert_eq!(files.paths().count(), 2);
/// let scenario: Counted = files.typed().unwrap();
/// assert_eq!(scenario.trials.count, 100);
/// assert_eq!(scenario.planner.radius_mm, 8.0, "the rest is the paper's");
/// ```
#[derive(Debug, Clone)]
pub struct ScenarioFiles {
    /// Most derived first; the last extends nothing.
    pub(super) layers: Vec<Layer>,
    /// The settings of the whole chain, each file laid over the one it extends.
    pub(super) merged: toml::Table,
}

impl ScenarioFiles {
    /// Reads a scenario file and every file it extends.
    pub fn read(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_owned(),
            source,
        })?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_owned();
        Self::from_text(text, path, &dir)
    }

    /// Scenario text named `origin`, whose relative paths (`extends` among them) are relative
    /// to `dir`, and every file it extends.
    pub fn from_text(text: String, origin: &Path, dir: &Path) -> Result<Self, ScenarioError> {
        let mut layers = vec![parse_layer(origin.to_owned(), dir.to_owned(), text)?];
        let mut seen = vec![identity(origin)];
        loop {
            let last = layers.last().expect("the chain starts with one file");
            let Some(parent) = extends_of(last)? else {
                break;
            };
            let chain = |also: &Path| {
                let mut files: Vec<PathBuf> = layers.iter().map(|l| l.path.clone()).collect();
                files.push(also.to_owned());
                files
            };
            let key = identity(&parent);
            if seen.contains(&key) {
                return Err(ScenarioError::Extends {
                    chain: chain(&parent),
                    problem: ExtendsProblem::Cycle,
                });
            }
            let text =
                std::fs::read_to_string(&parent).map_err(|source| ScenarioError::Extends {
                    chain: chain(&parent),
                    problem: ExtendsProblem::Unreadable(source),
                })?;
            let dir = parent.parent().unwrap_or(Path::new(".")).to_owned();
            layers.push(parse_layer(parent, dir, text)?);
            seen.push(key);
        }
        let mut merged = toml::Table::new();
        for layer in layers.iter().rev() {
            overlay(&mut merged, layer.table.clone());
        }
        Ok(ScenarioFiles { layers, merged })
    }

    /// The files of the chain, the most derived first.
    pub fn paths(&self) -> impl Iterator<Item = &Path> {
        self.layers.iter().map(|l| l.path.as_path())
    }

    /// Every file's bytes, the most derived first: what a fingerprint of the scenario hashes.
    pub fn bytes(&self) -> Vec<u8> {
        self.layers.iter().flat_map(|l| l.text.bytes()).collect()
    }

    /// The merged settings without comments, layout or `extends`: the TOML written back
    /// canonically (tables and keys in sorted order). Two chains with the same settings give
    /// the same text, whichever files they are spread over.
    pub fn settings_text(&self) -> String {
        toml::to_string(&self.merged).expect("a TOML table writes back as TOML")
    }

    /// The directory of the most derived file that sets `field` (dotted), against which a
    /// relative path in it is resolved.
    pub(super) fn dir_of(&self, field: &str) -> &Path {
        self.layers
            .iter()
            .find(|l| lookup(&l.table, field).is_some())
            .unwrap_or(&self.layers[0])
            .dir
            .as_path()
    }

    /// The file and place that set `field`, or its deepest enclosing table: of the files that
    /// hold the longest part of the path, the most derived.
    pub(super) fn locate(&self, field: &str) -> (PathBuf, Option<Location>) {
        let mut best: Option<(usize, &Layer, Location)> = None;
        for layer in &self.layers {
            if let Some((depth, location)) = locate_in(&layer.text, field)
                && best.as_ref().is_none_or(|(d, _, _)| depth > *d)
            {
                best = Some((depth, layer, location));
            }
        }
        match best {
            Some((_, layer, location)) => (layer.path.clone(), Some(location)),
            None => (self.layers[0].path.clone(), None),
        }
    }

    /// The position of a file in the chain (0: the scenario's own file), for ordering
    /// problems.
    pub(super) fn rank(&self, path: &Path) -> usize {
        self.layers
            .iter()
            .position(|l| l.path == path)
            .unwrap_or(usize::MAX)
    }
}

/// Why a chain of scenario files could not be read.
#[derive(Debug)]
#[non_exhaustive]
pub enum ExtendsProblem {
    /// The last file is already in the chain.
    Cycle,
    /// The last file cannot be read.
    Unreadable(std::io::Error),
}

impl fmt::Display for ExtendsProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExtendsProblem::Cycle => write!(f, "the last file is already in the chain (a cycle)"),
            ExtendsProblem::Unreadable(e) => write!(f, "the last file cannot be read: {e}"),
        }
    }
}

fn parse_layer(path: PathBuf, dir: PathBuf, text: String) -> Result<Layer, ScenarioError> {
    if let Err(e) = toml::de::DeTable::parse(&text) {
        return Err(ScenarioError::Syntax {
            location: e.span().map(|s| location_of(&text, s.start)),
            message: e.message().trim().to_owned(),
            path,
        });
    }
    let table = text
        .parse()
        .expect("text that parses as a document parses as a table");
    Ok(Layer {
        path,
        dir,
        text,
        table,
    })
}

/// The file `layer` extends, joined to its directory.
fn extends_of(layer: &Layer) -> Result<Option<PathBuf>, ScenarioError> {
    let Some(value) = layer.table.get(EXTENDS) else {
        return Ok(None);
    };
    match value.as_str() {
        Some(name) if !name.is_empty() => Ok(Some(layer.dir.join(name))),
        _ => Err(ScenarioError::Invalid {
            path: layer.path.clone(),
            problems: vec![FieldProblem {
                field: EXTENDS.into(),
                message: "must be the path of a scenario file (a non-empty string)".into(),
                location: locate_in(&layer.text, EXTENDS).map(|(_, l)| l),
                file: None,
            }],
        }),
    }
}

/// What makes two names of a file the same file: its canonical path where it exists.
fn identity(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_owned())
}

/// Lays `over` on `base`: tables of the same variant merge key by key, anything else replaces.
fn overlay(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        if key == EXTENDS {
            continue;
        }
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(below)), toml::Value::Table(above))
                if same_variant(below, &above) =>
            {
                overlay(below, above)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

fn same_variant(below: &toml::Table, above: &toml::Table) -> bool {
    VARIANT_TAGS
        .iter()
        .all(|tag| above.get(*tag).is_none_or(|v| below.get(*tag) == Some(v)))
}

/// The value at a dotted path.
pub(super) fn lookup<'t>(table: &'t toml::Table, field: &str) -> Option<&'t toml::Value> {
    let mut keys = field.split('.').filter(|k| !k.is_empty());
    let mut value = table.get(keys.next()?)?;
    for key in keys {
        value = value.as_table()?.get(key)?;
    }
    Some(value)
}

/// How many parts of `field` the text holds, and where the deepest of them is: a table's key,
/// or a value's start.
fn locate_in(text: &str, field: &str) -> Option<(usize, Location)> {
    let document = toml::de::DeTable::parse(text).ok()?;
    let mut table = document.get_ref();
    let mut found = None;
    for (depth, key) in field.split('.').filter(|k| !k.is_empty()).enumerate() {
        let Some((k, value)) = table.get_key_value(key) else {
            break;
        };
        let offset = if value.get_ref().is_table() {
            k.span().start
        } else {
            value.span().start
        };
        found = Some((depth + 1, location_of(text, offset)));
        match value.get_ref().as_table() {
            Some(t) => table = t,
            None => break,
        }
    }
    found
}
