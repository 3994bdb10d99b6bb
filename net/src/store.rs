//! A model directory: `model.json` (the [`CompletionNetConfig`]) and `model.bpk` (the weights,
//! burnpack), plus what training leaves beside them. Files are written whole (temporary
//! sibling, then rename) so an interrupted write never leaves a half file.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};

use crate::model::{CompletionNet, CompletionNetConfig, ConfigError};

/// Name of the network's shape in a model directory.
pub const CONFIG_FILE: &str = "model.json";
/// Name of the weights in a model directory.
pub const WEIGHTS_FILE: &str = "model.bpk";

/// Why a model could not be opened or saved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A file could not be read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// `model.json` does not describe a network.
    #[error("{path}: not a model config: {why}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The weights are corrupt, truncated or belong to another network.
    #[error("{path}: unusable weights ({why})")]
    Weights {
        /// The file.
        path: PathBuf,
        /// What the loader said.
        why: String,
    },
}

/// Writes `bytes` to `path` through a temporary sibling and a rename.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    let io = |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads a JSON config file, naming it in every error.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| ModelError::Config {
        path: path.to_path_buf(),
        why: e.to_string(),
    })
}

/// Reads a model config.
pub fn read_config(path: &Path) -> Result<CompletionNetConfig, ModelError> {
    let config: CompletionNetConfig = read_json(path)?;
    config
        .validate()
        .map_err(|e: ConfigError| ModelError::Config {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
    Ok(config)
}

/// Writes `value` as pretty JSON.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), ModelError> {
    let text = serde_json::to_string_pretty(value).expect("configs serialise");
    write_whole(path, format!("{text}\n").as_bytes())
}

/// Saves a module's weights to `path`.
pub fn save_weights<M: Module>(net: &M, path: &Path) -> Result<(), ModelError> {
    let bytes = net
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| ModelError::Weights {
            path: path.to_path_buf(),
            why: e.to_string(),
        })?;
    write_whole(path, &bytes)
}

/// Reads a burnpack record from `path`, naming the file in every error.
fn read_record(path: &Path) -> Result<ModuleRecord, ModelError> {
    let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // The reader panics on some malformed inputs rather than returning an error; a corrupt
    // file must come back as an error naming it.
    std::panic::catch_unwind(|| ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes)))
        .map_err(|_| ModelError::Weights {
            path: path.to_path_buf(),
            why: "the burnpack reader rejected the file".into(),
        })?
        .map_err(|e| ModelError::Weights {
            path: path.to_path_buf(),
            why: e.to_string(),
        })
}

/// Loads weights from `path` into `net` (which fixes the expected shapes).
pub fn load_weights<M: Module>(net: M, path: &Path) -> Result<M, ModelError> {
    let record = read_record(path)?;
    net.try_load_record(record)
        .map_err(|e| ModelError::Weights {
            path: path.to_path_buf(),
            why: e.to_string(),
        })
}

/// Opens a model directory on `device`: its config and its weights.
pub fn open(
    dir: &Path,
    device: &Device,
) -> Result<(CompletionNetConfig, CompletionNet), ModelError> {
    let config_path = dir.join(CONFIG_FILE);
    let config = read_config(&config_path)?;
    let net = config.init(device).map_err(|e| ModelError::Config {
        path: config_path,
        why: e.to_string(),
    })?;
    let net = load_weights(net, &dir.join(WEIGHTS_FILE))?;
    Ok((config, net))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> CompletionNetConfig {
        CompletionNetConfig::new()
            .with_width(2)
            .with_input_px(64)
            .with_decoder_channels(4)
            .with_target_px(8)
    }

    #[test]
    fn weights_round_trip_and_bad_files_are_named() {
        let device = Device::flex();
        let dir = tempfile::tempdir().unwrap();
        let config = tiny();
        let net = config.init(&device).unwrap();
        write_json(&dir.path().join(CONFIG_FILE), &config).unwrap();
        save_weights(&net, &dir.path().join(WEIGHTS_FILE)).unwrap();
        let (read, loaded) = open(dir.path(), &device).unwrap();
        assert_eq!(read, config);
        let x = burn::tensor::Tensor::<4>::ones([1, 3, 64, 64], &device);
        let read = |n: &CompletionNet| {
            let n = n.valid();
            let out = n.forward(x.clone());
            n.crops(out.branch, &[crate::boxes::NormBox::WHOLE], 8, None)
                .into_data()
        };
        let (a, b) = (read(&net), read(&loaded));
        assert_eq!(a, b);

        let weights = dir.path().join(WEIGHTS_FILE);
        let good = std::fs::read(&weights).unwrap();
        // Truncated.
        std::fs::write(&weights, &good[..good.len() / 2]).unwrap();
        let e = open(dir.path(), &device).unwrap_err().to_string();
        assert!(
            e.contains("model.bpk") && e.contains("unusable weights"),
            "{e}"
        );
        // Garbage.
        std::fs::write(&weights, vec![0x5a; 4096]).unwrap();
        let e = open(dir.path(), &device).unwrap_err().to_string();
        assert!(
            e.contains("model.bpk") && e.contains("unusable weights"),
            "{e}"
        );
        // Another network's weights.
        let other = tiny().with_width(4).init(&device).unwrap();
        save_weights(&other, &weights).unwrap();
        let e = open(dir.path(), &device).unwrap_err().to_string();
        assert!(
            e.contains("model.bpk") && e.contains("unusable weights"),
            "{e}"
        );
        // Missing and malformed config.
        write_json(&dir.path().join(CONFIG_FILE), &tiny().with_depth(19)).unwrap();
        let e = open(dir.path(), &device).unwrap_err().to_string();
        assert!(e.contains("model.json") && e.contains("depth = 19"), "{e}");
        std::fs::write(dir.path().join(CONFIG_FILE), "{\"depth\": 18}").unwrap();
        let e = open(dir.path(), &device).unwrap_err().to_string();
        assert!(
            e.contains("model.json") && e.contains("missing field"),
            "{e}"
        );
        // A config written before the refinement (and its frame detail) existed has none.
        let mut old = serde_json::to_value(tiny()).unwrap();
        old.as_object_mut().unwrap().remove("refine_channels");
        old.as_object_mut().unwrap().remove("refine_detail");
        std::fs::write(dir.path().join(CONFIG_FILE), old.to_string()).unwrap();
        assert_eq!(read_config(&dir.path().join(CONFIG_FILE)).unwrap(), tiny());
        std::fs::remove_file(dir.path().join(CONFIG_FILE)).unwrap();
        let e = open(dir.path(), &device).unwrap_err().to_string();
        assert!(e.contains("model.json"), "{e}");
    }
}
