//! What the force sensor saw while the burr passed one point: the input of a force-based
//! completion model (docs/design.md, "Methods").
//!
//! While the burr is in a point's zone (the nearest point to it) each contact reading is kept
//! with the path's depth under the surface sampled in that zone. When the burr leaves the zone
//! the pass becomes a window of [`BINS`] bins of consecutive readings, each the mean of its
//! readings' contact force, axial thrust and depth, scaled to be of order one. The arm is
//! position-controlled and compliant, so the depth alone overstates the cut by the lag (force
//! ÷ stiffness), and the force alone says how hard the cut was, not how deep: together they
//! say how deep the burr really went, and against the shell's thickness, how far through.

use serde::{Deserialize, Serialize};

use crate::circle::Circle;
use crate::contact::ThrustReading;

/// Bins of a window.
pub const BINS: usize = 16;
/// Channels of a bin: contact force, axial thrust, depth under the surface.
pub const CHANNELS: usize = 3;
/// Force channels are in units of this, newtons.
pub const FORCE_SCALE_N: f64 = 0.1;
/// The depth channel is in units of this, metres.
pub const DEPTH_SCALE_M: f64 = 1e-4;
/// A pass with fewer readings than this gives no window (the burr crossed the zone's edge).
pub const MIN_READINGS: usize = 2 * BINS;

/// One pass over one point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PassWindow {
    /// The point.
    pub point: usize,
    /// When the burr left its zone, seconds.
    pub time_s: f64,
    /// `features[b][k]`: bin b, channel k (force, thrust, depth; scaled), in time order.
    pub features: Vec<[f32; CHANNELS]>,
}

/// A window with the point's true completion once the pass was over, read from the
/// simulator's truth beside the loop: the force model's training data. A force estimator is
/// shown the window alone.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledWindow {
    /// The pass.
    pub window: PassWindow,
    /// Its point's true completion (`None` where the platform knows no truth).
    pub truth: Option<f64>,
}

/// Cuts the stream of readings into passes.
#[derive(Debug, Clone, PartialEq)]
pub struct PassWindows {
    circle: Circle,
    zone: Option<usize>,
    /// (force, thrust, depth) of the readings of the present pass, SI.
    readings: Vec<[f64; CHANNELS]>,
    /// Whether every reading of the pass had a surface.
    complete: bool,
}

impl PassWindows {
    /// For the points of `circle`.
    pub fn new(circle: Circle) -> Self {
        Self {
            circle,
            zone: None,
            readings: Vec::new(),
            complete: true,
        }
    }

    /// Takes one reading with the burr at `angle_rad`, the path `depth_m` under the surface
    /// sampled in that zone (`None` while the zone has no sample). Returns the window of the
    /// pass it ends, if the burr just left a zone whose every reading had a depth.
    pub fn push(
        &mut self,
        reading: &ThrustReading,
        angle_rad: f64,
        depth_m: Option<f64>,
    ) -> Option<PassWindow> {
        let zone = self.circle.nearest(angle_rad);
        let mut finished = None;
        if self.zone != Some(zone) {
            if let Some(previous) = self.zone {
                finished = self.finish(previous, reading.time_s);
            }
            self.zone = Some(zone);
            self.readings.clear();
            self.complete = true;
        }
        match depth_m {
            Some(d) => self.readings.push([reading.force_n, reading.thrust_n, d]),
            None => self.complete = false,
        }
        finished
    }

    fn finish(&self, point: usize, time_s: f64) -> Option<PassWindow> {
        if !self.complete || self.readings.len() < MIN_READINGS {
            return None;
        }
        Some(PassWindow {
            point,
            time_s,
            features: bin(&self.readings),
        })
    }
}

/// Means of [`BINS`] runs of consecutive readings, scaled.
pub fn bin(readings: &[[f64; CHANNELS]]) -> Vec<[f32; CHANNELS]> {
    let n = readings.len();
    let scale = [FORCE_SCALE_N, FORCE_SCALE_N, DEPTH_SCALE_M];
    (0..BINS)
        .map(|b| {
            let (from, to) = (b * n / BINS, ((b + 1) * n / BINS).max(b * n / BINS + 1));
            let run = &readings[from..to.min(n)];
            std::array::from_fn(|k| {
                (run.iter().map(|r| r[k]).sum::<f64>() / run.len() as f64 / scale[k]) as f32
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use super::*;

    fn reading(k: usize, force: f64) -> ThrustReading {
        ThrustReading {
            time_s: k as f64 / 240.0,
            thrust_n: 0.5 * force,
            force_n: force,
            in_contact: true,
        }
    }

    #[test]
    fn a_pass_becomes_a_window_when_the_burr_leaves_its_zone() {
        let mut windows = PassWindows::new(Circle::new(30, 8e-3).unwrap());
        let zone = TAU / 30.0;
        // 200 readings across point 1's zone (6° to 18°), the force rising, 150 µm deep.
        let mut found = Vec::new();
        for k in 0..200 {
            let angle = 0.5 * zone + zone * k as f64 / 200.0 + 1e-9;
            let force = 0.02 + 0.1 * k as f64 / 200.0;
            found.extend(windows.push(&reading(k, force), angle, Some(150e-6)));
        }
        assert!(found.is_empty(), "still in the zone");
        let w = windows
            .push(&reading(200, 0.0), 1.6 * zone, Some(150e-6))
            .expect("left it");
        assert_eq!(w.point, 1);
        assert_eq!(w.features.len(), BINS);
        // The first bin's force is the mean of its readings (k = 0..12: 20.3 mN), in units of
        // 0.1 N; the last (k = 187..200: 116.5 mN); the depth 1.5.
        assert!(
            (w.features[0][0] - 0.2275).abs() < 1e-4,
            "{:?}",
            w.features[0]
        );
        assert!(
            (w.features[BINS - 1][0] - 1.165).abs() < 1e-4,
            "{:?}",
            w.features[BINS - 1]
        );
        assert!((w.features[3][1] - 0.5 * w.features[3][0]).abs() < 1e-6);
        assert!(w.features.iter().all(|f| (f[2] - 1.5).abs() < 1e-5));
    }

    #[test]
    fn a_pass_without_a_surface_or_too_short_gives_nothing() {
        let zone = TAU / 30.0;
        let mut windows = PassWindows::new(Circle::new(30, 8e-3).unwrap());
        for k in 0..100 {
            let depth = (k != 50).then_some(100e-6);
            windows.push(&reading(k, 0.05), zone + 1e-3 * k as f64 / 100.0, depth);
        }
        assert_eq!(
            windows.push(&reading(100, 0.05), 2.0 * zone, Some(1e-4)),
            None
        );
        for k in 0..(MIN_READINGS - 2) {
            windows.push(&reading(k, 0.05), 2.0 * zone, Some(1e-4));
        }
        assert_eq!(
            windows.push(&reading(0, 0.05), 3.0 * zone, Some(1e-4)),
            None
        );
    }
}
