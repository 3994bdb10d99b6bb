//! A model directory as one thing: the completion network's weights and, where the method
//! reads calibrated completions, the calibration and its spread beside them.

use std::path::{Path, PathBuf};

use crate::calibration_file::{CalibrationFile, CalibrationFileError};
use crate::estimator::NetworkEstimator;
use crate::store::ModelError;

/// Why a model directory could not be opened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelDirError {
    /// The weights or their description.
    #[error("cannot open the network in {}", dir.display())]
    Weights {
        /// The directory.
        dir: PathBuf,
        /// Why.
        #[source]
        source: ModelError,
    },
    /// The calibration a calibrated network reads.
    #[error("the network in {} reads calibrated completions", dir.display())]
    Calibration {
        /// The directory.
        dir: PathBuf,
        /// Why.
        #[source]
        source: CalibrationFileError,
    },
}

/// A directory holding a trained completion network (`trepan train`) and, once calibrated
/// (`trepan calibrate`), its `calibration.json`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelDir {
    path: PathBuf,
}

impl ModelDir {
    /// The directory at `path` (nothing is read until a network is opened).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self { path: path.into() }
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The network for a circle of `radius_m` with `points` points: its readings raw, or,
    /// when `calibrated`, mapped through the directory's calibration and carrying its spread.
    pub fn network(
        &self,
        radius_m: f64,
        points: usize,
        calibrated: bool,
    ) -> Result<NetworkEstimator, ModelDirError> {
        let network = NetworkEstimator::open(&self.path, radius_m, points).map_err(|source| {
            ModelDirError::Weights {
                dir: self.path.clone(),
                source,
            }
        })?;
        if !calibrated {
            return Ok(network);
        }
        let file = self.calibration()?;
        let spread = file.spread();
        let network = network.with_calibration(file.calibration);
        Ok(match spread {
            Some(spread) => network.with_spread(spread),
            None => network,
        })
    }

    /// The directory's calibration file.
    pub fn calibration(&self) -> Result<CalibrationFile, ModelDirError> {
        CalibrationFile::read(&self.path).map_err(|source| ModelDirError::Calibration {
            dir: self.path.clone(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_calibrated_network_needs_its_calibration_and_a_raw_one_does_not() {
        // The shipped weights without their calibration: raw opens, calibrated is refused
        // with the directory and the file named.
        let dir = tempfile::tempdir().unwrap();
        for entry in std::fs::read_dir(crate::shipped_model()).unwrap() {
            let entry = entry.unwrap();
            if entry.file_name() != "calibration.json" && entry.path().is_file() {
                std::fs::copy(entry.path(), dir.path().join(entry.file_name())).unwrap();
            }
        }
        let model = ModelDir::new(dir.path());
        model.network(8e-3, 24, false).unwrap();
        let e = model.network(8e-3, 24, true).unwrap_err();
        assert!(matches!(e, ModelDirError::Calibration { .. }), "{e}");
        let chain = format!("{e}: {}", std::error::Error::source(&e).unwrap());
        assert!(chain.contains("calibration.json"), "{chain}");
        // With it, the calibrated network states each reading's spread.
        ModelDir::new(crate::shipped_model())
            .network(8e-3, 24, true)
            .unwrap();
        let missing = ModelDir::new(dir.path().join("nothing"));
        assert!(matches!(
            missing.network(8e-3, 24, false),
            Err(ModelDirError::Weights { .. })
        ));
    }
}
