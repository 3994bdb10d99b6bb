//! The burr's contact with the shell, read from the force/torque sensor.
//!
//! The drill axis is the sensor's z ([`crate::force`]), and the drill's orientation is held
//! fixed while it drills, so the handpiece's weight and the sensor's bias add a constant to the
//! axial force. The monitor takes that constant as the mean of the first samples (a tare
//! while the burr is still in the air: every method starts the burr above the shell), and
//! reads the thrust as the axial force's rise above it, averaged over a short window to beat
//! the noise. The tare also measures the noise: the threshold is a number of standard
//! deviations of the window's mean over the tare (so the filter's correlation between samples
//! is counted as it is), whatever the sensor. The burr is in contact while the thrust stays
//! above the threshold; it leaves contact when the thrust falls below half of it (hysteresis,
//! so noise at the threshold does not chatter).
//!
//! The thrust is the axial share of the contact force only: with the drill leaning, a groove
//! wall can push the burr hard across its axis. The reading also gives the whole contact
//! force, the window's mean force vector less the tare's, for what depends on how hard the
//! burr is pressed whatever the direction (the trepan method's force-limited feed).

use std::collections::VecDeque;

use crate::force::ForceSample;

/// How the thrust is read and when it counts as contact, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    /// The tare: the first samples over this long give the baseline and the noise, seconds.
    pub tare_s: f64,
    /// Length of the averaging window, seconds.
    pub window_s: f64,
    /// The threshold in standard deviations of the window's mean.
    pub sigmas: f64,
    /// The threshold never falls below this, newtons.
    pub min_threshold_n: f64,
}

impl Default for ContactParams {
    /// A 1 s tare, a 1/30 s window (the burr moves 67 µm at 2 mm/s), six standard
    /// deviations (five gave one false contact in 1000 s of noise, the tare's estimate of the
    /// noise being itself uncertain), at least 10 mN (drilling an eggshell takes about 60 mN).
    fn default() -> Self {
        Self {
            tare_s: 1.0,
            window_s: 1.0 / 30.0,
            sigmas: 6.0,
            min_threshold_n: 0.010,
        }
    }
}

/// One thrust reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustReading {
    /// The sample's platform time, seconds.
    pub time_s: f64,
    /// The window's mean thrust above the tare, newtons (positive: the shell pushes back).
    pub thrust_n: f64,
    /// The magnitude of the window's mean force less the tare's, newtons.
    pub force_n: f64,
    /// Whether the burr is in contact.
    pub in_contact: bool,
}

/// What the tare found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tare {
    /// The force's mean vector in the sensor frame, newtons (its z: the axial force's).
    pub baseline_force_n: [f64; 3],
    /// Samples per window.
    pub window_samples: usize,
    /// Standard deviation of the window's mean, newtons.
    pub window_std_n: f64,
    /// The contact threshold, newtons.
    pub threshold_n: f64,
}

/// Tare, smoothing and hysteresis over the sensor's stream.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrustMonitor {
    params: ContactParams,
    first_time_s: Option<f64>,
    tare_values: Vec<f64>,
    tare_force_sum: [f64; 3],
    tare: Option<Tare>,
    window: VecDeque<[f64; 3]>,
    window_sum: [f64; 3],
    in_contact: bool,
}

impl ThrustMonitor {
    /// A monitor before its tare.
    pub fn new(params: ContactParams) -> Self {
        Self {
            params,
            first_time_s: None,
            tare_values: Vec::new(),
            tare_force_sum: [0.0; 3],
            tare: None,
            window: VecDeque::new(),
            window_sum: [0.0; 3],
            in_contact: false,
        }
    }

    /// The tare, once done.
    pub fn tare(&self) -> Option<Tare> {
        self.tare
    }

    fn finish_tare(&self, duration_s: f64) -> Tare {
        let values = &self.tare_values;
        let n = values.len().max(1);
        let baseline_force_n = self.tare_force_sum.map(|f| f / n as f64);
        let baseline_n = baseline_force_n[2];
        let rate = n as f64 / duration_s.max(1e-9);
        let window_samples = ((self.params.window_s * rate).round() as usize).clamp(1, n);
        let means: Vec<f64> = values
            .windows(window_samples)
            .map(|w| w.iter().sum::<f64>() / window_samples as f64)
            .collect();
        let window_std_n = if means.len() > 1 {
            (means.iter().map(|m| (m - baseline_n).powi(2)).sum::<f64>() / (means.len() - 1) as f64)
                .sqrt()
        } else {
            0.0
        };
        Tare {
            baseline_force_n,
            window_samples,
            window_std_n,
            threshold_n: (self.params.sigmas * window_std_n).max(self.params.min_threshold_n),
        }
    }

    /// Takes one sample; a reading once the tare is done and the window is full.
    pub fn push(&mut self, sample: &ForceSample) -> Option<ThrustReading> {
        let axial = sample.wrench.force_n[2];
        let first = *self.first_time_s.get_or_insert(sample.time_s);
        let Some(tare) = self.tare else {
            if sample.time_s - first < self.params.tare_s || self.tare_values.is_empty() {
                self.tare_values.push(axial);
                for (sum, f) in self.tare_force_sum.iter_mut().zip(sample.wrench.force_n) {
                    *sum += f;
                }
                return None;
            }
            self.tare = Some(self.finish_tare(sample.time_s - first));
            self.tare_values = Vec::new();
            return self.push(sample);
        };
        let force = sample.wrench.force_n;
        self.window.push_back(force);
        for (sum, f) in self.window_sum.iter_mut().zip(force) {
            *sum += f;
        }
        if self.window.len() > tare.window_samples {
            let old = self.window.pop_front().unwrap_or([0.0; 3]);
            for (sum, f) in self.window_sum.iter_mut().zip(old) {
                *sum -= f;
            }
        }
        if self.window.len() < tare.window_samples {
            return None;
        }
        let count = self.window.len() as f64;
        let rise: [f64; 3] =
            std::array::from_fn(|k| self.window_sum[k] / count - tare.baseline_force_n[k]);
        // Contact pushes the burr back toward the handpiece: along −z of the sensor.
        let mean = tare.baseline_force_n[2] - self.window_sum[2] / count;
        let level = if self.in_contact { 0.5 } else { 1.0 } * tare.threshold_n;
        self.in_contact = mean >= level;
        Some(ThrustReading {
            time_s: sample.time_s,
            thrust_n: mean,
            force_n: rise.iter().map(|f| f * f).sum::<f64>().sqrt(),
            in_contact: self.in_contact,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::force::Wrench;

    const HZ: f64 = 240.0;
    const NOISE: f64 = 0.006;

    fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
        let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
        (-2.0 * u.ln()).sqrt() * (TAU * v).cos()
    }

    fn sample(t: f64, axial: f64) -> ForceSample {
        ForceSample {
            time_s: t,
            wrench: Wrench {
                force_n: [0.3, -0.2, axial],
                torque_n_m: [0.0; 3],
            },
        }
    }

    /// Feeds `thrust(t)` for `seconds` on a 1.2 N weight with white noise; the readings.
    fn run(seconds: f64, seed: u64, thrust: impl Fn(f64) -> f64) -> Vec<ThrustReading> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut monitor = ThrustMonitor::new(ContactParams::default());
        (0..(seconds * HZ) as usize)
            .filter_map(|k| {
                let t = k as f64 / HZ;
                monitor.push(&sample(t, 1.2 - thrust(t) + NOISE * gaussian(&mut rng)))
            })
            .collect()
    }

    #[test]
    fn the_tare_measures_the_noise_and_contact_starts_at_the_threshold() {
        // The tare's baseline and window.
        let mut monitor = ThrustMonitor::new(ContactParams::default());
        for k in 0..241 {
            monitor.push(&sample(
                k as f64 / HZ,
                1.2 + NOISE * (if k % 2 == 0 { 1.0 } else { -1.0 }),
            ));
        }
        let tare = monitor.tare().expect("tare after 1 s");
        assert_eq!(tare.window_samples, 8);
        assert!((tare.baseline_force_n[2] - 1.2).abs() < 1e-4, "{tare:?}");
        // Alternating ±6 mN averages to 0 over an even window: the floor of 10 mN holds.
        assert_eq!(tare.threshold_n, 0.010);
        // Thrust ramps from 0 at 2 s by 40 mN/s: the threshold is crossed near
        // 2 s + threshold / 40 mN/s, late by at most the window's half-length and the noise.
        let readings = run(4.0, 1, |t| (t - 2.0).max(0.0) * 0.040);
        let first = readings.iter().find(|r| r.in_contact).expect("contact");
        let threshold = 6.0 * NOISE / 8f64.sqrt();
        let expected = 2.0 + threshold / 0.040;
        assert!(
            (first.time_s - expected).abs() < 0.15,
            "contact at {} s, expected {expected} s",
            first.time_s
        );
        assert!(readings.iter().all(|r| r.time_s >= 1.0));
    }

    #[test]
    fn noise_alone_never_reads_as_contact() {
        // 1000 windows of 1 s of noise after each tare: no false contact at six sigma.
        let alarms = (0..1000)
            .filter(|&seed| run(2.0, seed, |_| 0.0).iter().any(|r| r.in_contact))
            .count();
        assert_eq!(alarms, 0);
    }

    #[test]
    fn a_push_across_the_axis_is_force_and_not_thrust() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut monitor = ThrustMonitor::new(ContactParams::default());
        let mut last = None;
        for k in 0..(3.0 * HZ) as usize {
            let t = k as f64 / HZ;
            let push = if t > 2.0 { 0.08 } else { 0.0 };
            let mut s = sample(t, 1.2 + NOISE * gaussian(&mut rng));
            s.wrench.force_n[0] += push;
            last = monitor.push(&s).or(last);
        }
        let last = last.expect("readings");
        assert!((last.force_n - 0.08).abs() < 0.01, "{last:?}");
        assert!(last.thrust_n.abs() < 0.01 && !last.in_contact, "{last:?}");
    }

    #[test]
    fn contact_ends_below_the_release() {
        let readings = run(6.0, 3, |t| if (2.0..4.0).contains(&t) { 0.06 } else { 0.0 });
        let inside = readings.iter().filter(|r| (2.2..3.9).contains(&r.time_s));
        assert!(inside.clone().all(|r| r.in_contact));
        assert!(
            readings
                .iter()
                .filter(|r| r.time_s > 4.2)
                .all(|r| !r.in_contact)
        );
        let mean: f64 = inside.clone().map(|r| r.thrust_n).sum::<f64>() / inside.count() as f64;
        assert!((mean - 0.06).abs() < 0.002, "{mean}");
    }
}
