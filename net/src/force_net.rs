//! Completion from force: a small 1-D convolutional network over one pass's window
//! (`trepan_core::force_window`), with its own uncertainty (docs/network.md, "Force model").
//!
//! Two convolutions over the window's bins, a hidden layer on the flattened maps, and two
//! outputs: the completion's logit and the log-variance of a Gaussian about it, trained by
//! the Gaussian negative log-likelihood on simulated windows labelled with the simulator's
//! exact completion. A model directory holds `force.json` (the [`ForceNetConfig`]),
//! `force.bpk` (the weights) and `metrics.json` (what `trepan train-force` measured on its
//! held-out trials).

use std::path::Path;

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig1d};
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::{Device, Tensor, TensorData};
use trepan_core::force_window::{BINS, CHANNELS, PassWindow};
use trepan_core::session::{EstimatorError, ForceEstimate, ForceEstimator};

use crate::store::{ModelError, load_weights, read_json, save_weights, write_json};

/// The force model's configuration file in a model directory.
pub const FORCE_CONFIG_FILE: &str = "force.json";
/// Its weights.
pub const FORCE_WEIGHTS_FILE: &str = "force.bpk";

/// The log-variance is kept in this range (σ from 0.011 to 1.6).
const LOG_VAR_RANGE: (f32, f32) = (-9.0, 1.0);

/// The network's shape, saved as `force.json`.
#[derive(Config, Debug, PartialEq)]
pub struct ForceNetConfig {
    /// Channels of both convolutions.
    #[config(default = 16)]
    pub channels: usize,
    /// Width of the hidden layer.
    #[config(default = 32)]
    pub hidden: usize,
}

/// The network.
#[derive(Module, Debug)]
pub struct ForceNet {
    conv_a: Conv1d,
    conv_b: Conv1d,
    hidden: Linear,
    out: Linear,
}

/// One completion from force: the mean and the standard deviation of the Gaussian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceReading {
    /// Completion in [0, 1].
    pub completion: f64,
    /// Its standard deviation.
    pub std: f64,
}

impl ForceNetConfig {
    /// A fresh network.
    pub fn init(&self, device: &Device) -> ForceNet {
        let conv = |c_in| {
            Conv1dConfig::new(c_in, self.channels, 3)
                .with_padding(PaddingConfig1d::Same)
                .init(device)
        };
        ForceNet {
            conv_a: conv(CHANNELS),
            conv_b: conv(self.channels),
            hidden: LinearConfig::new(self.channels * BINS, self.hidden).init(device),
            out: LinearConfig::new(self.hidden, 2).init(device),
        }
    }
}

impl ForceNet {
    /// `[batch, CHANNELS, BINS]` → (completion `[batch]`, log-variance `[batch]`).
    pub fn forward(&self, x: Tensor<3>) -> (Tensor<1>, Tensor<1>) {
        let [b, _, _] = x.dims();
        let h = relu(self.conv_a.forward(x));
        let h = relu(self.conv_b.forward(h));
        let h = relu(
            self.hidden
                .forward(h.reshape([b, self.conv_b.weight.dims()[0] * BINS])),
        );
        let o = self.out.forward(h);
        let mean = sigmoid(o.clone().narrow(1, 0, 1).reshape([b]));
        let log_var = o
            .narrow(1, 1, 1)
            .reshape([b])
            .clamp(LOG_VAR_RANGE.0, LOG_VAR_RANGE.1);
        (mean, log_var)
    }

    /// Reads windows (one batch).
    pub fn read(&self, windows: &[&PassWindow], device: &Device) -> Vec<ForceReading> {
        if windows.is_empty() {
            return Vec::new();
        }
        let (mean, log_var) = self.forward(windows_tensor(windows, device));
        let mean = tensor_values(mean);
        let log_var = tensor_values(log_var);
        mean.iter()
            .zip(&log_var)
            .map(|(&m, &v)| ForceReading {
                completion: f64::from(m).clamp(0.0, 1.0),
                std: f64::from((0.5 * v).exp()),
            })
            .collect()
    }

    /// Saves `force.json` and `force.bpk` into `dir` (which must exist).
    pub fn save(&self, config: &ForceNetConfig, dir: &Path) -> Result<(), ModelError> {
        write_json(&dir.join(FORCE_CONFIG_FILE), config)?;
        save_weights(self, &dir.join(FORCE_WEIGHTS_FILE))
    }

    /// Opens a force model directory on `device`.
    pub fn open(dir: &Path, device: &Device) -> Result<(ForceNetConfig, ForceNet), ModelError> {
        let config_path = dir.join(FORCE_CONFIG_FILE);
        let config: ForceNetConfig = read_json(&config_path)?;
        if config.channels == 0 || config.hidden == 0 {
            return Err(ModelError::Config {
                path: config_path,
                why: "channels and hidden must be at least 1".into(),
            });
        }
        let net = load_weights(config.init(device), &dir.join(FORCE_WEIGHTS_FILE))?;
        Ok((config, net))
    }
}

/// The force model as the loop's [`ForceEstimator`], on the CPU.
pub struct ForceNetEstimator {
    net: ForceNet,
    device: Device,
}

impl ForceNetEstimator {
    /// Opens the force model in `dir`.
    pub fn open(dir: &Path) -> Result<Self, ModelError> {
        let device = Device::flex();
        let (_, net) = ForceNet::open(dir, &device)?;
        Ok(Self { net, device })
    }
}

impl ForceEstimator for ForceNetEstimator {
    fn estimate(&mut self, window: &PassWindow) -> Result<ForceEstimate, EstimatorError> {
        if window.features.len() != BINS {
            return Err(EstimatorError::Other(format!(
                "a force window has {BINS} bins, this one {}",
                window.features.len()
            )));
        }
        let read = self.net.read(&[window], &self.device)[0];
        if !(read.std.is_finite() && read.std > 0.0 && read.completion.is_finite()) {
            return Err(EstimatorError::Other(format!(
                "the force model read {read:?} (its weights are broken)"
            )));
        }
        Ok(ForceEstimate {
            completion: read.completion,
            std: read.std,
        })
    }
}

/// Windows as `[batch, CHANNELS, BINS]`.
pub fn windows_tensor(windows: &[&PassWindow], device: &Device) -> Tensor<3> {
    let mut data = Vec::with_capacity(windows.len() * CHANNELS * BINS);
    for w in windows {
        for k in 0..CHANNELS {
            data.extend((0..BINS).map(|b| w.features.get(b).map_or(0.0, |f| f[k])));
        }
    }
    Tensor::from_data(
        TensorData::new(data, [windows.len(), CHANNELS, BINS]),
        device,
    )
}

/// A 1-D tensor's values.
pub fn tensor_values(t: Tensor<1>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("an f32 tensor")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(depth: f32) -> PassWindow {
        PassWindow {
            point: 0,
            time_s: 0.0,
            features: vec![[0.5, 0.3, depth]; BINS],
        }
    }

    #[test]
    fn a_saved_model_reads_the_same_after_opening() {
        let device = Device::flex();
        let config = ForceNetConfig::new();
        let net = config.init(&device);
        let dir = tempfile::tempdir().unwrap();
        net.save(&config, dir.path()).unwrap();
        let (back_config, back) = ForceNet::open(dir.path(), &device).unwrap();
        assert_eq!(back_config, config);
        let (a, b) = (window(1.0), window(2.5));
        let before = net.read(&[&a, &b], &device);
        let after = back.read(&[&a, &b], &device);
        assert_eq!(before, after);
        for r in &after {
            assert!((0.0..=1.0).contains(&r.completion) && r.std > 0.0, "{r:?}");
        }
    }

    #[test]
    fn corrupt_weights_or_a_bad_config_are_errors_naming_the_file() {
        let device = Device::flex();
        let dir = tempfile::tempdir().unwrap();
        let config = ForceNetConfig::new();
        config.init(&device).save(&config, dir.path()).unwrap();
        std::fs::write(dir.path().join(FORCE_WEIGHTS_FILE), b"not a burnpack").unwrap();
        let err = ForceNet::open(dir.path(), &device).unwrap_err();
        assert!(err.to_string().contains(FORCE_WEIGHTS_FILE), "{err}");
        std::fs::write(
            dir.path().join(FORCE_CONFIG_FILE),
            b"{\"channels\": 0, \"hidden\": 4}",
        )
        .unwrap();
        let err = ForceNet::open(dir.path(), &device).unwrap_err();
        assert!(err.to_string().contains(FORCE_CONFIG_FILE), "{err}");
    }
}
