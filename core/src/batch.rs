//! Monte Carlo batches: which trials a shard runs, the results line of one trial, and the
//! summary of many trials (success rate with its Wilson interval, causes, drilling times).

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::outcome::{Cause, Outcome, TrialReport};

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

/// How the network read a trial's frames (`"network"` in a results line and in
/// `trepan trial --json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NetworkReading {
    /// Mean |c_i − truth_i| of the planner's monotone completion, over points and frames;
    /// `null` when no frame was read.
    pub mean_abs_error: Option<f64>,
    /// Frames read.
    pub frames: usize,
    /// Frames in which the network found no drilling area (the last estimate was kept).
    pub frames_without_area: usize,
}

/// One line of a batch's `results.jsonl`: the trial's index, what the trial gave, and how
/// the network read it (network batches). Written once when the trial ends, read once when
/// a batch resumes, merges or is summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchLine {
    /// Index of the trial in the batch, from 0.
    pub trial: u64,
    /// The trial's report, or why it could not run.
    #[serde(flatten)]
    pub result: TrialResult,
    /// The network's reading (network batches whose trial ran).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkReading>,
}

/// What a trial gave: its full report, or, when it could not run (set-up failed, it
/// panicked), why. In the file the two differ by their fields (a report has the egg).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TrialResult {
    /// The trial ran and was judged.
    Ran(Box<TrialReport>),
    /// The trial could not run.
    NotRun(NotRun),
}

/// A trial that could not run: a failure with cause `error`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NotRunFields", into = "NotRunFields")]
pub struct NotRun {
    /// The trial seed.
    pub seed: u64,
    /// The estimator's name.
    pub estimator: String,
    /// What went wrong, with its causes.
    pub detail: String,
    /// Wall-clock time until it failed, seconds.
    pub wall_time_s: f64,
}

/// [`NotRun`] as written: it carries the outcome and cause of every line. (Lines written
/// before this type also carry `null` drilling time, penetration and egg; they are ignored.)
#[derive(Debug, Clone, Serialize, Deserialize)]
struct NotRunFields {
    seed: u64,
    estimator: String,
    outcome: Outcome,
    cause: Option<Cause>,
    detail: String,
    wall_time_s: f64,
}

impl TryFrom<NotRunFields> for NotRun {
    type Error = String;

    fn try_from(f: NotRunFields) -> Result<Self, String> {
        if (f.outcome, f.cause) != (Outcome::Failure, Some(Cause::Error)) {
            return Err(format!(
                "a line without a trial report must be a failure with cause error, not {:?} with {:?}",
                f.outcome, f.cause
            ));
        }
        Ok(NotRun {
            seed: f.seed,
            estimator: f.estimator,
            detail: f.detail,
            wall_time_s: f.wall_time_s,
        })
    }
}

impl From<NotRun> for NotRunFields {
    fn from(n: NotRun) -> Self {
        NotRunFields {
            seed: n.seed,
            estimator: n.estimator,
            outcome: Outcome::Failure,
            cause: Some(Cause::Error),
            detail: n.detail,
            wall_time_s: n.wall_time_s,
        }
    }
}

impl BatchLine {
    /// The trial seed.
    pub fn seed(&self) -> u64 {
        match &self.result {
            TrialResult::Ran(r) => r.seed,
            TrialResult::NotRun(n) => n.seed,
        }
    }

    /// Success or failure.
    pub fn outcome(&self) -> Outcome {
        match &self.result {
            TrialResult::Ran(r) => r.outcome,
            TrialResult::NotRun(_) => Outcome::Failure,
        }
    }

    /// Why it failed (`None` on success).
    pub fn cause(&self) -> Option<Cause> {
        match &self.result {
            TrialResult::Ran(r) => r.cause,
            TrialResult::NotRun(_) => Some(Cause::Error),
        }
    }

    /// The judge's words, or what went wrong.
    pub fn detail(&self) -> &str {
        match &self.result {
            TrialResult::Ran(r) => &r.detail,
            TrialResult::NotRun(n) => &n.detail,
        }
    }

    /// The report, when the trial ran.
    pub fn report(&self) -> Option<&TrialReport> {
        match &self.result {
            TrialResult::Ran(r) => Some(r),
            TrialResult::NotRun(_) => None,
        }
    }

    /// Wall-clock time, seconds.
    pub fn wall_time_s(&self) -> f64 {
        match &self.result {
            TrialResult::Ran(r) => r.wall_time_s,
            TrialResult::NotRun(n) => n.wall_time_s,
        }
    }

    /// The same line as a results file holds it (without the trial's pass windows, which are
    /// not written) and with its wall time (the only field that differs between reruns)
    /// zeroed: a rerun's line and the stored one compare equal when the trial reproduces.
    pub fn without_wall_time(&self) -> BatchLine {
        let mut line = self.clone();
        match &mut line.result {
            TrialResult::Ran(r) => {
                r.wall_time_s = 0.0;
                r.pass_windows.clear();
            }
            TrialResult::NotRun(n) => n.wall_time_s = 0.0,
        }
        line
    }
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
    /// Membrane ruptures by how the membrane broke (`penetration`, `rubbing`: worn through).
    pub ruptures: BTreeMap<String, u64>,
    /// Membrane ruptures by cause (`held`: rubbed where the planner held a finished depth, the
    /// paper's tilt failure; `over_drilled`: pressed on where a point was already through, the
    /// paper's under-read points).
    #[serde(default)]
    pub rupture_causes: BTreeMap<String, u64>,
    /// Drilling time of the successful trials, seconds.
    pub drilling_time_s: Option<Spread>,
}

impl Summary {
    /// Summarises `lines` (each trial once).
    pub fn of(lines: &[BatchLine]) -> Summary {
        let trials = lines.len() as u64;
        let successes = lines
            .iter()
            .filter(|l| l.outcome() == Outcome::Success)
            .count() as u64;
        let mut causes = BTreeMap::new();
        let mut ruptures = BTreeMap::new();
        let mut rupture_causes = BTreeMap::new();
        for line in lines.iter().filter(|l| l.outcome() == Outcome::Failure) {
            let cause = line.cause().unwrap_or(Cause::Error);
            *causes.entry(cause.name().to_owned()).or_insert(0) += 1;
            if let Some(r) = line.report().and_then(|r| r.rupture) {
                *ruptures.entry(r.kind.name().to_owned()).or_insert(0) += 1;
                let cause = r.cause_or_implied().name().to_owned();
                *rupture_causes.entry(cause).or_insert(0) += 1;
            }
        }
        let times: Vec<f64> = lines
            .iter()
            .filter(|l| l.outcome() == Outcome::Success)
            .filter_map(|l| l.report().map(|r| r.drilling_time_s))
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
            rupture_causes,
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

    fn report(seed: u64, cause: Option<Cause>, time_s: f64) -> TrialReport {
        TrialReport {
            seed,
            estimator: "oracle".into(),
            outcome: if cause.is_none() {
                Outcome::Success
            } else {
                Outcome::Failure
            },
            cause,
            detail: String::new(),
            drilling_time_s: time_s,
            wall_time_s: 1.5,
            max_membrane_penetration_um: 0.0,
            max_force_mn: 0.0,
            max_tracking_error_um: 0.0,
            max_servo_error_um: 0.0,
            max_residual_shell_um: 0.0,
            completed_points: 0,
            removed_volume_mm3: 0.0,
            rupture: None,
            skull: None,
            egg: Some(crate::outcome::EggReport {
                length_mm: 57.0,
                breadth_mm: 43.0,
                asymmetry: 0.1,
                offset_x_mm: 0.0,
                offset_y_mm: 0.0,
                tilt_x_deg: 1.0,
                tilt_y_deg: 0.0,
                tilt_deg: 1.0,
                shell_thickness_mm: 0.3,
                membrane_thickness_mm: 0.08,
                clamp_height_mm: Some(15.0),
                apex_offset_mm: Some(1.5),
                height_spread_mm: Some(1.2),
            }),
            force: None,
            held: None,
            pass_windows: Vec::new(),
        }
    }

    fn lines() -> Vec<BatchLine> {
        let mut ruptured = report(7, Some(Cause::MembraneRuptured), 50.0);
        ruptured.rupture = Some(crate::outcome::Rupture {
            kind: crate::outcome::RuptureKind::Rubbing,
            time_s: 3.0,
            x_m: 0.008,
            y_m: 0.0,
            angle_deg: 0.0,
            penetration_m: 1e-6,
            rub_s: 1.2,
            wear_m: Some(40e-6),
            deepest_press_m: Some(18e-6),
            cause: Some(crate::outcome::RuptureCause::OverDrilled),
        });
        vec![
            BatchLine {
                trial: 0,
                result: TrialResult::Ran(Box::new(report(9, None, 100.0))),
                network: None,
            },
            BatchLine {
                trial: 1,
                result: TrialResult::Ran(Box::new(report(8, None, 200.0))),
                network: Some(NetworkReading {
                    mean_abs_error: Some(0.05),
                    frames: 10,
                    frames_without_area: 1,
                }),
            },
            BatchLine {
                trial: 2,
                result: TrialResult::Ran(Box::new(ruptured)),
                network: None,
            },
            BatchLine {
                trial: 3,
                result: TrialResult::NotRun(NotRun {
                    seed: 6,
                    estimator: "network".into(),
                    detail: "cannot open the network".into(),
                    wall_time_s: 0.1,
                }),
                network: None,
            },
        ]
    }

    #[test]
    fn summary_counts_causes_and_rupture_kinds() {
        let s = Summary::of(&lines());
        assert_eq!((s.trials, s.successes), (4, 2));
        assert_eq!(s.success_rate, 0.5);
        assert_eq!(s.causes["membrane_ruptured"], 1);
        assert_eq!(s.causes["error"], 1);
        assert_eq!(s.ruptures["rubbing"], 1);
        assert_eq!(s.rupture_causes["over_drilled"], 1);
        assert!(!s.rupture_causes.contains_key("held"), "{s:?}");
        assert_eq!(s.drilling_time_s.unwrap().mean, 150.0);
        assert!(s.wilson95_low < 0.5 && s.wilson95_high > 0.5);
    }

    #[test]
    fn lines_round_trip_through_json() {
        for line in lines() {
            let text = serde_json::to_string(&line).unwrap();
            let back: BatchLine = serde_json::from_str(&text).unwrap();
            assert_eq!(back, line, "{text}");
        }
    }

    /// Lines as the batch wrote them before the typed line (keys sorted, a not-run trial
    /// with null drilling time, penetration and egg; no network reading when none was made).
    #[test]
    fn lines_written_before_the_typed_line_are_read() {
        let ran = r#"{"cause":null,"completed_points":27,"detail":"patch free after 174.4 s; at most 95 µm of shell left along the circle","drilling_time_s":174.4333333333,"egg":{"asymmetry":0.1,"breadth_mm":43.5,"length_mm":57.5,"membrane_thickness_mm":0.085,"offset_x_mm":0.1,"offset_y_mm":-0.2,"shell_thickness_mm":0.31,"tilt_deg":2.2,"tilt_x_deg":1.0,"tilt_y_deg":-2.0},"estimator":"network","max_force_mn":120.5,"max_membrane_penetration_um":12.0,"max_residual_shell_um":95.0,"max_servo_error_um":0.4,"max_tracking_error_um":3.0,"network":{"frames":815,"frames_without_area":3,"mean_abs_error":0.046},"outcome":"success","removed_volume_mm3":1.9,"rupture":null,"seed":42,"trial":0,"wall_time_s":70.2}"#;
        let not_run = r#"{"cause":"error","detail":"cannot open the network in m: m/model.bpk: unusable weights","drilling_time_s":null,"egg":null,"estimator":"network","max_membrane_penetration_um":null,"outcome":"failure","seed":43,"trial":1,"wall_time_s":0.01}"#;
        let a: BatchLine = serde_json::from_str(ran).unwrap();
        assert_eq!((a.trial, a.seed(), a.outcome()), (0, 42, Outcome::Success));
        assert_eq!(a.report().unwrap().completed_points, 27);
        assert_eq!(a.network.unwrap().frames, 815);
        let b: BatchLine = serde_json::from_str(not_run).unwrap();
        assert_eq!((b.trial, b.seed(), b.cause()), (1, 43, Some(Cause::Error)));
        assert!(b.detail().contains("model.bpk"));
        assert!(b.report().is_none());
        // A line that is neither a report nor an error is refused.
        let bad = r#"{"trial":2,"seed":1,"estimator":"oracle","outcome":"success","cause":null,"detail":"","wall_time_s":1.0}"#;
        assert!(serde_json::from_str::<BatchLine>(bad).is_err());
    }

    #[test]
    fn without_wall_time_compares_reruns() {
        let a = lines();
        let mut b = lines();
        if let TrialResult::Ran(r) = &mut b[0].result {
            r.wall_time_s = 99.0;
        }
        assert_ne!(a[0], b[0]);
        assert_eq!(a[0].without_wall_time(), b[0].without_wall_time());
        // A fresh run keeps its pass windows; the stored line, read back, has none.
        if let TrialResult::Ran(r) = &mut b[0].result {
            r.pass_windows.push(crate::force_window::LabelledWindow {
                window: crate::force_window::PassWindow {
                    point: 3,
                    time_s: 12.0,
                    features: Vec::new(),
                },
                truth: Some(0.5),
            });
        }
        let stored: BatchLine =
            serde_json::from_str(&serde_json::to_string(&b[0]).unwrap()).unwrap();
        assert_eq!(stored.without_wall_time(), b[0].without_wall_time());
        assert_ne!(stored, b[0]);
    }
}
