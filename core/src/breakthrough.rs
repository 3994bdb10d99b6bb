//! The burr breaking through the shell, read from the contact force.
//!
//! The arm is position-controlled and compliant, so while the burr cuts it presses on the
//! shell with the force the cut needs, the command running ahead of the cut by force ÷
//! stiffness. When the ligament under the burr gives way that stored lead is released at once
//! and the force falls to what the soft membrane pushes back with: a drop of most of the force
//! within the time the arm takes to settle (tens of milliseconds). Cutting itself changes the
//! force smoothly: the path's heights are a spline, so from one zone of the circle to the
//! next the interference, and with it the force, changes over the zone's length (0.8 s at
//! 2 mm/s). The detector fires on a fall from a peak of at least `min_peak_n` to at most
//! `drop_fraction` of it within `drop_window_s`, and then stays quiet for `refractory_s`.

use std::collections::VecDeque;

use crate::contact::ThrustReading;

/// When a fall of the force counts as a breakthrough, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakthroughParams {
    /// The fall must happen within this long, seconds.
    pub drop_window_s: f64,
    /// ... down to at most this share of the peak ...
    pub drop_fraction: f64,
    /// ... from a peak of at least this, newtons.
    pub min_peak_n: f64,
    /// After firing, the detector waits this long, seconds.
    pub refractory_s: f64,
}

impl Default for BreakthroughParams {
    /// 0.15 s: the settling (≈ 50 ms on the nominal arm), the sensor's 35 Hz filter and the
    /// contact monitor's 1/30 s window, with margin. A fall to 30 % of the peak: the membrane
    /// pushes back far less than the shell did. A peak of 30 mN: three times the contact
    /// threshold's floor, and well under the force drilling an eggshell takes.
    fn default() -> Self {
        Self {
            drop_window_s: 0.15,
            drop_fraction: 0.3,
            min_peak_n: 0.030,
            refractory_s: 0.5,
        }
    }
}

/// One detected breakthrough.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breakthrough {
    /// When it was detected (the reading's time), seconds.
    pub time_s: f64,
    /// The force before the fall, newtons.
    pub peak_n: f64,
    /// The force after it, newtons.
    pub force_n: f64,
}

/// Watches the contact force for a breakthrough's fall.
#[derive(Debug, Clone, PartialEq)]
pub struct BreakthroughDetector {
    params: BreakthroughParams,
    /// (time, force) over the last `drop_window_s`, with the running maximum at the front
    /// (a monotone queue: each entry is larger than every later one).
    peaks: VecDeque<(f64, f64)>,
    quiet_until_s: f64,
}

impl BreakthroughDetector {
    /// A detector that has seen nothing.
    pub fn new(params: BreakthroughParams) -> Self {
        Self {
            params,
            peaks: VecDeque::new(),
            quiet_until_s: f64::NEG_INFINITY,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &BreakthroughParams {
        &self.params
    }

    /// Takes one reading of the contact monitor (its `force_n`, readings in time order);
    /// returns the breakthrough it completes, if any.
    pub fn push(&mut self, reading: &ThrustReading) -> Option<Breakthrough> {
        let (t, f) = (reading.time_s, reading.force_n);
        while self
            .peaks
            .front()
            .is_some_and(|&(time, _)| time < t - self.params.drop_window_s)
        {
            self.peaks.pop_front();
        }
        let peak = self.peaks.front().map(|&(_, p)| p);
        while self.peaks.back().is_some_and(|&(_, p)| p <= f) {
            self.peaks.pop_back();
        }
        self.peaks.push_back((t, f));
        let peak_n = peak?;
        if t < self.quiet_until_s
            || peak_n < self.params.min_peak_n
            || f > self.params.drop_fraction * peak_n
        {
            return None;
        }
        self.quiet_until_s = t + self.params.refractory_s;
        self.peaks.clear();
        Some(Breakthrough {
            time_s: t,
            peak_n,
            force_n: f,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(time_s: f64, force_n: f64) -> ThrustReading {
        ThrustReading {
            time_s,
            thrust_n: force_n,
            force_n,
            in_contact: force_n > 0.01,
        }
    }

    fn detections(force: impl Fn(f64) -> f64, seconds: f64) -> Vec<Breakthrough> {
        let mut detector = BreakthroughDetector::new(BreakthroughParams::default());
        (0..(seconds * 240.0) as usize)
            .filter_map(|k| {
                let t = k as f64 / 240.0;
                detector.push(&reading(t, force(t)))
            })
            .collect()
    }

    #[test]
    fn a_sudden_fall_fires_once_and_a_slow_one_never() {
        // 80 mN falling to 5 mN with a 20 ms time constant at 2 s.
        let sudden = |t: f64| {
            if t < 2.0 {
                0.08
            } else {
                0.005 + 0.075 * (-(t - 2.0) / 0.02).exp()
            }
        };
        let found = detections(sudden, 4.0);
        assert_eq!(found.len(), 1, "{found:?}");
        // 80 mN → 24 mN (30 %) takes 20 ms · ln(75/19) ≈ 27 ms.
        assert!(
            (found[0].time_s - 2.0) > 0.02 && (found[0].time_s - 2.0) < 0.04,
            "{found:?}"
        );
        assert!((found[0].peak_n - 0.08).abs() < 1e-12);
        // The same fall over a zone's length (0.8 s, linear) is cutting, not a breakthrough.
        let slow = |t: f64| 0.08 - 0.075 * ((t - 2.0) / 0.8).clamp(0.0, 1.0);
        assert!(detections(slow, 4.0).is_empty());
    }

    #[test]
    fn a_fall_from_below_the_minimum_peak_is_ignored() {
        let small = |t: f64| if t < 2.0 { 0.02 } else { 0.0 };
        assert!(detections(small, 4.0).is_empty());
    }

    #[test]
    fn the_refractory_time_keeps_a_chattering_fall_to_one_detection() {
        // Force that falls, recovers and falls again every 0.1 s for a second.
        let chatter = |t: f64| {
            if (2.0..3.0).contains(&t) && (t * 10.0).fract() > 0.5 {
                0.0
            } else {
                0.06
            }
        };
        let found = detections(chatter, 4.0);
        assert_eq!(
            found.len(),
            2,
            "one at 2.05 s, one after the 0.5 s refractory: {found:?}"
        );
    }
}
