//! Why a scenario could not be loaded, and where in the file: line and column of a dotted
//! field path.

use std::fmt;
use std::path::{Path, PathBuf};

/// A 1-based line and column in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// Line, from 1.
    pub line: usize,
    /// Column (in characters), from 1.
    pub column: usize,
}

/// One thing wrong with one field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldProblem {
    /// Dotted path of the field, `planner.radius_mm`; empty for the document itself.
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// Where in the file, when known.
    pub location: Option<Location>,
    /// The file that sets the field, where that is not the scenario's own file but one it
    /// extends.
    pub file: Option<PathBuf>,
}

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{}: cannot read scenario", path.display())]
    Read {
        /// The scenario file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{}{}: not valid TOML: {message}", path.display(), at(location))]
    Syntax {
        /// The scenario file.
        path: PathBuf,
        /// Where the parser stopped.
        location: Option<Location>,
        /// The parser's message.
        message: String,
    },
    /// A file of the chain of files a scenario extends is already in it, or cannot be read.
    #[error("{}: {problem}", chain_text(chain))]
    Extends {
        /// The scenario file, then each file it extends in turn, the offending one last.
        chain: Vec<PathBuf>,
        /// What is wrong with the last.
        problem: super::ExtendsProblem,
    },
    /// Fields are unknown, missing, of the wrong type, or out of range.
    #[error("{}", Problems { path, problems })]
    Invalid {
        /// The scenario file.
        path: PathBuf,
        /// Every problem found, in file order where known.
        problems: Vec<FieldProblem>,
    },
}

impl ScenarioError {
    /// The problems with fields, if that is what went wrong.
    pub fn problems(&self) -> &[FieldProblem] {
        match self {
            ScenarioError::Invalid { problems, .. } => problems,
            _ => &[],
        }
    }
}

fn chain_text(chain: &[PathBuf]) -> String {
    let names: Vec<String> = chain.iter().map(|p| p.display().to_string()).collect();
    names.join(" extends ")
}

fn at(location: &Option<Location>) -> String {
    location
        .map(|l| format!(":{}:{}", l.line, l.column))
        .unwrap_or_default()
}

struct Problems<'a> {
    path: &'a Path,
    problems: &'a [FieldProblem],
}

impl fmt::Display for Problems<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, p) in self.problems.iter().enumerate() {
            if k > 0 {
                writeln!(f)?;
            }
            let field = if p.field.is_empty() {
                "(document)"
            } else {
                &p.field
            };
            write!(
                f,
                "{}{}: {field}: {}",
                p.file.as_deref().unwrap_or(self.path).display(),
                at(&p.location),
                p.message
            )?;
        }
        Ok(())
    }
}

pub(super) fn location_of(text: &str, offset: usize) -> Location {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    Location {
        line,
        column: before[line_start..].chars().count() + 1,
    }
}

pub(super) fn backticked<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    let rest = message.strip_prefix(prefix)?;
    rest.split('`').next()
}

pub(super) fn join(path: &str, name: &str) -> String {
    if path.is_empty() {
        name.to_owned()
    } else {
        format!("{path}.{name}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locations_count_characters_from_one() {
        assert_eq!(location_of("a\nbc", 3), Location { line: 2, column: 2 });
        assert_eq!(location_of("é = 1", 3), Location { line: 1, column: 3 });
    }
}
