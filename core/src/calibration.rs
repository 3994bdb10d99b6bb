//! How far a completion reading can be believed: the reliability of readings against the
//! truth (the calibration curve and its expected calibration error), and an isotonic
//! calibration fitted to held-out pairs by pooling adjacent violators (PAV), applied as a
//! monotone piecewise-linear map.
//!
//! A reading is calibrated when, among the readings near r, the truth averages r. The network
//! reads the groove's floor low (docs/network.md), which the curve shows as a bin above 0.9
//! whose mean truth exceeds its mean reading.

use serde::{Deserialize, Serialize};

/// Why a calibration cannot be made or read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Nothing to fit.
    #[error("no (reading, truth) pairs to fit a calibration to")]
    Empty,
    /// A value outside [0, 1].
    #[error("{what} {index} is {value}, not a completion in [0, 1]")]
    OutOfRange {
        /// `reading` or `truth`.
        what: &'static str,
        /// Its position.
        index: usize,
        /// The value.
        value: f64,
    },
    /// Knots of a stored calibration whose readings do not rise.
    #[error("knot {index}: readings must rise strictly ({previous} then {value})")]
    ReadingsNotRising {
        /// The knot.
        index: usize,
        /// The reading before it.
        previous: f64,
        /// Its reading.
        value: f64,
    },
    /// Knots of a stored calibration whose truths fall.
    #[error(
        "knot {index}: a calibration never lowers a truth as the reading rises ({previous} then {value})"
    )]
    TruthsFalling {
        /// The knot.
        index: usize,
        /// The truth before it.
        previous: f64,
        /// Its truth.
        value: f64,
    },
    /// Knot lists of different lengths.
    #[error("{readings} knot readings but {truths} knot truths")]
    Mismatch {
        /// Readings given.
        readings: usize,
        /// Truths given.
        truths: usize,
    },
}

/// A monotone map from a reading to the truth it stands for, through knots (reading, truth)
/// with rising readings and non-falling truths; linear between knots, flat beyond the ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Knots", into = "Knots")]
pub struct Calibration {
    readings: Vec<f64>,
    truths: Vec<f64>,
}

/// A calibration as stored (`calibration.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Knots {
    readings: Vec<f64>,
    truths: Vec<f64>,
}

impl TryFrom<Knots> for Calibration {
    type Error = CalibrationError;

    fn try_from(k: Knots) -> Result<Self, Self::Error> {
        Calibration::from_knots(k.readings, k.truths)
    }
}

impl From<Calibration> for Knots {
    fn from(c: Calibration) -> Self {
        Knots {
            readings: c.readings,
            truths: c.truths,
        }
    }
}

impl Calibration {
    /// The isotonic regression of truth on reading over `pairs` (reading, truth), by pooling
    /// adjacent violators: the non-decreasing step function closest to the truths in squared
    /// error. Each pooled block becomes a knot at its mean reading and mean truth.
    pub fn fit(pairs: &[(f64, f64)]) -> Result<Calibration, CalibrationError> {
        if pairs.is_empty() {
            return Err(CalibrationError::Empty);
        }
        for (index, &(r, t)) in pairs.iter().enumerate() {
            check_unit("reading", index, r)?;
            check_unit("truth", index, t)?;
        }
        let mut sorted = pairs.to_vec();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Blocks: (sum of readings, sum of truths, count, last reading). Equal readings start
        // pooled, so knot readings rise.
        let mut blocks: Vec<(f64, f64, f64, f64)> = Vec::new();
        for (r, t) in sorted {
            match blocks.last_mut() {
                Some(last) if last.3 == r => {
                    last.0 += r;
                    last.1 += t;
                    last.2 += 1.0;
                }
                _ => blocks.push((r, t, 1.0, r)),
            }
            while blocks.len() >= 2 {
                let (b, a) = (blocks[blocks.len() - 1], blocks[blocks.len() - 2]);
                if a.1 / a.2 <= b.1 / b.2 {
                    break;
                }
                blocks.pop();
                let last = blocks.last_mut().expect("two blocks");
                *last = (a.0 + b.0, a.1 + b.1, a.2 + b.2, b.3);
            }
        }
        // A block's mean reading can round onto its neighbour's: pool those too.
        let mut knots: Vec<(f64, f64, f64)> = Vec::with_capacity(blocks.len());
        for (sr, st, n, _) in blocks {
            match knots.last_mut() {
                Some(k) if sr / n <= k.0 / k.2 => *k = (k.0 + sr, k.1 + st, k.2 + n),
                _ => knots.push((sr, st, n)),
            }
        }
        let readings = knots.iter().map(|k| (k.0 / k.2).clamp(0.0, 1.0)).collect();
        let truths = knots.iter().map(|k| (k.1 / k.2).clamp(0.0, 1.0)).collect();
        Calibration::from_knots(readings, truths)
    }

    /// A calibration through these knots, checked: as many of each, all in [0, 1], readings
    /// rising strictly, truths never falling.
    pub fn from_knots(
        readings: Vec<f64>,
        truths: Vec<f64>,
    ) -> Result<Calibration, CalibrationError> {
        if readings.len() != truths.len() {
            return Err(CalibrationError::Mismatch {
                readings: readings.len(),
                truths: truths.len(),
            });
        }
        if readings.is_empty() {
            return Err(CalibrationError::Empty);
        }
        for (index, (&r, &t)) in readings.iter().zip(&truths).enumerate() {
            check_unit("reading", index, r)?;
            check_unit("truth", index, t)?;
            if index > 0 {
                let (pr, pt) = (readings[index - 1], truths[index - 1]);
                if r <= pr {
                    return Err(CalibrationError::ReadingsNotRising {
                        index,
                        previous: pr,
                        value: r,
                    });
                }
                if t < pt {
                    return Err(CalibrationError::TruthsFalling {
                        index,
                        previous: pt,
                        value: t,
                    });
                }
            }
        }
        Ok(Calibration { readings, truths })
    }

    /// The truth a reading stands for.
    pub fn apply(&self, reading: f64) -> f64 {
        let (rs, ts) = (&self.readings, &self.truths);
        let last = rs.len() - 1;
        if reading <= rs[0] {
            return ts[0];
        }
        if reading >= rs[last] {
            return ts[last];
        }
        // The first knot above the reading; the one below it exists (reading > rs[0]).
        let hi = rs.partition_point(|&r| r <= reading);
        let (r0, r1, t0, t1) = (rs[hi - 1], rs[hi], ts[hi - 1], ts[hi]);
        t0 + (t1 - t0) * (reading - r0) / (r1 - r0)
    }

    /// The knots, (reading, truth).
    pub fn knots(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.readings
            .iter()
            .copied()
            .zip(self.truths.iter().copied())
    }
}

fn check_unit(what: &'static str, index: usize, value: f64) -> Result<(), CalibrationError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(CalibrationError::OutOfRange { what, index, value })
    }
}

/// One bin of a calibration curve: the pairs whose reading fell in [low, high).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReliabilityBin {
    /// Lower edge of the readings.
    pub low: f64,
    /// Upper edge (the last bin includes 1).
    pub high: f64,
    /// Pairs in it.
    pub count: u64,
    /// Their mean reading (NaN when empty).
    pub mean_reading: f64,
    /// Their mean truth (NaN when empty).
    pub mean_truth: f64,
    /// The standard deviation of their truths (NaN when empty; 0 in files written before it
    /// was kept).
    #[serde(default)]
    pub std_truth: f64,
}

/// The calibration curve of `pairs` (reading, truth) in `bins` equal bins of the reading over
/// [0, 1].
pub fn reliability(pairs: &[(f64, f64)], bins: usize) -> Vec<ReliabilityBin> {
    let bins = bins.max(1);
    let mut sums = vec![(0.0, 0.0, 0.0, 0u64); bins];
    for &(r, t) in pairs {
        let k = ((r.clamp(0.0, 1.0) * bins as f64) as usize).min(bins - 1);
        sums[k].0 += r;
        sums[k].1 += t;
        sums[k].2 += t * t;
        sums[k].3 += 1;
    }
    sums.iter()
        .enumerate()
        .map(|(k, &(r, t, tt, n))| {
            let mean_truth = t / n as f64;
            ReliabilityBin {
                low: k as f64 / bins as f64,
                high: (k + 1) as f64 / bins as f64,
                count: n,
                mean_reading: r / n as f64,
                mean_truth,
                std_truth: (tt / n as f64 - mean_truth * mean_truth).max(0.0).sqrt(),
            }
        })
        .collect()
}

/// How far the truth may be from a calibrated reading: per bin of the reading, the root mean
/// square of the truth about it (its spread and the bin's remaining bias), from the
/// calibrated curve of the fitted pairs. A reading's uncertainty is its bin's figure.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadingSpread {
    bins: Vec<ReliabilityBin>,
    /// For a reading in no filled bin: the largest figure.
    widest: f64,
}

impl ReadingSpread {
    /// From a calibrated curve; `None` unless every filled bin has a spread (files written
    /// before it was kept have none).
    pub fn from_curve(curve: &[ReliabilityBin]) -> Option<Self> {
        let bins: Vec<ReliabilityBin> = curve.iter().filter(|b| b.count > 0).copied().collect();
        if bins.is_empty()
            || bins
                .iter()
                .any(|b| b.std_truth.is_nan() || b.std_truth <= 0.0)
        {
            return None;
        }
        let widest = bins.iter().map(rms).fold(0.0, f64::max);
        Some(Self { bins, widest })
    }

    /// The uncertainty (a standard deviation) of a calibrated reading.
    pub fn std_at(&self, reading: f64) -> f64 {
        let last = self.bins.len() - 1;
        self.bins
            .iter()
            .enumerate()
            .find(|(k, b)| reading >= b.low && (reading < b.high || *k == last))
            .map_or(self.widest, |(_, b)| rms(b))
    }
}

fn rms(b: &ReliabilityBin) -> f64 {
    b.std_truth.hypot(b.mean_truth - b.mean_reading)
}

/// The expected calibration error of a curve: the mean over pairs of |mean reading − mean
/// truth| of their bin. 0 for a calibrated reader; `None` without pairs.
pub fn expected_calibration_error(bins: &[ReliabilityBin]) -> Option<f64> {
    let total: u64 = bins.iter().map(|b| b.count).sum();
    (total > 0).then(|| {
        bins.iter()
            .filter(|b| b.count > 0)
            .map(|b| b.count as f64 * (b.mean_reading - b.mean_truth).abs())
            .sum::<f64>()
            / total as f64
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adjacent_violators_pool_into_their_mean() {
        let pairs = [(0.1, 0.2), (0.2, 0.1), (0.3, 0.4), (0.4, 0.3)];
        let c = Calibration::fit(&pairs).unwrap();
        let knots: Vec<(f64, f64)> = c.knots().collect();
        assert_eq!(knots.len(), 2, "{knots:?}");
        for ((r, t), (er, et)) in knots.iter().zip([(0.15, 0.15), (0.35, 0.35)]) {
            assert!(
                (r - er).abs() < 1e-12 && (t - et).abs() < 1e-12,
                "{knots:?}"
            );
        }
        assert!((c.apply(0.25) - 0.25).abs() < 1e-12);
        // Flat beyond the ends.
        assert_eq!(c.apply(0.0), c.apply(0.15));
        assert_eq!(c.apply(1.0), c.apply(0.35));
    }

    #[test]
    fn many_equal_readings_make_one_knot() {
        // 0.1 summed ten times is not 1.0 exactly: the pooled mean must not split the ties.
        let mut pairs = vec![(0.1, 0.2); 10];
        pairs.extend([(0.1, 0.4), (0.3, 0.5)]);
        let c = Calibration::fit(&pairs).unwrap();
        assert_eq!(c.knots().count(), 2);
    }

    #[test]
    fn monotone_pairs_are_kept_and_equal_readings_pooled() {
        let pairs = [(0.2, 0.3), (0.2, 0.5), (0.6, 0.7), (0.9, 1.0)];
        let c = Calibration::fit(&pairs).unwrap();
        let knots: Vec<(f64, f64)> = c.knots().collect();
        assert_eq!(knots, vec![(0.2, 0.4), (0.6, 0.7), (0.9, 1.0)]);
    }

    /// A deterministic stream in [0, 1).
    fn uniform(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn a_reader_that_reads_the_floor_low_is_corrected_and_the_map_rises() {
        // Truths uniform; the reading is 0.9 of the truth with noise, as a floor read low.
        let mut state = 7;
        let pairs: Vec<(f64, f64)> = (0..20_000)
            .map(|_| {
                let t = uniform(&mut state);
                let noise = 0.04 * (uniform(&mut state) - 0.5);
                ((0.9 * t + noise).clamp(0.0, 1.0), t)
            })
            .collect();
        let raw = expected_calibration_error(&reliability(&pairs, 10)).unwrap();
        assert!(raw > 0.04, "the biased reader's error {raw}");
        let c = Calibration::fit(&pairs).unwrap();
        // Where the reading says 0.9·t, the calibration says t, within the noise's reach.
        for t in [0.3, 0.5, 0.8, 0.95] {
            let got = c.apply(0.9 * t);
            assert!(
                (got - t).abs() < 0.02,
                "reading {} → {got}, truth {t}",
                0.9 * t
            );
        }
        let mut previous = 0.0;
        for k in 0..=1000 {
            let v = c.apply(k as f64 / 1000.0);
            assert!(v >= previous, "falls at {k}");
            previous = v;
        }
        let calibrated: Vec<(f64, f64)> = pairs.iter().map(|&(r, t)| (c.apply(r), t)).collect();
        let after = expected_calibration_error(&reliability(&calibrated, 10)).unwrap();
        assert!(after < 0.01, "calibrated error {after} (raw {raw})");
    }

    #[test]
    fn the_calibration_error_is_the_mean_gap_between_reading_and_truth() {
        let exact: Vec<(f64, f64)> = (0..100)
            .map(|k| (k as f64 / 99.0, k as f64 / 99.0))
            .collect();
        assert!(expected_calibration_error(&reliability(&exact, 10)).unwrap() < 1e-12);
        let low: Vec<(f64, f64)> = exact
            .iter()
            .map(|&(r, t)| ((r - 0.1).max(0.0), t))
            .collect();
        let bins = reliability(&low, 10);
        // Every pair but those clipped at 0 (truth ≤ 0.1) reads 0.1 low.
        let e = expected_calibration_error(&bins).unwrap();
        assert!(e > 0.09 && e <= 0.1, "{e}");
        assert_eq!(bins.iter().map(|b| b.count).sum::<u64>(), 100);
        assert!(bins[9].count > 0 && bins[9].high == 1.0);
        assert_eq!(expected_calibration_error(&reliability(&[], 10)), None);
    }

    #[test]
    fn the_spread_of_a_reading_is_its_bins_truth_spread_and_bias() {
        // Readings 0.25 with truths 0.2 and 0.4 (mean 0.3, σ 0.1, bias 0.05); readings 0.75
        // standing exactly for 0.75.
        let mut pairs = vec![(0.25, 0.2), (0.25, 0.4)];
        pairs.extend([(0.75, 0.7), (0.75, 0.8)]);
        let curve = reliability(&pairs, 4);
        assert!((curve[1].std_truth - 0.1).abs() < 1e-12, "{curve:?}");
        let spread = ReadingSpread::from_curve(&curve).unwrap();
        assert!((spread.std_at(0.3) - 0.1f64.hypot(0.05)).abs() < 1e-12);
        assert!((spread.std_at(0.8) - 0.05).abs() < 1e-12);
        // A reading in an empty bin gets the widest figure.
        assert!((spread.std_at(0.6) - 0.1f64.hypot(0.05)).abs() < 1e-12);
        // A curve written before spreads were kept has none.
        let old: Vec<ReliabilityBin> = curve
            .iter()
            .map(|b| ReliabilityBin {
                std_truth: 0.0,
                ..*b
            })
            .collect();
        assert_eq!(ReadingSpread::from_curve(&old), None);
    }

    #[test]
    fn bad_pairs_and_bad_knots_are_named() {
        assert_eq!(Calibration::fit(&[]), Err(CalibrationError::Empty));
        assert_eq!(
            Calibration::fit(&[(0.5, 0.5), (1.2, 0.9)]),
            Err(CalibrationError::OutOfRange {
                what: "reading",
                index: 1,
                value: 1.2
            })
        );
        let e = Calibration::from_knots(vec![0.1, 0.1], vec![0.2, 0.3]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "knot 1: readings must rise strictly (0.1 then 0.1)"
        );
        let e = Calibration::from_knots(vec![0.1, 0.2], vec![0.3, 0.2]).unwrap_err();
        assert!(
            matches!(e, CalibrationError::TruthsFalling { index: 1, .. }),
            "{e}"
        );
        let e = Calibration::from_knots(vec![0.1], vec![0.3, 0.2]).unwrap_err();
        assert_eq!(e.to_string(), "1 knot readings but 2 knot truths");
        // A stored calibration is checked as it is read.
        let bad = r#"{"readings":[0.2,0.1],"truths":[0.2,0.3]}"#;
        let e = serde_json::from_str::<Calibration>(bad).unwrap_err();
        assert!(e.to_string().contains("readings must rise strictly"), "{e}");
        let good = Calibration::fit(&[(0.2, 0.3), (0.7, 0.9)]).unwrap();
        let text = serde_json::to_string(&good).unwrap();
        assert_eq!(serde_json::from_str::<Calibration>(&text).unwrap(), good);
    }
}
