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
/// use trepan_core::scenario::{DEFAULT_SCENARIO_TOML, Scenario, ScenarioFiles};
///
/// let dir = tempfile::tempdir().unwrap();
/// std::fs::write(dir.path().join("paper-egg.toml"), DEFAULT_SCENARIO_TOML).unwrap();
/// let delta = "extends = \"paper-egg.toml\"\n\n[trials]\ncount = 100\n";
/// std::fs::write(dir.path().join("hundred.toml"), delta).unwrap();
///
/// let files = ScenarioFiles::read(&dir.path().join("hundred.toml")).unwrap();
/// assert_eq!(files.paths().count(), 2);
/// let scenario = Scenario::from_files(&files).unwrap();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{DEFAULT_SCENARIO_TOML, PerceptionKind, Scenario};

    /// A folder holding the default scenario as `base.toml` and the given files.
    fn folder(files: &[(&str, &str)]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("base.toml"), DEFAULT_SCENARIO_TOML).unwrap();
        for (name, text) in files {
            let path = dir.path().join(name);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(path, text).unwrap();
        }
        dir
    }

    fn load(dir: &tempfile::TempDir, name: &str) -> Result<Scenario, ScenarioError> {
        Scenario::load(dir.path().join(name))
    }

    #[test]
    fn a_file_that_extends_another_changes_only_what_it_says() {
        let dir = folder(&[(
            "child.toml",
            "extends = \"base.toml\"\n[planner]\nradius_mm = 6.0\n[trials]\ncount = 3\n",
        )]);
        let base = load(&dir, "base.toml").unwrap();
        let child = load(&dir, "child.toml").unwrap();
        assert_eq!(child.planner.radius_mm, 6.0);
        assert_eq!(child.trials.count, 3);
        let mut expected = base.clone();
        expected.planner.radius_mm = 6.0;
        expected.trials.count = 3;
        assert_eq!(child, expected);
    }

    #[test]
    fn chains_merge_in_order_and_paths_are_relative_to_the_file_that_sets_them() {
        let dir = folder(&[
            (
                "mid/mid.toml",
                "extends = \"../base.toml\"\n[trials]\ncount = 4\nseed = 9\n",
            ),
            (
                "top/top.toml",
                "extends = \"../mid/mid.toml\"\n[trials]\nseed = 10\n",
            ),
        ]);
        let top = load(&dir, "top/top.toml").unwrap();
        assert_eq!((top.trials.count, top.trials.seed), (4, 10));
        // The model path is written in base.toml, so it is relative to base.toml's folder.
        let model = top.perception.model.unwrap();
        assert_eq!(
            model,
            dir.path()
                .join("top/../mid/../../assets/models/completion-net-frame")
        );
    }

    #[test]
    fn a_table_of_another_variant_replaces_the_one_it_extends() {
        let dir = folder(&[(
            "oracle.toml",
            "extends = \"base.toml\"\n[perception]\nkind = \"oracle\"\nperception_hz = 5.0\n\n\
             [egg]\nshell_thickness_mm = { dist = \"uniform\", min = 0.25, max = 0.45 }\n",
        )]);
        let s = load(&dir, "oracle.toml").unwrap();
        assert_eq!(s.perception.kind, PerceptionKind::Oracle);
        assert_eq!(
            s.perception.model, None,
            "the network's model is not carried over"
        );
        assert_eq!(
            s.egg.shell_thickness_mm,
            crate::scenario::Dist::Uniform {
                min: 0.25,
                max: 0.45
            }
        );
    }

    #[test]
    fn a_cycle_is_refused_with_the_chain_named() {
        let dir = folder(&[
            ("a.toml", "extends = \"b.toml\"\n"),
            ("b.toml", "extends = \"a.toml\"\n"),
        ]);
        let error = load(&dir, "a.toml").unwrap_err();
        let ScenarioError::Extends { chain, problem } = &error else {
            panic!("expected a refused chain, got {error:?}");
        };
        assert!(matches!(problem, ExtendsProblem::Cycle), "{problem:?}");
        let names: Vec<_> = chain.iter().map(|p| p.file_name().unwrap()).collect();
        assert_eq!(names, ["a.toml", "b.toml", "a.toml"]);
        let text = error.to_string();
        assert!(text.contains("a.toml extends"), "{text}");
        assert!(text.contains("cycle"), "{text}");
    }

    #[test]
    fn a_missing_file_is_refused_with_the_chain_named() {
        let dir = folder(&[
            ("a.toml", "extends = \"base.toml\"\n"),
            ("b.toml", "extends = \"a.toml\"\n"),
        ]);
        std::fs::write(dir.path().join("a.toml"), "extends = \"gone.toml\"\n").unwrap();
        let error = load(&dir, "b.toml").unwrap_err();
        let ScenarioError::Extends { chain, problem } = &error else {
            panic!("expected a refused chain, got {error:?}");
        };
        assert!(
            matches!(problem, ExtendsProblem::Unreadable(_)),
            "{problem:?}"
        );
        let names: Vec<_> = chain.iter().map(|p| p.file_name().unwrap()).collect();
        assert_eq!(names, ["b.toml", "a.toml", "gone.toml"]);
    }

    #[test]
    fn extends_must_name_a_file() {
        let dir = folder(&[("a.toml", "extends = 3\n")]);
        let error = load(&dir, "a.toml").unwrap_err();
        assert_eq!(error.problems()[0].field, "extends", "{error}");
        assert_eq!(error.problems()[0].location.map(|l| l.line), Some(1));
    }

    #[test]
    fn an_error_points_at_the_file_and_line_that_set_the_field() {
        let bad_base = DEFAULT_SCENARIO_TOML.replacen("radius_mm = 8.0", "radius_mm = -8.0", 1);
        assert_ne!(bad_base, DEFAULT_SCENARIO_TOML);
        let line = bad_base
            .lines()
            .position(|l| l.starts_with("radius_mm"))
            .unwrap()
            + 1;
        let dir = folder(&[
            ("bad.toml", bad_base.as_str()),
            (
                "child.toml",
                "extends = \"bad.toml\"\n\n[trials]\ncount = 0\n",
            ),
        ]);
        let error = load(&dir, "child.toml").unwrap_err();
        let problems = error.problems();
        assert_eq!(problems.len(), 2, "{error}");
        // The scenario's own file first.
        assert_eq!(problems[0].field, "trials.count");
        assert_eq!(problems[0].file, None);
        assert_eq!(problems[0].location.map(|l| l.line), Some(4));
        assert_eq!(problems[1].field, "planner.radius_mm");
        assert_eq!(problems[1].file, Some(dir.path().join("bad.toml")));
        assert_eq!(
            problems[1].location.map(|l| (l.line, l.column)),
            Some((line, 13))
        );
        assert!(
            error.to_string().contains(&format!(
                "bad.toml:{line}:13: planner.radius_mm: must be > 0"
            )),
            "{error}"
        );
    }

    #[test]
    fn settings_text_is_the_whole_chains() {
        let dir = folder(&[(
            "child.toml",
            "extends = \"base.toml\"\n[trials]\ncount = 3\n",
        )]);
        let flat = DEFAULT_SCENARIO_TOML.replacen("count = 20", "count = 3", 1);
        assert_ne!(flat, DEFAULT_SCENARIO_TOML);
        let chained = ScenarioFiles::read(&dir.path().join("child.toml")).unwrap();
        assert_eq!(
            chained.settings_text(),
            Scenario::settings_text(&flat).unwrap()
        );
        assert_eq!(chained.paths().count(), 2);
    }
}
