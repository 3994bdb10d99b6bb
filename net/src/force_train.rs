//! Training and evaluating the force model ([`crate::force_net`]) on labelled windows.
//!
//! Adam on the Gaussian negative log-likelihood, ½·(log σ² + (c − μ)²/σ²), over shuffled
//! batches; the evaluation reports the mean's error and how honest the stated σ is (the share
//! of truths within one and two σ: 68 % and 95 % for a calibrated Gaussian), by band of the
//! true completion, and the time one window takes on the CPU.

use std::time::Instant;

use burn::config::Config;
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use trepan_core::force_window::{LabelledWindow, PassWindow};

use crate::force_net::{ForceNet, ForceNetConfig, windows_tensor};

/// How to train.
#[derive(Config, Debug, PartialEq)]
pub struct ForceTrainConfig {
    /// The network.
    pub model: ForceNetConfig,
    /// Passes over the training windows.
    #[config(default = 60)]
    pub epochs: usize,
    /// Windows per step.
    #[config(default = 64)]
    pub batch_size: usize,
    /// Adam's learning rate.
    #[config(default = 3e-3)]
    pub learning_rate: f64,
    /// Seed of the weights and the shuffling.
    #[config(default = 0)]
    pub seed: u64,
}

/// Why training failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ForceTrainError {
    /// No window has a truth.
    #[error("no labelled windows to train on")]
    NoData,
    /// The loss became NaN or infinite.
    #[error("training diverged at epoch {epoch}: loss {loss}")]
    Diverged {
        /// The epoch.
        epoch: usize,
        /// The loss.
        loss: f64,
    },
}

/// One band of the true completion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForceBand {
    /// Lower edge (inclusive).
    pub from: f64,
    /// Upper edge (exclusive; the last includes 1).
    pub to: f64,
    /// Windows in it.
    pub count: usize,
    /// Mean absolute error of the completion.
    pub mean_abs_error: f64,
    /// Mean signed error (reading − truth).
    pub mean_signed_error: f64,
    /// Mean stated σ.
    pub mean_std: f64,
}

/// The force model on held-out windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForceMetrics {
    /// Windows evaluated.
    pub windows: usize,
    /// Mean absolute error of the completion.
    pub mean_abs_error: f64,
    /// Root mean square error.
    pub rms_error: f64,
    /// Share of truths within one stated σ.
    pub within_1_std: f64,
    /// ... within two.
    pub within_2_std: f64,
    /// By band of the true completion (0.2 wide).
    pub by_band: Vec<ForceBand>,
    /// Mean time to read one window alone on this CPU, microseconds.
    pub latency_us: f64,
}

/// The windows that have a truth, with it.
fn labelled(windows: &[LabelledWindow]) -> Vec<(&PassWindow, f64)> {
    windows
        .iter()
        .filter_map(|l| l.truth.map(|t| (&l.window, t)))
        .collect()
}

fn truths_tensor(truths: &[f64], device: &Device) -> Tensor<1> {
    let data: Vec<f32> = truths.iter().map(|&t| t as f32).collect();
    Tensor::from_data(TensorData::new(data, [truths.len()]), device)
}

/// Trains a fresh network on the labelled `windows`; `progress` gets (epoch, mean loss).
pub fn train(
    windows: &[LabelledWindow],
    config: &ForceTrainConfig,
    mut progress: impl FnMut(usize, f64),
) -> Result<ForceNet, ForceTrainError> {
    let mut data = labelled(windows);
    if data.is_empty() {
        return Err(ForceTrainError::NoData);
    }
    let device = Device::flex().autodiff();
    device.seed(config.seed);
    let mut net = config.model.init(&device);
    let mut optimizer = AdamConfig::new().init();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    for epoch in 0..config.epochs {
        data.shuffle(&mut rng);
        let (mut sum, mut steps) = (0.0, 0usize);
        for batch in data.chunks(config.batch_size.max(1)) {
            let (batch, truths): (Vec<&PassWindow>, Vec<f64>) = batch.iter().copied().unzip();
            let x = windows_tensor(&batch, &device);
            let y = truths_tensor(&truths, &device);
            let (mean, log_var) = net.forward(x);
            let error = mean - y;
            let loss = ((log_var.clone() + error.clone() * error * (-log_var).exp()) * 0.5).mean();
            let value = f64::from(
                loss.clone()
                    .into_data()
                    .try_to_vec::<f32>()
                    .expect("an f32 loss")[0],
            );
            if !value.is_finite() {
                return Err(ForceTrainError::Diverged { epoch, loss: value });
            }
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optimizer.step(config.learning_rate, net, grads);
            sum += value;
            steps += 1;
        }
        progress(epoch, sum / steps.max(1) as f64);
    }
    Ok(net.valid())
}

/// Evaluates `net` on the labelled `windows` (on the CPU).
pub fn evaluate(net: &ForceNet, windows: &[LabelledWindow]) -> ForceMetrics {
    let device = Device::flex();
    let (data, truths): (Vec<&PassWindow>, Vec<f64>) = labelled(windows).into_iter().unzip();
    let readings: Vec<_> = data
        .chunks(256)
        .flat_map(|chunk| net.read(chunk, &device))
        .collect();
    let pairs: Vec<(f64, f64, f64)> = truths
        .iter()
        .zip(&readings)
        .map(|(&t, r)| (r.completion, r.std, t))
        .collect();
    let n = pairs.len().max(1) as f64;
    let share = |k: f64| {
        pairs
            .iter()
            .filter(|(c, s, t)| (c - t).abs() <= k * s)
            .count() as f64
            / n
    };
    let by_band = (0..5)
        .map(|b| {
            let (from, to) = (0.2 * b as f64, 0.2 * (b + 1) as f64);
            let inside: Vec<_> = pairs
                .iter()
                .filter(|(_, _, t)| *t >= from && (*t < to || (b == 4 && *t <= 1.0)))
                .collect();
            let m = inside.len().max(1) as f64;
            ForceBand {
                from,
                to,
                count: inside.len(),
                mean_abs_error: inside.iter().map(|(c, _, t)| (c - t).abs()).sum::<f64>() / m,
                mean_signed_error: inside.iter().map(|(c, _, t)| c - t).sum::<f64>() / m,
                mean_std: inside.iter().map(|(_, s, _)| s).sum::<f64>() / m,
            }
        })
        .collect();
    let timed = data.len().min(200);
    let started = Instant::now();
    for w in data.iter().take(timed) {
        std::hint::black_box(net.read(&[w], &device));
    }
    let latency_us = started.elapsed().as_secs_f64() * 1e6 / timed.max(1) as f64;
    ForceMetrics {
        windows: pairs.len(),
        mean_abs_error: pairs.iter().map(|(c, _, t)| (c - t).abs()).sum::<f64>() / n,
        rms_error: (pairs.iter().map(|(c, _, t)| (c - t).powi(2)).sum::<f64>() / n).sqrt(),
        within_1_std: share(1.0),
        within_2_std: share(2.0),
        by_band,
        latency_us,
    }
}

#[cfg(test)]
mod tests {
    use trepan_core::force_window::BINS;

    use super::*;

    /// Windows whose completion is the depth less the force (a lag of 1 unit per unit of
    /// force), over a thickness of 3 units, with a little noise on the depth.
    fn synthetic(count: usize, seed: u64) -> Vec<LabelledWindow> {
        use rand::RngExt;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..count)
            .map(|_| {
                let force: f32 = rng.random_range(0.2..1.5);
                let cut: f32 = rng.random_range(0.0..3.0);
                let depth = cut + force;
                LabelledWindow {
                    window: PassWindow {
                        point: 0,
                        time_s: 0.0,
                        features: vec![[force, 0.6 * force, depth]; BINS],
                    },
                    truth: Some(f64::from(cut / 3.0)),
                }
            })
            .collect()
    }

    #[test]
    fn learns_a_lag_corrected_depth_and_states_its_error() {
        let config = ForceTrainConfig::new(ForceNetConfig::new()).with_epochs(40);
        let mut losses = Vec::new();
        let net = train(&synthetic(2000, 1), &config, |_, l| losses.push(l)).unwrap();
        assert!(losses.last().unwrap() < &losses[0], "{losses:?}");
        let m = evaluate(&net, &synthetic(500, 2));
        // The depth alone would be off by the lag, 0.07-0.5; the network removes it.
        assert!(m.mean_abs_error < 0.05, "{m:?}");
        assert!(m.within_2_std > 0.8, "{m:?}");
        assert_eq!(m.windows, 500);
        assert_eq!(m.by_band.iter().map(|b| b.count).sum::<usize>(), 500);
    }

    #[test]
    fn no_labelled_windows_is_an_error() {
        let mut windows = synthetic(10, 3);
        for w in &mut windows {
            w.truth = None;
        }
        let config = ForceTrainConfig::new(ForceNetConfig::new());
        assert_eq!(
            train(&windows, &config, |_, _| {}).unwrap_err(),
            ForceTrainError::NoData
        );
    }
}
