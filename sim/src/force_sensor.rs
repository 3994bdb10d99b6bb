//! The simulated 6-axis force/torque sensor between the flange and the handpiece.
//!
//! Per substep the true wrench on the tool (the burr's contact and the handpiece's weight, in
//! the sensor frame) gets the sensor's errors: a bias drawn per trial, a slow random-walk
//! drift, white noise and the spindle's vibration (band-limited: what of it passes the
//! sensor's filter). A first-order low-pass at `filter_hz` follows, then quantisation to the
//! resolution; every `substeps_per_sample`-th substep gives a sample. The noise and vibration
//! figures are what comes out of the filter (the white noise before it is scaled to match), so
//! they read directly as the output's standard deviation.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use trepan_core::force::{ForceSample, Wrench};

/// The sensor's specification, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSpec {
    /// Output noise (standard deviation) per force axis, N.
    pub force_noise_n: f64,
    /// Output noise per torque axis, N·m.
    pub torque_noise_n_m: f64,
    /// The spindle's vibration at the output, per force axis, N (torque: times the tool
    /// length).
    pub vibration_n: f64,
    /// Standard deviation of the per-trial bias per force axis, N.
    pub force_bias_n: f64,
    /// Random-walk drift per force axis, N/√s.
    pub force_drift_n_per_sqrt_s: f64,
    /// Force resolution, N.
    pub force_resolution_n: f64,
    /// Torque resolution, N·m.
    pub torque_resolution_n_m: f64,
    /// Cut-off of the output's low-pass filter, Hz.
    pub filter_hz: f64,
    /// Lever for the torque's bias, drift and vibration, metres (the tool's length).
    pub lever_m: f64,
}

impl SensorSpec {
    /// The specification a scenario's `[sim.force_sensor]` gives, in SI.
    pub fn of(fs: &crate::settings::ForceSensorConfig) -> Self {
        Self {
            force_noise_n: fs.force_noise_mn * 1e-3,
            torque_noise_n_m: fs.torque_noise_n_mm * 1e-3,
            vibration_n: fs.vibration_mn * 1e-3,
            force_bias_n: fs.force_bias_mn * 1e-3,
            force_drift_n_per_sqrt_s: fs.force_drift_mn_per_sqrt_s * 1e-3,
            force_resolution_n: fs.force_resolution_mn * 1e-3,
            torque_resolution_n_m: fs.torque_resolution_n_mm * 1e-3,
            filter_hz: fs.filter_hz,
            lever_m: fs.tool_length_mm * 1e-3,
        }
    }
}

/// Samples kept between two calls of [`ForceSensor::take`] (a minute at 240 Hz), at least.
pub const MAX_KEPT: usize = 14_400;

/// The sensor's running state.
#[derive(Debug, Clone)]
pub struct ForceSensor {
    spec: SensorSpec,
    substep_s: f64,
    alpha: f64,
    substeps_per_sample: u32,
    count: u32,
    rng: ChaCha8Rng,
    bias: [f64; 6],
    drift: [f64; 6],
    filtered: Option<[f64; 6]>,
    samples: Vec<ForceSample>,
    produced: u64,
}

impl ForceSensor {
    /// A sensor stepped every `substep_s`, sampling every `substeps_per_sample` steps, its
    /// bias and noise drawn from `seed`.
    pub fn new(spec: SensorSpec, substep_s: f64, substeps_per_sample: u32, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut bias = [0.0; 6];
        for (i, b) in bias.iter_mut().enumerate() {
            let z: f64 = StandardNormal.sample(&mut rng);
            *b = z * spec.force_bias_n * if i < 3 { 1.0 } else { spec.lever_m };
        }
        let alpha = 1.0 - (-std::f64::consts::TAU * spec.filter_hz * substep_s).exp();
        Self {
            spec,
            substep_s,
            alpha,
            substeps_per_sample: substeps_per_sample.max(1),
            count: 0,
            rng,
            bias,
            drift: [0.0; 6],
            filtered: None,
            samples: Vec::new(),
            produced: 0,
        }
    }

    /// The bias drawn for this trial: force (N) then torque (N·m).
    pub fn bias(&self) -> [f64; 6] {
        self.bias
    }

    /// Samples produced so far.
    pub fn produced(&self) -> u64 {
        self.produced
    }

    /// One substep of the true wrench `truth` at `time_s`, the spindle running or not.
    pub fn step(&mut self, time_s: f64, truth: &Wrench, spindle_on: bool) {
        let spec = self.spec;
        // White noise before the filter, scaled so that the filter's output has the asked
        // deviation: a first-order filter keeps α/(2 − α) of a white variance.
        let gain = ((2.0 - self.alpha) / self.alpha).sqrt();
        let vibration = if spindle_on { spec.vibration_n } else { 0.0 };
        let walk = spec.force_drift_n_per_sqrt_s * self.substep_s.sqrt();
        let mut raw = [0.0; 6];
        for (i, value) in raw.iter_mut().enumerate() {
            let (truth, noise, scale) = if i < 3 {
                (truth.force_n[i], spec.force_noise_n, 1.0)
            } else {
                (truth.torque_n_m[i - 3], spec.torque_noise_n_m, spec.lever_m)
            };
            let sigma = (noise.powi(2) + (vibration * scale).powi(2)).sqrt() * gain;
            let white: f64 = StandardNormal.sample(&mut self.rng);
            let step: f64 = StandardNormal.sample(&mut self.rng);
            self.drift[i] += step * walk * scale;
            *value = truth + self.bias[i] + self.drift[i] + sigma * white;
        }
        let filtered = match self.filtered.as_mut() {
            None => self.filtered.insert(raw),
            Some(y) => {
                for (y, x) in y.iter_mut().zip(raw) {
                    *y += self.alpha * (x - *y);
                }
                y
            }
        };
        self.count += 1;
        if self.count == self.substeps_per_sample {
            self.count = 0;
            let q = |v: f64, step: f64| {
                if step > 0.0 {
                    (v / step).round() * step
                } else {
                    v
                }
            };
            let f = |i: usize| q(filtered[i], spec.force_resolution_n);
            let t = |i: usize| q(filtered[i], spec.torque_resolution_n_m);
            self.samples.push(ForceSample {
                time_s,
                wrench: Wrench {
                    force_n: [f(0), f(1), f(2)],
                    torque_n_m: [t(3), t(4), t(5)],
                },
            });
            self.produced += 1;
            // Nobody may be taking them (a platform ticked without observations): keep the
            // last `MAX_KEPT` at most, dropping the oldest in batches.
            if self.samples.len() > 2 * MAX_KEPT {
                self.samples.drain(..self.samples.len() - MAX_KEPT);
            }
        }
    }

    /// The samples since the last call, oldest first (the last [`MAX_KEPT`] to 2·`MAX_KEPT`
    /// of them when the calls are far apart).
    pub fn take(&mut self) -> Vec<ForceSample> {
        std::mem::take(&mut self.samples)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> SensorSpec {
        SensorSpec {
            force_noise_n: 3e-3,
            torque_noise_n_m: 1.5e-5,
            vibration_n: 0.0,
            force_bias_n: 0.05,
            force_drift_n_per_sqrt_s: 0.0,
            force_resolution_n: 1.0 / 320.0,
            torque_resolution_n_m: 1.0 / 64_000.0,
            filter_hz: 35.0,
            lever_m: 0.115,
        }
    }

    fn run(
        spec: SensorSpec,
        seconds: f64,
        truth: &Wrench,
        on: bool,
    ) -> (ForceSensor, Vec<ForceSample>) {
        let dt = 1.0 / 240.0;
        let mut sensor = ForceSensor::new(spec, dt, 1, 7);
        let mut out = Vec::new();
        for k in 0..(seconds / dt) as usize {
            sensor.step(k as f64 * dt, truth, on);
            out.extend(sensor.take());
        }
        (sensor, out)
    }

    fn mean_sd(v: &[f64]) -> (f64, f64) {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        (
            mean,
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt(),
        )
    }

    #[test]
    fn noise_bias_and_quantisation_match_the_spec() {
        let truth = Wrench {
            force_n: [0.1, -0.2, 1.0],
            torque_n_m: [0.0; 3],
        };
        let (sensor, samples) = run(spec(), 200.0, &truth, false);
        assert_eq!(sensor.produced(), samples.len() as u64);
        let bias = sensor.bias();
        for (axis, (truth, bias)) in truth.force_n.iter().zip(bias).enumerate() {
            let v: Vec<f64> = samples[10..]
                .iter()
                .map(|s| s.wrench.force_n[axis])
                .collect();
            let (mean, sd) = mean_sd(&v);
            // 48,000 correlated samples (filter time constant 4.5 ms ≈ 1 sample): the mean is
            // known to ≈ 3e-3/√48000 ≈ 14 µN; quantisation adds a uniform ±1.6 mN.
            let expected = truth + bias;
            assert!(
                (mean - expected).abs() < 2e-4,
                "axis {axis}: {mean} vs {expected}"
            );
            // sd² = noise² + resolution²/12 (quantisation of a spread signal).
            let expected_sd = (3e-3f64.powi(2) + (1.0f64 / 320.0).powi(2) / 12.0).sqrt();
            assert!(
                (sd - expected_sd).abs() / expected_sd < 0.05,
                "axis {axis}: sd {sd} vs {expected_sd}"
            );
            for x in &v {
                let counts = x * 320.0;
                assert!(
                    (counts - counts.round()).abs() < 1e-9,
                    "{x} is not a multiple of 1/320 N"
                );
            }
        }
        // The bias is drawn with the spec's spread (three axes of one trial: a loose check).
        assert!(
            bias[..3].iter().all(|b| b.abs() < 4.0 * 0.05)
                && bias[..3].iter().any(|b| b.abs() > 1e-3)
        );
    }

    #[test]
    fn vibration_adds_in_quadrature_and_the_filter_lags_a_step() {
        let zero = Wrench::default();
        let quiet = SensorSpec {
            force_bias_n: 0.0,
            force_resolution_n: 0.0,
            torque_resolution_n_m: 0.0,
            vibration_n: 4e-3,
            ..spec()
        };
        let (_, samples) = run(quiet, 100.0, &zero, true);
        let v: Vec<f64> = samples.iter().map(|s| s.wrench.force_n[2]).collect();
        let (_, sd) = mean_sd(&v);
        assert!(
            (sd - 5e-3).abs() / 5e-3 < 0.05,
            "sd {sd}: √(3² + 4²) = 5 mN expected"
        );
        // A 1 N step through a noiseless 35 Hz filter: 1 − e^(−2π·35·t) after t.
        let silent = SensorSpec {
            force_noise_n: 0.0,
            torque_noise_n_m: 0.0,
            vibration_n: 0.0,
            ..quiet
        };
        let dt = 1.0 / 240.0;
        let mut sensor = ForceSensor::new(silent, dt, 1, 1);
        sensor.step(0.0, &zero, false);
        let step = Wrench {
            force_n: [0.0, 0.0, 1.0],
            torque_n_m: [0.0; 3],
        };
        for k in 1..=3 {
            sensor.step(k as f64 * dt, &step, false);
        }
        let last = sensor.take().last().unwrap().wrench.force_n[2];
        let expected = 1.0 - (-std::f64::consts::TAU * 35.0 * 3.0 * dt).exp();
        assert!((last - expected).abs() < 1e-12, "{last} vs {expected}");
    }

    #[test]
    fn drift_walks_with_the_square_root_of_time() {
        let drifting = SensorSpec {
            force_noise_n: 0.0,
            torque_noise_n_m: 0.0,
            force_bias_n: 0.0,
            force_resolution_n: 0.0,
            torque_resolution_n_m: 0.0,
            force_drift_n_per_sqrt_s: 1e-3,
            ..spec()
        };
        // Over many independent sensors, the spread after 100 s is 1e-3·√100 = 10 mN.
        let dt = 1.0 / 240.0;
        let ends: Vec<f64> = (0..200)
            .map(|seed| {
                let mut s = ForceSensor::new(drifting, dt, 240, seed);
                for k in 0..24_000 {
                    s.step(k as f64 * dt, &Wrench::default(), false);
                }
                s.take().last().unwrap().wrench.force_n[0]
            })
            .collect();
        let (_, sd) = mean_sd(&ends);
        assert!((sd - 0.01).abs() < 0.0015, "sd {sd}");
    }
}
