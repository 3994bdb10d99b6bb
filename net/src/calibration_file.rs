//! A model directory's `calibration.json`: the isotonic map from the network's readings to
//! the truth that `trepan calibrate` fits, where its pairs came from, and the spread of the
//! calibrated readings. Read and written here, so that a library user opens a calibrated
//! network exactly as the binary does ([`crate::model_dir::ModelDir`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use trepan_core::calibration::{Calibration, ReadingSpread, ReliabilityBin};

/// The calibration file's name in a model directory.
pub const CALIBRATION_FILE: &str = "calibration.json";

/// Why a calibration file could not be read or written; each names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationFileError {
    /// The file is missing or unreadable.
    #[error("cannot read {} (make it with `trepan calibrate`)", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a calibration (bad JSON, or a map that is not monotone).
    #[error("{} is not a valid calibration file", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// The file could not be written (nothing was replaced).
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// What `calibration.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// The map from reading to truth (validated as it is read).
    pub calibration: Calibration,
    /// Where its pairs came from: trials [first, last + 1).
    pub trials: [u64; 2],
    /// The scenario's seed the trials' seeds derive from.
    pub scenario_seed: u64,
    /// Pairs fitted.
    pub pairs: usize,
    /// The raw readings' reliability on the fitted pairs.
    pub raw: Vec<ReliabilityBin>,
    /// Expected calibration error of the raw readings.
    pub raw_error: f64,
    /// The calibrated readings' reliability on the fitted pairs.
    pub calibrated: Vec<ReliabilityBin>,
    /// Expected calibration error of the calibrated readings.
    pub calibrated_error: f64,
    /// The calibrated readings on held-out trials (`--evaluate --write-spread`): where the
    /// reading's uncertainty comes from when present, else from `calibrated`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOut>,
}

/// The calibration measured on trials it was not fitted on.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HeldOut {
    /// The trials, [first, last + 1).
    pub trials: [u64; 2],
    /// Pairs measured.
    pub pairs: usize,
    /// The calibrated readings' reliability there (with each bin's truth spread).
    pub calibrated: Vec<ReliabilityBin>,
    /// Their expected calibration error.
    pub calibrated_error: f64,
}

impl CalibrationFile {
    /// The calibration of the model directory `dir`.
    pub fn read(dir: &Path) -> Result<Self, CalibrationFileError> {
        let path = dir.join(CALIBRATION_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| CalibrationFileError::Read {
            path: path.clone(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|source| CalibrationFileError::Invalid { path, source })
    }

    /// The spread of the calibrated readings: the held-out trials' where measured, else the
    /// fitted pairs' (`None` in a file written before the spread was kept).
    pub fn spread(&self) -> Option<ReadingSpread> {
        let curve = self
            .held_out
            .as_ref()
            .map_or(&self.calibrated, |h| &h.calibrated);
        ReadingSpread::from_curve(curve)
    }

    /// Writes the file into the model directory `dir`, whole or not at all (a temporary file
    /// beside it, renamed over it), and returns its path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, CalibrationFileError> {
        let path = dir.join(CALIBRATION_FILE);
        let text = serde_json::to_string_pretty(self).expect("a calibration writes as JSON");
        let tmp = dir.join(format!(".{CALIBRATION_FILE}.tmp"));
        let written = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, &path));
        if let Err(source) = written {
            let _ = std::fs::remove_file(&tmp);
            return Err(CalibrationFileError::Write { path, source });
        }
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_calibration_reads_the_floor_as_finished() {
        let file = CalibrationFile::read(&crate::shipped_model()).unwrap();
        let (c, spread) = (&file.calibration, file.spread());
        let spread = spread.expect("the shipped calibration states its spread");
        // Finished points read with a small spread, mid-range ones with a wide one.
        assert!(spread.std_at(0.97) < spread.std_at(0.5), "{spread:?}");
        assert_eq!(c.apply(0.0), 0.0);
        // Its fit: a high reading stands for a truth nearer finished than it says.
        assert!(c.apply(0.87) > 0.9, "{}", c.apply(0.87));
        assert!(c.apply(0.95) > 0.97, "{}", c.apply(0.95));
        let mut last = 0.0;
        for k in 0..=100 {
            let v = c.apply(k as f64 / 100.0);
            assert!(v >= last && (0.0..=1.0).contains(&v));
            last = v;
        }
    }

    #[test]
    fn a_missing_or_broken_calibration_is_named_and_a_written_one_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let e = CalibrationFile::read(dir.path()).unwrap_err();
        assert!(matches!(e, CalibrationFileError::Read { .. }), "{e}");
        let text = e.to_string();
        assert!(
            text.contains("calibration.json") && text.contains("trepan calibrate"),
            "{text}"
        );
        let shipped =
            std::fs::read_to_string(crate::shipped_model().join(CALIBRATION_FILE)).unwrap();
        // Truths that fall as the reading rises.
        let falling = shipped.replacen("\"truths\": [\n", "\"truths\": [\n    0.9,\n", 1);
        assert_ne!(falling, shipped);
        std::fs::write(dir.path().join(CALIBRATION_FILE), falling).unwrap();
        let e = CalibrationFile::read(dir.path()).unwrap_err();
        assert!(matches!(e, CalibrationFileError::Invalid { .. }), "{e}");
        assert!(
            e.to_string().contains("not a valid calibration file"),
            "{e}"
        );
        // Written whole, it reads back as it was.
        let file: CalibrationFile = serde_json::from_str(&shipped).unwrap();
        let path = file.write(dir.path()).unwrap();
        assert_eq!(path, dir.path().join(CALIBRATION_FILE));
        let back = CalibrationFile::read(dir.path()).unwrap();
        assert_eq!(
            serde_json::to_value(&back).unwrap(),
            serde_json::to_value(&file).unwrap()
        );
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "no temporary file left");
    }
}
