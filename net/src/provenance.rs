//! What a model was made from: the scenario, seed and trials of the frames it was trained on,
//! of those its epochs were chosen on, and of the trials its calibration was fitted on
//! (`data.json` beside its weights). A batch reads it to say whether it drills specimens the
//! model has already seen.
//!
//! A trial's specimen, look and noise are drawn from its scenario seed and trial number (and
//! its specimen section; a dataset's trials from streams of their own): overlap is judged on the
//! seed and the trial alone, conservatively, since a seed a model was made from is not one to
//! test it on under any scenario.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The provenance file in a model directory.
pub const DATA_FILE: &str = "data.json";

/// Trials `first..end` of one scenario seed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataRange {
    /// The scenario the trials were run under, as it was named to the command.
    pub scenario: String,
    /// Its `[trials] seed`.
    pub seed: u64,
    /// The first trial and one past the last.
    pub trials: [u64; 2],
}

impl DataRange {
    /// How many of `trials` (trial numbers under `seed`) this range holds.
    pub fn count_of(&self, seed: u64, trials: &[u64]) -> usize {
        if seed != self.seed {
            return 0;
        }
        let [first, end] = self.trials;
        trials
            .iter()
            .filter(|&&k| (first..end).contains(&k))
            .count()
    }
}

impl fmt::Display for DataRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [first, end] = self.trials;
        write!(
            f,
            "trials {first}–{} of seed {} ({})",
            end.saturating_sub(1),
            self.seed,
            self.scenario
        )
    }
}

/// What a model's data was used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Frames it was trained on.
    Train,
    /// Frames its epochs (or stages) were chosen on.
    Select,
    /// Trials its calibration (the isotonic curve and its spread) was fitted on.
    Calibrate,
}

impl Role {
    /// The role's name in files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Role::Train => "training",
            Role::Select => "selection",
            Role::Calibrate => "calibration",
        }
    }
}

/// The data of a model, by role (`data.json`). A model fine-tuned from another holds its
/// parent's data too.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelData {
    /// Trials of its training frames.
    #[serde(default)]
    pub train: Vec<DataRange>,
    /// Trials of the frames its epochs were chosen on.
    #[serde(default)]
    pub select: Vec<DataRange>,
    /// Trials its calibration was fitted on.
    #[serde(default)]
    pub calibrate: Vec<DataRange>,
}

/// Why a model's data could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ProvenanceError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a model's data record.
    #[error("{}: not a model's data record: {source}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
}

/// Some of a batch's trials in one of a model's data ranges.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Overlap {
    /// What the range was used for.
    pub role: Role,
    /// The range.
    pub range: DataRange,
    /// How many of the batch's trials it holds.
    pub trials: usize,
}

impl ModelData {
    /// The record in model directory `dir`; `None` if it has none (a model from before the
    /// records were kept).
    pub fn read(dir: &Path) -> Result<Option<Self>, ProvenanceError> {
        let path = dir.join(DATA_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(ProvenanceError::Io { path, source }),
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|source| ProvenanceError::Format { path, source })
    }

    /// Writes the record into `dir`, whole or not at all (through a file renamed into place).
    pub fn write(&self, dir: &Path) -> Result<(), ProvenanceError> {
        let path = dir.join(DATA_FILE);
        let tmp = dir.join(format!("{DATA_FILE}.tmp"));
        let text = serde_json::to_string_pretty(self).expect("a data record serialises");
        std::fs::write(&tmp, text + "\n")
            .and_then(|()| std::fs::rename(&tmp, &path))
            .map_err(|source| ProvenanceError::Io { path, source })
    }

    /// `range` added under `role`, unless it is there already.
    pub fn add(&mut self, role: Role, range: DataRange) {
        let list = match role {
            Role::Train => &mut self.train,
            Role::Select => &mut self.select,
            Role::Calibrate => &mut self.calibrate,
        };
        if !list.contains(&range) {
            list.push(range);
        }
    }

    /// Everything `other` holds added to this record (a parent model's data).
    pub fn absorb(&mut self, other: &ModelData) {
        for (role, range) in other.ranges() {
            self.add(role, range.clone());
        }
    }

    /// Every range with its role.
    pub fn ranges(&self) -> impl Iterator<Item = (Role, &DataRange)> {
        self.train
            .iter()
            .map(|r| (Role::Train, r))
            .chain(self.select.iter().map(|r| (Role::Select, r)))
            .chain(self.calibrate.iter().map(|r| (Role::Calibrate, r)))
    }

    /// The ranges that hold some of `trials` (trial numbers under `seed`), with how many.
    pub fn overlaps(&self, seed: u64, trials: &[u64]) -> Vec<Overlap> {
        self.ranges()
            .filter_map(|(role, range)| {
                let n = range.count_of(seed, trials);
                (n > 0).then(|| Overlap {
                    role,
                    range: range.clone(),
                    trials: n,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(seed: u64, first: u64, end: u64) -> DataRange {
        DataRange {
            scenario: "scenarios/paper-egg.toml".into(),
            seed,
            trials: [first, end],
        }
    }

    #[test]
    fn trials_overlap_a_range_only_under_its_seed_and_inside_it() {
        let data = ModelData {
            train: vec![range(2023, 0, 129)],
            select: vec![range(2023, 50000, 50007)],
            calibrate: vec![range(7, 0, 4)],
        };
        let batch: Vec<u64> = (0..20).collect();
        let found = data.overlaps(2023, &batch);
        assert_eq!(found.len(), 1);
        assert_eq!((found[0].role, found[0].trials), (Role::Train, 20));
        assert_eq!(data.overlaps(2023, &[128, 129, 50006, 50007]).len(), 2);
        assert_eq!(data.overlaps(2023, &[129, 50007]), vec![]);
        assert_eq!(data.overlaps(7, &[3])[0].role, Role::Calibrate);
        assert!(data.overlaps(2024, &batch).is_empty());
        assert_eq!(
            range(2023, 0, 129).to_string(),
            "trials 0–128 of seed 2023 (scenarios/paper-egg.toml)"
        );
    }

    #[test]
    fn a_record_round_trips_and_a_missing_or_bad_one_is_told_apart() {
        let dir = tempfile::tempdir().unwrap();
        assert!(ModelData::read(dir.path()).unwrap().is_none());
        let mut data = ModelData::default();
        data.add(Role::Train, range(2023, 0, 129));
        data.add(Role::Train, range(2023, 0, 129));
        let mut parent = ModelData::default();
        parent.add(Role::Select, range(2023, 50000, 50007));
        data.absorb(&parent);
        data.write(dir.path()).unwrap();
        let read = ModelData::read(dir.path()).unwrap().unwrap();
        assert_eq!(read, data);
        assert_eq!((read.train.len(), read.select.len()), (1, 1));
        std::fs::write(dir.path().join(DATA_FILE), "{\"train\": 3}").unwrap();
        let e = ModelData::read(dir.path()).unwrap_err();
        assert!(matches!(e, ProvenanceError::Format { .. }), "{e}");
        assert!(e.to_string().contains(DATA_FILE), "{e}");
    }
}
