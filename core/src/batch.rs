//! Monte Carlo batches: which trials a shard runs, what each results line must hold, and the
//! summary of many trials (success rate with its Wilson interval, causes, drilling times).

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::outcome::{Cause, Outcome};

/// The two-sided 95 % normal quantile.
pub const Z95: f64 = 1.959_963_984_540_054;

/// One of `count` equal parts of a batch: trial `k` belongs to shard `k mod count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This part, `0 ≤ index < count`.
    pub index: u64,
    /// How many parts.
    pub count: u64,
}

impl Shard {
    /// The whole batch.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Whether trial `k` is this shard's.
    pub fn owns(&self, k: u64) -> bool {
        k % self.count == self.index
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Why a shard could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shard {text:?}: {why} (expected i/N with 0 ≤ i < N, e.g. 0/4)")]
pub struct ShardError {
    text: String,
    why: &'static str,
}

impl FromStr for Shard {
    type Err = ShardError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let error = |why| ShardError {
            text: text.to_owned(),
            why,
        };
        let (i, n) = text.split_once('/').ok_or_else(|| error("no '/'"))?;
        let index: u64 = i
            .trim()
            .parse()
            .map_err(|_| error("i is not a whole number"))?;
        let count: u64 = n
            .trim()
            .parse()
            .map_err(|_| error("N is not a whole number"))?;
        if count == 0 {
            return Err(error("N must be at least 1"));
        }
        if index >= count {
            return Err(error("i must be below N"));
        }
        Ok(Shard { index, count })
    }
}

/// The fields of a results line that a summary reads (a line holds more; unknown fields are
/// ignored so that older and newer lines summarise alike).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TrialLine {
    /// Index of the trial in the batch, from 0.
    pub trial: u64,
    /// The trial seed.
    pub seed: u64,
    /// Success or failure.
    pub outcome: Outcome,
    /// Why it failed.
    pub cause: Option<Cause>,
    /// Drilling time, seconds (absent when the trial could not run).
    pub drilling_time_s: Option<f64>,
    /// How the membrane broke, when it did.
    #[serde(default)]
    pub rupture: Option<RuptureLine>,
    /// The egg drawn (absent when the trial could not be set up).
    #[serde(default)]
    pub egg: Option<EggLine>,
}

/// The rupture fields a summary reads.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RuptureLine {
    /// `penetration` or `rubbing`.
    pub kind: String,
}

/// The egg fields a summary and its plots read.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct EggLine {
    /// Angle between the egg axis and the vertical, degrees.
    pub tilt_deg: f64,
    /// Mean shell thickness, mm.
    pub shell_thickness_mm: f64,
}

/// Mean, median and 90th percentile of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Arithmetic mean.
    pub mean: f64,
    /// The middle value (mean of the two middle ones for an even count).
    pub median: f64,
    /// Linear interpolation between order statistics at 0.9·(n − 1).
    pub p90: f64,
}

impl Spread {
    /// The spread of `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Spread> {
        if values.is_empty() {
            return None;
        }
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Some(Spread {
            mean: sorted.iter().sum::<f64>() / sorted.len() as f64,
            median: quantile(&sorted, 0.5),
            p90: quantile(&sorted, 0.9),
        })
    }
}

/// Quantile `q` of sorted values by linear interpolation at q·(n − 1).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let at = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
}

/// The Wilson score interval of a success proportion at normal quantile `z`; `(0, 1)` for no
/// trials.
pub fn wilson_interval(successes: u64, trials: u64, z: f64) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    // At p = 0 or 1 one end is exactly 0 or 1; rounding would leave it a hair inside.
    let low = if successes == 0 { 0.0 } else { centre - half };
    let high = if successes == trials {
        1.0
    } else {
        centre + half
    };
    (low.max(0.0), high.min(1.0))
}

/// What a batch gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Trials summarised.
    pub trials: u64,
    /// Of which succeeded.
    pub successes: u64,
    /// successes / trials (trials that could not run count as failures).
    pub success_rate: f64,
    /// Lower end of the 95 % Wilson interval of the success rate.
    pub wilson95_low: f64,
    /// Upper end.
    pub wilson95_high: f64,
    /// Failures by cause (`membrane_ruptured`, `patch_not_removable`, `timeout`, `error`).
    pub causes: BTreeMap<String, u64>,
    /// Membrane ruptures by kind (`penetration`: over-drilling; `rubbing`: the paper's tilt
    /// failure).
    pub ruptures: BTreeMap<String, u64>,
    /// Drilling time of the successful trials, seconds.
    pub drilling_time_s: Option<Spread>,
}

impl Summary {
    /// Summarises `lines` (each trial once).
    pub fn of(lines: &[TrialLine]) -> Summary {
        let trials = lines.len() as u64;
        let successes = lines
            .iter()
            .filter(|l| l.outcome == Outcome::Success)
            .count() as u64;
        let mut causes = BTreeMap::new();
        let mut ruptures = BTreeMap::new();
        for line in lines.iter().filter(|l| l.outcome == Outcome::Failure) {
            let cause = line.cause.unwrap_or(Cause::Error);
            *causes.entry(cause.name().to_owned()).or_insert(0) += 1;
            if let Some(r) = &line.rupture {
                *ruptures.entry(r.kind.clone()).or_insert(0) += 1;
            }
        }
        let times: Vec<f64> = lines
            .iter()
            .filter(|l| l.outcome == Outcome::Success)
            .filter_map(|l| l.drilling_time_s)
            .collect();
        let (wilson95_low, wilson95_high) = wilson_interval(successes, trials, Z95);
        Summary {
            trials,
            successes,
            success_rate: if trials == 0 {
                0.0
            } else {
                successes as f64 / trials as f64
            },
            wilson95_low,
            wilson95_high,
            causes,
            ruptures,
            drilling_time_s: Spread::of(&times),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_hand_values() {
        // 16 of 20 (the paper's 80 %): centre (0.8 + 0.096036)/1.192073 = 0.751662,
        // half-width 1.96·sqrt(0.008 + 0.0024009)/1.192073 = 0.167680.
        let (lo, hi) = wilson_interval(16, 20, Z95);
        assert!((lo - 0.583983).abs() < 1e-5, "{lo}");
        assert!((hi - 0.919342).abs() < 1e-5, "{hi}");
        // All successes: the upper end is 1, the lower n/(n + z²).
        let (lo, hi) = wilson_interval(10, 10, Z95);
        assert!((lo - 10.0 / (10.0 + Z95 * Z95)).abs() < 1e-12);
        assert_eq!(hi, 1.0);
        assert_eq!(wilson_interval(0, 0, Z95), (0.0, 1.0));
    }

    #[test]
    fn spread_interpolates_order_statistics() {
        let s = Spread::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        assert_eq!(s.median, 2.5);
        // 0.9·3 = 2.7: 3 + 0.7·(4 − 3).
        assert!((s.p90 - 3.7).abs() < 1e-12);
        assert_eq!(Spread::of(&[7.0]).unwrap().p90, 7.0);
        assert!(Spread::of(&[]).is_none());
    }

    #[test]
    fn shards_partition_the_trials() {
        let shards: Vec<Shard> = (0..3).map(|i| format!("{i}/3").parse().unwrap()).collect();
        for k in 0..30 {
            assert_eq!(shards.iter().filter(|s| s.owns(k)).count(), 1);
        }
        assert!(Shard::WHOLE.owns(12345));
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            let e = bad.parse::<Shard>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }

    #[test]
    fn summary_counts_causes_and_rupture_kinds() {
        let lines: Vec<TrialLine> = [
            r#"{"trial":0,"seed":9,"outcome":"success","cause":null,"drilling_time_s":100.0,"egg":{"tilt_deg":1.0,"shell_thickness_mm":0.3}}"#,
            r#"{"trial":1,"seed":8,"outcome":"success","cause":null,"drilling_time_s":200.0,"extra":[1,2]}"#,
            r#"{"trial":2,"seed":7,"outcome":"failure","cause":"membrane_ruptured","drilling_time_s":50.0,"rupture":{"kind":"rubbing","time_s":3.0}}"#,
            r#"{"trial":3,"seed":6,"outcome":"failure","cause":"error","drilling_time_s":null}"#,
        ]
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
        let s = Summary::of(&lines);
        assert_eq!((s.trials, s.successes), (4, 2));
        assert_eq!(s.success_rate, 0.5);
        assert_eq!(s.causes["membrane_ruptured"], 1);
        assert_eq!(s.causes["error"], 1);
        assert_eq!(s.ruptures["rubbing"], 1);
        assert_eq!(s.drilling_time_s.unwrap().mean, 150.0);
        assert!(s.wilson95_low < 0.5 && s.wilson95_high > 0.5);
    }
}
