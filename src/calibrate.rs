//! `trepan calibrate`: the network's per-point readings against the simulator's truth on
//! held-out trials (neither the training nor the test set's trial range), fitted by isotonic
//! regression into `calibration.json` beside the weights; `--evaluate` measures a shipped
//! calibration on other trials instead (docs/network.md, "Calibration").
//!
//! The oracle drives each trial, so the readings cover every completion from 0 to the end
//! evenly, and the network reads every frame beside it.

use std::path::PathBuf;

use anyhow::{Context, bail, ensure};
use trepan::scenario::Scenario;
use trepan_core::calibration::{
    Calibration, ReliabilityBin, expected_calibration_error, reliability,
};
use trepan_core::session::{
    CompletionEstimator, Estimate, EstimatorError, Observation, OracleEstimator,
};
use trepan_net::calibration_file::{CALIBRATION_FILE, CalibrationFile, HeldOut};
use trepan_net::estimator::NetworkEstimator;
use trepan_net::model_dir::ModelDir;
use trepan_net::provenance::{DataRange, ModelData, Role};
use trepan_sim::trial::{Trial, trial_seed};

use crate::cli::CalibrateArgs;
use crate::estimators::{model_dir, open_raw_network};
use crate::trial::require_sim;

/// Bins of the reliability tables.
const BINS: usize = 10;

/// A pair counts where the reading is at least this. A reading near zero is mostly the burr
/// hiding its point, not an untouched one, and the planner's running maximum already ignores
/// it; fitted, such readings would lift every zero reading (see
/// docs/experiments/2026-12-17-network-calibration.md).
const COUNT_FROM: f64 = 0.05;

/// The network beside the oracle: returns the truth, keeps (reading, truth) pairs.
struct Beside {
    network: NetworkEstimator,
    oracle: OracleEstimator,
    pairs: Vec<(f64, f64)>,
}

impl CompletionEstimator for Beside {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        let truth = self.oracle.estimate(observation)?;
        let frame = observation
            .frame
            .as_ref()
            .ok_or(EstimatorError::Missing("a camera image"))?;
        if let Some(points) = self.network.read(frame, &observation.drilling_frame) {
            for (&r, &t) in points.iter().zip(&truth.completion) {
                if r >= COUNT_FROM {
                    self.pairs.push((r, t));
                }
            }
        }
        Ok(truth)
    }

    fn see_truth(&mut self, true_completion: &[f64]) {
        self.oracle.see_truth(true_completion);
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
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(seed) = args.seed {
        scenario.trials.seed = seed;
    }
    require_sim(&scenario, "trepan calibrate")?;
    let model: PathBuf = model_dir(&scenario, args.model.as_deref())?.to_path_buf();
    // Raw: the pairs are the network's own readings, whatever the scenario's method.
    let network = open_raw_network(&scenario, &model)?;
    let existing = if args.evaluate {
        Some(ModelDir::new(&model).calibration()?)
    } else {
        None
    };
    let mut beside = Beside {
        oracle: OracleEstimator::new(),
        network,
        pairs: Vec::new(),
    };
    let last = args.first_trial + args.trials;
    for k in args.first_trial..last {
        let seed = trial_seed(scenario.trials.seed, k);
        let mut trial = Trial::new(&scenario.sim_scenario(), seed)
            .with_context(|| format!("cannot set up trial {k}"))?;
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
        file.write(&model)?;
        record_calibration(args, &scenario, &model, last)?;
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
    file.write(&model)?;
    record_calibration(args, &scenario, &model, last)?;
    println!("wrote {}", path.display());
    Ok(())
}

/// Adds the trials the calibration (or its spread) was fitted on to the model's data record
/// (`data.json`), so that a batch on them is told it is in-sample.
fn record_calibration(
    args: &CalibrateArgs,
    scenario: &Scenario,
    model: &std::path::Path,
    last: u64,
) -> anyhow::Result<()> {
    let mut record = ModelData::read(model)?.unwrap_or_default();
    record.add(
        Role::Calibrate,
        DataRange {
            scenario: args.scenario.display().to_string(),
            seed: scenario.trials.seed,
            trials: [args.first_trial, last],
        },
    );
    record.write(model)?;
    Ok(())
}
