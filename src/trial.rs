//! `trepan trial`: one simulated trial.

use anyhow::{Context, bail};
use std::path::Path;
use trepan_core::scenario::{BackendKind, PerceptionKind, Scenario};

use trepan_core::session::{Agreement, OracleEstimator};
use trepan_net::estimator::NetworkEstimator;
use trepan_sim::trial::{Trial, TrialReport};

use crate::cli::{PerceptionChoice, TrialArgs};

/// How the network estimator did over a trial.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct NetworkReading {
    /// Mean |c_i − truth_i| of the planner's monotone completion, over points and frames.
    pub mean_abs_error: f64,
    /// Frames read.
    pub frames: usize,
    /// Frames in which the network found no drilling area (the last estimate was kept).
    pub frames_without_area: usize,
}

/// Runs a trial of `scenario` with `seed` and the chosen estimator; `model` overrides the
/// scenario's network.
pub fn run_trial(
    scenario: &Scenario,
    seed: u64,
    perception: PerceptionKind,
    model: Option<&Path>,
) -> anyhow::Result<(TrialReport, Option<NetworkReading>)> {
    if scenario.backend.kind != BackendKind::Sim {
        bail!(
            "trepan trial runs the simulator; the scenario's backend is \"{}\"",
            scenario.backend.kind.name()
        );
    }
    let mut trial =
        Trial::new(scenario, seed).with_context(|| format!("cannot set up trial {seed}"))?;
    match perception {
        PerceptionKind::Oracle => Ok((
            trial.run("oracle", &mut OracleEstimator, Vec::new()).0,
            None,
        )),
        PerceptionKind::Network => {
            let dir = model
                .or(scenario.perception.model.as_deref())
                .context("the scenario's [perception] names no model")?;
            let p = &scenario.planner;
            let mut network = NetworkEstimator::open(dir, p.radius_mm * 1e-3, p.n_points)
                .with_context(|| format!("cannot open the network in {}", dir.display()))?;
            trial
                .attach_camera()
                .context("the network estimator needs the camera")?;
            trial.platform_mut().observe_frames(true);
            let (report, error) = {
                let mut agreement = Agreement::new(&mut network);
                let report = trial.run("network", &mut agreement, Vec::new()).0;
                (report, agreement.mean_abs_error())
            };
            let (frames, frames_without_area) = network.frames();
            Ok((
                report,
                Some(NetworkReading {
                    mean_abs_error: error.map_or(f64::NAN, |e| e.0),
                    frames,
                    frames_without_area,
                }),
            ))
        }
    }
}

pub fn run(args: &TrialArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let perception = match args.perception {
        Some(PerceptionChoice::Oracle) => PerceptionKind::Oracle,
        Some(PerceptionChoice::Network) => PerceptionKind::Network,
        None => scenario.perception.kind,
    };
    let (report, reading) = run_trial(&scenario, args.seed, perception, args.model.as_deref())?;
    if args.json {
        let mut json = serde_json::to_value(&report)?;
        if let Some(r) = &reading {
            json["network"] = serde_json::to_value(r)?;
        }
        println!("{json}");
    } else {
        println!(
            "trial {} ({}): {}{} after {:.1} s of drilling ({:.1} min); {}",
            report.seed,
            report.estimator,
            match report.outcome {
                trepan_core::outcome::Outcome::Success => "success",
                trepan_core::outcome::Outcome::Failure => "failure",
            },
            report
                .cause
                .map(|c| format!(" ({})", c.name()))
                .unwrap_or_default(),
            report.drilling_time_s,
            report.drilling_time_s / 60.0,
            report.detail
        );
        println!(
            "  egg: L {:.1} mm, B {:.1} mm, tilt {:.1}°, shell {:.3} mm, membrane {:.3} mm; max membrane penetration {:.1} µm; wall {:.2} s",
            report.egg.length_mm,
            report.egg.breadth_mm,
            report.egg.tilt_deg,
            report.egg.shell_thickness_mm,
            report.egg.membrane_thickness_mm,
            report.max_membrane_penetration_um,
            report.wall_time_s
        );
        if let Some(r) = reading {
            println!(
                "  network: per-point completion {:.3} from the truth on average over {} frames ({} without a drilling area)",
                r.mean_abs_error, r.frames, r.frames_without_area
            );
        }
    }
    Ok(())
}
