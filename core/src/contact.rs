//! The burr's contact with the shell, read from the force/torque sensor.
//!
//! The drill axis is the sensor's z ([`crate::force`]), and the drill's orientation is held
//! fixed while it drills, so the handpiece's weight and the sensor's bias add a constant to the
//! force. The monitor takes that constant as the mean of the first samples (a tare while the
//! burr is still in the air: every method starts the burr above the shell), and reads the
//! contact force as the window-averaged force vector's rise above it, and the thrust as that
//! rise's axial share. The tare also measures the noise: the threshold is a number of standard
//! deviations of the window's mean over the tare, on the noisiest axis (so the filter's
//! correlation between samples is counted as it is, whatever the sensor). The burr is in
//! contact while the contact force's magnitude stays above the threshold; it leaves contact
//! when it falls below half of it (hysteresis, so noise at the threshold does not chatter).
//!
//! **The weight turns with the tool.** The controller holds the drill's axis, not its turn
//! about the axis, and the wrist turns a few degrees about it over a lap: the weight's share
//! across the axis (about 1 N at a 55° lean) swings through the sensor's x and y by as much as
//! drilling pushes (see docs/experiments/2026-12-21-contact-fix.md). So the weight is kept in
//! the arm's base frame, where it does not move (straight down: the base stands level), and
//! turned into the sensor's frame at each sample with the tool's orientation there (from the
//! joint positions), and the sensor's bias is kept in the sensor's frame. With the handpiece's
//! weight known ([`ContactParams::tool_weight_n`], a scale's figure) the tare separates the
//! two; without it the whole tare is taken as weight and the bias turns with the tool, an error
//! of bias × angle, enough on a steep egg to read as contact in the air.
//!
//! Contact is read on the whole force, not the thrust: with the drill leaning, a groove wall
//! pushes the burr across its axis, and the axial share can fall below the threshold while the
//! burr cuts. Read on the thrust, contact comes and goes mid-cut, and each false "first
//! contact" puts a surface sample below the shell (see
//! docs/experiments/2026-12-21-contact-fix.md). The magnitude of a mean-zero vector whose axes
//! each have at most σ exceeds kσ no more often than a χ with three degrees of freedom does
//! (k = 6: about 10⁻⁷ per window).

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector3};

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
    /// The weight hung on the sensor (the handpiece), newtons, if known.
    pub tool_weight_n: Option<f64>,
}

impl Default for ContactParams {
    /// A 1 s tare, a 1/30 s window (the burr moves 67 µm at 2 mm/s), six standard
    /// deviations (fewer give false contacts in long noise, the tare's estimate of the noise
    /// being itself uncertain), at least 10 mN (well under what drilling an eggshell takes),
    /// the tool's weight unknown (see docs/experiments/2026-12-21-contact-fix.md).
    fn default() -> Self {
        Self {
            tare_s: 1.0,
            window_s: 1.0 / 30.0,
            sigmas: 6.0,
            min_threshold_n: 0.010,
            tool_weight_n: None,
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
    /// The weight in the arm's base frame, newtons (without a known weight: the tare's mean,
    /// the bias with it).
    pub weight_base_n: [f64; 3],
    /// The sensor's bias in its own frame, newtons (zero without a known weight).
    pub bias_n: [f64; 3],
    /// Samples per window.
    pub window_samples: usize,
    /// Standard deviation of the window's mean on the noisiest axis, newtons.
    pub window_std_n: f64,
    /// The contact threshold, newtons.
    pub threshold_n: f64,
}

/// Tare, smoothing and hysteresis over the sensor's stream.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrustMonitor {
    params: ContactParams,
    first_time_s: Option<f64>,
    /// The tare's samples: the force and the tool's orientation.
    tare_samples: Vec<(Vector3<f64>, UnitQuaternion<f64>)>,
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
            tare_samples: Vec::new(),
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
        let samples = &self.tare_samples;
        let n = samples.len().max(1);
        let (weight_base, bias) = match self.params.tool_weight_n {
            Some(w) => {
                let weight = Vector3::new(0.0, 0.0, -w);
                let bias = samples
                    .iter()
                    .map(|(f, tool)| f - tool.inverse() * weight)
                    .sum::<Vector3<f64>>()
                    / n as f64;
                (weight, bias)
            }
            None => (
                samples
                    .iter()
                    .map(|(f, tool)| tool * f)
                    .sum::<Vector3<f64>>()
                    / n as f64,
                Vector3::zeros(),
            ),
        };
        let residuals: Vec<Vector3<f64>> = samples
            .iter()
            .map(|(f, tool)| f - bias - tool.inverse() * weight_base)
            .collect();
        let rate = n as f64 / duration_s.max(1e-9);
        let window_samples = ((self.params.window_s * rate).round() as usize).clamp(1, n);
        let axis_std = |k: usize| {
            let means: Vec<f64> = residuals
                .windows(window_samples)
                .map(|w| w.iter().map(|r| r[k]).sum::<f64>() / window_samples as f64)
                .collect();
            if means.len() > 1 {
                (means.iter().map(|m| m * m).sum::<f64>() / (means.len() - 1) as f64).sqrt()
            } else {
                0.0
            }
        };
        let window_std_n = (0..3).map(axis_std).fold(0.0, f64::max);
        Tare {
            weight_base_n: weight_base.into(),
            bias_n: bias.into(),
            window_samples,
            window_std_n,
            threshold_n: (self.params.sigmas * window_std_n).max(self.params.min_threshold_n),
        }
    }

    /// Takes one sample, with `tool` the sensor's orientation in the arm's base frame at its
    /// time; a reading once the tare is done and the window is full.
    pub fn push(
        &mut self,
        sample: &ForceSample,
        tool: &UnitQuaternion<f64>,
    ) -> Option<ThrustReading> {
        let force: Vector3<f64> = sample.wrench.force_n.into();
        let first = *self.first_time_s.get_or_insert(sample.time_s);
        let Some(tare) = self.tare else {
            if sample.time_s - first < self.params.tare_s || self.tare_samples.is_empty() {
                self.tare_samples.push((force, *tool));
                return None;
            }
            self.tare = Some(self.finish_tare(sample.time_s - first));
            self.tare_samples = Vec::new();
            return self.push(sample, tool);
        };
        let weight: Vector3<f64> = tare.weight_base_n.into();
        let bias: Vector3<f64> = tare.bias_n.into();
        let rise = force - bias - tool.inverse() * weight;
        self.window.push_back(rise.into());
        for (sum, f) in self.window_sum.iter_mut().zip(rise.iter()) {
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
        let rise: [f64; 3] = std::array::from_fn(|k| self.window_sum[k] / count);
        let force_n = rise.iter().map(|f| f * f).sum::<f64>().sqrt();
        let level = if self.in_contact { 0.5 } else { 1.0 } * tare.threshold_n;
        self.in_contact = force_n >= level;
        Some(ThrustReading {
            time_s: sample.time_s,
            // Contact pushes the burr back toward the handpiece: along −z of the sensor.
            thrust_n: -rise[2],
            force_n,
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
                monitor.push(
                    &sample(t, 1.2 - thrust(t) + NOISE * gaussian(&mut rng)),
                    &UnitQuaternion::identity(),
                )
            })
            .collect()
    }

    #[test]
    fn the_tare_measures_the_noise_and_contact_starts_at_the_threshold() {
        // The tare's baseline and window.
        let mut monitor = ThrustMonitor::new(ContactParams::default());
        for k in 0..241 {
            monitor.push(
                &sample(
                    k as f64 / HZ,
                    1.2 + NOISE * (if k % 2 == 0 { 1.0 } else { -1.0 }),
                ),
                &UnitQuaternion::identity(),
            );
        }
        let tare = monitor.tare().expect("tare after 1 s");
        assert_eq!(tare.window_samples, 8);
        assert!((tare.weight_base_n[2] - 1.2).abs() < 1e-4, "{tare:?}");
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
    fn a_push_across_the_axis_is_contact_force_and_not_thrust() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut monitor = ThrustMonitor::new(ContactParams::default());
        let mut last = None;
        for k in 0..(3.0 * HZ) as usize {
            let t = k as f64 / HZ;
            let push = if t > 2.0 { 0.08 } else { 0.0 };
            let mut s = sample(t, 1.2 + NOISE * gaussian(&mut rng));
            s.wrench.force_n[0] += push;
            last = monitor.push(&s, &UnitQuaternion::identity()).or(last);
        }
        let last = last.expect("readings");
        assert!((last.force_n - 0.08).abs() < 0.01, "{last:?}");
        // A groove wall pushing the burr sideways: in contact, with no thrust to speak of.
        assert!(last.thrust_n.abs() < 0.01 && last.in_contact, "{last:?}");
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

    /// A 1.2 N handpiece leaning 55° with the tool turning `turn(t)` about its axis: the
    /// sensor's reading of the weight alone, with `bias` and noise on every axis.
    fn leaning_with(
        seconds: f64,
        seed: u64,
        params: ContactParams,
        bias: Vector3<f64>,
        turn: impl Fn(f64) -> f64,
    ) -> Vec<ThrustReading> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut monitor = ThrustMonitor::new(params);
        let lean = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 55f64.to_radians());
        let weight = Vector3::new(0.0, 0.0, -1.2);
        (0..(seconds * HZ) as usize)
            .filter_map(|k| {
                let t = k as f64 / HZ;
                let tool = lean * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn(t));
                let f = tool.inverse() * weight
                    + bias
                    + Vector3::from_fn(|_, _| NOISE / 3f64.sqrt() * gaussian(&mut rng));
                monitor.push(
                    &ForceSample {
                        time_s: t,
                        wrench: Wrench::new(f, Vector3::zeros()),
                    },
                    &tool,
                )
            })
            .collect()
    }

    fn leaning(seconds: f64, seed: u64, turn: impl Fn(f64) -> f64) -> Vec<ThrustReading> {
        leaning_with(
            seconds,
            seed,
            ContactParams::default(),
            Vector3::zeros(),
            turn,
        )
    }

    #[test]
    fn a_known_weight_keeps_the_bias_from_turning_with_the_tool() {
        // A 50 mN bias on each axis and a 15° turn: taken as weight, the bias turns and reads
        // (|b_xy| 71 mN × 0.26 rad = 18 mN); with the handpiece's weight known it stays put.
        let bias = Vector3::new(0.05, 0.05, 0.05);
        let turn = |t: f64| (t - 1.0).max(0.0) * 1.5f64.to_radians();
        let worst =
            |readings: Vec<ThrustReading>| readings.iter().map(|r| r.force_n).fold(0.0, f64::max);
        let unknown = worst(leaning_with(11.0, 6, ContactParams::default(), bias, turn));
        assert!(unknown > 0.012, "{unknown} N");
        let known = ContactParams {
            tool_weight_n: Some(1.2),
            ..ContactParams::default()
        };
        let known = worst(leaning_with(11.0, 6, known, bias, turn));
        assert!(known < 0.008, "{known} N");
    }

    #[test]
    fn the_weight_turning_with_the_tool_is_not_contact() {
        // 4° about the axis over 10 s swings the weight's lateral 0.98 N by 69 mN in the
        // sensor's frame; turned with the tool, the tare takes it all out.
        let readings = leaning(11.0, 5, |t| (t - 1.0).max(0.0) * 0.4f64.to_radians());
        let worst = readings.iter().map(|r| r.force_n).fold(0.0, f64::max);
        assert!(worst < 0.010, "{worst} N");
        assert!(readings.iter().all(|r| !r.in_contact));
        // Without the tool's orientation (a tare fixed in the sensor frame) it would read
        // as contact: the effect is real, not an artefact of the test.
        let lean = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 55f64.to_radians());
        let lateral = (lean.inverse() * Vector3::new(0.0, 0.0, -1.2)).xy().norm();
        assert!(lateral * 4f64.to_radians() > 0.05);
    }

    #[test]
    fn noise_on_every_axis_never_reads_as_contact() {
        // The threshold is set on the noisiest axis: the magnitude of three axes' noise stays
        // under it (χ with three degrees of freedom over six: about 10⁻⁷ per window).
        let alarms = (0..1000)
            .filter(|&seed| leaning(2.0, seed, |_| 0.0).iter().any(|r| r.in_contact))
            .count();
        assert_eq!(alarms, 0);
    }
}
