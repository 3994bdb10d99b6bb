//! `trepan calibrate`: the network's per-point readings against the simulator's truth on
//! held-out trials (neither the training nor the test set's trial range), fitted by isotonic
//! regression into `calibration.json` beside the weights; `--evaluate` measures a shipped
//! calibration on other trials instead (docs/network.md, "Calibration").
//!
//! The oracle drives each trial, so the readings cover every completion from 0 to the end
//! evenly, and the network reads every frame beside it.

use std::path::PathBuf;

use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use trepan_core::calibration::{
    Calibration, ReadingSpread, ReliabilityBin, expected_calibration_error, reliability,
};
use trepan_core::scenario::Scenario;
use trepan_core::session::{CompletionEstimator, EstimatorError, Observation, OracleEstimator};
use trepan_net::estimator::NetworkEstimator;
use trepan_sim::trial::{Trial, trial_seed};

use crate::cli::CalibrateArgs;
use crate::files::write_atomically;
use crate::trial::{model_dir, open_raw_network, require_sim};

/// The calibration file's name in a model directory.
pub const CALIBRATION_FILE: &str = "calibration.json";

/// Bins of the reliability tables.
const BINS: usize = 10;

/// A pair counts where the reading is at least this. A reading near zero is mostly the burr
/// hiding its point, not an untouched one, and the planner's running maximum already ignores
/// it; fitted, such readings would lift every zero reading (see
/// docs/experiments/2026-12-17-network-calibration.md).
const COUNT_FROM: f64 = 0.05;

/// What `calibration.json` holds.
#[derive(Debug, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// The map from reading to truth (validated as it is read).
    pub calibration: Calibration,
    /// Where its pairs came from.
    pub trials: [u64; 2],
    /// The scenario's seed the trials' seeds derive from.
    pub scenario_seed: u64,
    /// Pairs fitted.
    pub pairs: usize,
    /// The raw readings' reliability on the fitted pairs.
    pub raw: Vec<ReliabilityBin>,
    /// Expected calibration error of the raw readings.
    pub raw_error: f64,
    /// The calibrated readings' reliability on the fitted pairs.
    pub calibrated: Vec<ReliabilityBin>,
    /// Expected calibration error of the calibrated readings.
    pub calibrated_error: f64,
    /// The calibrated readings on held-out trials (`--evaluate --write-spread`): where the
    /// reading's uncertainty comes from when present, else from `calibrated`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOut>,
}

/// The calibration measured on trials it was not fitted on.
#[derive(Debug, Serialize, Deserialize)]
pub struct HeldOut {
    /// The trials, [first, last + 1).
    pub trials: [u64; 2],
    /// Pairs measured.
    pub pairs: usize,
    /// The calibrated readings' reliability there (with each bin's truth spread).
    pub calibrated: Vec<ReliabilityBin>,
    /// Their expected calibration error.
    pub calibrated_error: f64,
}

/// Reads a model directory's calibration, naming the file in every error, with the spread of
/// its calibrated readings (none in a file written before it was kept).
pub fn load(dir: &std::path::Path) -> anyhow::Result<(Calibration, Option<ReadingSpread>)> {
    let file = read_file(dir)?;
    let curve = file
        .held_out
        .as_ref()
        .map_or(&file.calibrated, |h| &h.calibrated);
    let spread = ReadingSpread::from_curve(curve);
    Ok((file.calibration, spread))
}

/// Reads a model directory's whole `calibration.json`, naming the file in every error.
fn read_file(dir: &std::path::Path) -> anyhow::Result<CalibrationFile> {
    let path = dir.join(CALIBRATION_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read {} (make it with `trepan calibrate`)",
            path.display()
        )
    })?;
    serde_json::from_str(&text)
        .with_context(|| format!("{} is not a valid calibration file", path.display()))
}

/// The network beside the oracle: returns the truth, keeps (reading, truth) pairs.
struct Beside {
    network: NetworkEstimator,
    pairs: Vec<(f64, f64)>,
}

impl CompletionEstimator for Beside {
    fn estimate(&mut self, observation: &Observation) -> Result<Vec<f64>, EstimatorError> {
        let truth = OracleEstimator.estimate(observation)?;
        let frame = observation
            .frame
            .as_ref()
            .ok_or(EstimatorError::Missing("a camera image"))?;
        if let Some(points) = self.network.read(frame, &observation.drilling_frame) {
            for (&r, &t) in points.iter().zip(&truth) {
                if r >= COUNT_FROM {
                    self.pairs.push((r, t));
                }
            }
        }
        Ok(truth)
    }
}

fn table(name: &str, bins: &[ReliabilityBin], error: f64) {
    println!("{name}: expected calibration error {error:.4}");
    println!("  reading    pairs   mean reading  mean truth");
    for b in bins.iter().filter(|b| b.count > 0) {
        println!(
            "  {:.1}–{:.1}  {:>7}   {:.3}         {:.3}",
            b.low, b.high, b.count, b.mean_reading, b.mean_truth
        );
    }
}

/// The fit with a knot at (0, 0) in front: a point the network reads as untouched stays
/// untouched.
fn anchored(fit: Calibration) -> anyhow::Result<Calibration> {
    let (mut readings, mut truths): (Vec<f64>, Vec<f64>) = fit.knots().unzip();
    if readings.first().is_some_and(|&r| r > 0.0) {
        readings.insert(0, 0.0);
        truths.insert(0, 0.0);
    }
    Ok(Calibration::from_knots(readings, truths)?)
}

/// Runs the command.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    require_sim(&scenario, "trepan calibrate")?;
    let model: PathBuf = model_dir(&scenario, args.model.as_deref())?.to_path_buf();
    // Raw: the pairs are the network's own readings, whatever the scenario's method.
    let network = open_raw_network(&scenario, &model)?;
    let existing = if args.evaluate {
        Some(read_file(&model)?)
    } else {
        None
    };
    let mut beside = Beside {
        network,
        pairs: Vec::new(),
    };
    let last = args.first_trial + args.trials;
    for k in args.first_trial..last {
        let seed = trial_seed(scenario.trials.seed, k);
        let mut trial =
            Trial::new(&scenario, seed).with_context(|| format!("cannot set up trial {k}"))?;
        trial
            .attach_camera()
            .context("the network needs the camera")?;
        trial.platform_mut().observe_frames(true);
        let before = beside.pairs.len();
        let (report, _) = trial.run("oracle", &mut beside, Vec::new());
        eprintln!(
            "trial {k}: {} pairs, {:?} after {:.0} s",
            beside.pairs.len() - before,
            report.outcome,
            report.drilling_time_s
        );
    }
    let pairs = beside.pairs;
    ensure!(
        !pairs.is_empty(),
        "the network read no drilling area in any trial"
    );
    let raw = reliability(&pairs, BINS);
    let raw_error = expected_calibration_error(&raw).unwrap_or(0.0);
    let calibration = match &existing {
        Some(file) => file.calibration.clone(),
        None => anchored(Calibration::fit(&pairs)?)?,
    };
    let mapped: Vec<(f64, f64)> = pairs
        .iter()
        .map(|&(r, t)| (calibration.apply(r), t))
        .collect();
    let calibrated = reliability(&mapped, BINS);
    let calibrated_error = expected_calibration_error(&calibrated).unwrap_or(0.0);
    println!(
        "{} (reading, truth) pairs of trials {}–{}",
        pairs.len(),
        args.first_trial,
        last - 1
    );
    table("raw", &raw, raw_error);
    table("calibrated", &calibrated, calibrated_error);
    // Empty bins have no means (NaN, which JSON cannot hold).
    let filled = |bins: Vec<ReliabilityBin>| bins.into_iter().filter(|b| b.count > 0).collect();
    let path = model.join(CALIBRATION_FILE);
    if let Some(mut file) = existing.filter(|_| args.write_spread) {
        file.held_out = Some(HeldOut {
            trials: [args.first_trial, last],
            pairs: pairs.len(),
            calibrated: filled(calibrated),
            calibrated_error,
        });
        let text = serde_json::to_string_pretty(&file)?;
        write_atomically(&path, |tmp| Ok(std::fs::write(tmp, &text)?))?;
        println!("wrote the held-out spread into {}", path.display());
        return Ok(());
    }
    if args.evaluate {
        return Ok(());
    }
    let (raw, calibrated) = (filled(raw), filled(calibrated));
    let file = CalibrationFile {
        calibration,
        trials: [args.first_trial, last],
        scenario_seed: scenario.trials.seed,
        pairs: pairs.len(),
        raw,
        raw_error,
        calibrated,
        calibrated_error,
        held_out: None,
    };
    if path.exists() && !args.force {
        bail!("{} exists; --force replaces it", path.display());
    }
    let text = serde_json::to_string_pretty(&file)?;
    write_atomically(&path, |tmp| Ok(std::fs::write(tmp, &text)?))?;
    println!("wrote {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/completion-net-frame")
    }

    #[test]
    fn the_shipped_calibration_reads_the_floor_as_finished() {
        let (c, spread) = load(&shipped()).unwrap();
        let spread = spread.expect("the shipped calibration states its spread");
        // Finished points read with a small spread, mid-range ones with a wide one.
        assert!(spread.std_at(0.97) < spread.std_at(0.5), "{spread:?}");
        assert_eq!(c.apply(0.0), 0.0);
        // Its fit: a high reading stands for a truth nearer finished than it says.
        assert!(c.apply(0.87) > 0.9, "{}", c.apply(0.87));
        assert!(c.apply(0.95) > 0.97, "{}", c.apply(0.95));
        let mut last = 0.0;
        for k in 0..=100 {
            let v = c.apply(k as f64 / 100.0);
            assert!(v >= last && (0.0..=1.0).contains(&v));
            last = v;
        }
    }

    #[test]
    fn a_missing_or_broken_calibration_is_named() {
        let dir = std::env::temp_dir().join(format!("trepan-calibration-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = format!("{:#}", load(&dir).unwrap_err());
        assert!(
            e.contains("calibration.json") && e.contains("trepan calibrate"),
            "{e}"
        );
        let mut text = std::fs::read_to_string(shipped().join(CALIBRATION_FILE)).unwrap();
        // Truths that fall as the reading rises.
        text = text.replacen("\"truths\": [\n", "\"truths\": [\n    0.9,\n", 1);
        std::fs::write(dir.join(CALIBRATION_FILE), text).unwrap();
        let e = format!("{:#}", load(&dir).unwrap_err());
        assert!(e.contains("not a valid calibration file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
