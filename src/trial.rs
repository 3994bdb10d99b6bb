//! `trepan trial`: one simulated trial.

use anyhow::{Context, bail};
use std::path::Path;
use trepan_core::scenario::{BackendKind, PerceptionKind, Scenario};

use trepan_core::kinematics::{CVR038_URDF, SerialChain};
use trepan_core::session::{Agreement, OracleEstimator, Platform};
use trepan_sim::platform::SimPlatform;

use crate::record::{Estimator, Recording, Sink};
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

/// The network estimator for the scenario's circle, from `model` or else the scenario's
/// `[perception] model`.
pub fn open_network(scenario: &Scenario, model: Option<&Path>) -> anyhow::Result<NetworkEstimator> {
    let p = &scenario.planner;
    let dir = model
        .or(scenario.perception.model.as_deref())
        .context("the scenario's [perception] names no model")?;
    NetworkEstimator::open(dir, p.radius_mm * 1e-3, p.n_points)
        .with_context(|| format!("cannot open the network in {}", dir.display()))
}

/// Runs a trial of `scenario` with `seed` and the chosen estimator; `model` overrides the
/// scenario's network.
pub fn run_trial(
    scenario: &Scenario,
    seed: u64,
    perception: PerceptionKind,
    model: Option<&Path>,
) -> anyhow::Result<(TrialReport, Option<NetworkReading>)> {
    run_recorded(scenario, seed, perception, model, None)
}

/// [`run_trial`], logging it into `recording` when given.
pub fn run_recorded(
    scenario: &Scenario,
    seed: u64,
    perception: PerceptionKind,
    model: Option<&Path>,
    recording: Option<&Recording>,
) -> anyhow::Result<(TrialReport, Option<NetworkReading>)> {
    if scenario.backend.kind != BackendKind::Sim {
        bail!(
            "trepan trial runs the simulator; the scenario's backend is \"{}\"",
            scenario.backend.kind.name()
        );
    }
    let mut trial =
        Trial::new(scenario, seed).with_context(|| format!("cannot set up trial {seed}"))?;
    let p = &scenario.planner;
    let mut network = match perception {
        PerceptionKind::Oracle => None,
        PerceptionKind::Network => Some(open_network(scenario, model)?),
    };
    if network.is_some() || recording.is_some() {
        trial.attach_camera().with_context(|| {
            if network.is_some() {
                "the network estimator needs the camera"
            } else {
                "the recording needs the camera"
            }
        })?;
        trial.platform_mut().observe_frames(true);
    }
    let name = perception.name();
    let Some(recording) = recording else {
        return Ok(match network.as_mut() {
            None => (trial.run(name, &mut OracleEstimator, Vec::new()).0, None),
            Some(net) => {
                let (report, error) = {
                    let mut agreement = Agreement::new(net);
                    let report = trial.run(name, &mut agreement, Vec::new()).0;
                    (report, agreement.mean_abs_error())
                };
                (report, Some(reading(net, error)))
            }
        });
    };
    recording.log_setup(
        CVR038_URDF,
        &trial.platform().drilling_frame(),
        p.radius_mm * 1e-3,
    )?;
    let mut ticks = recording.observer(p.radius_mm * 1e-3, p.interpolation, SerialChain::cvr038());
    // The band every 5 s of sim time (every 4th voxel: the groove's shape, a small file).
    let mut next_band_s = 0.0;
    let watch = |platform: &SimPlatform| {
        let t = platform.time_s();
        if t >= next_band_s {
            next_band_s = t + 5.0;
            if let Err(e) = recording.log_band(platform, 4) {
                eprintln!("warning: recording the band: {e:#}");
            }
        }
    };
    let (report, platform, error) = match network.as_mut() {
        None => {
            let mut estimator = recording.estimator(Estimator::Oracle(OracleEstimator));
            let (report, platform) =
                trial.run_watching(name, &mut estimator, vec![&mut ticks], watch);
            (report, platform, None)
        }
        Some(net) => {
            let mut estimator = recording.estimator(Estimator::Network(net));
            let mut agreement = Agreement::new(&mut estimator);
            let (report, platform) =
                trial.run_watching(name, &mut agreement, vec![&mut ticks], watch);
            let error = agreement.mean_abs_error();
            (report, platform, Some(error))
        }
    };
    recording.log_band(&platform, 4)?;
    recording.log_outcome(&report)?;
    let reading = match (network.as_ref(), error) {
        (Some(net), Some(error)) => Some(reading(net, error)),
        _ => None,
    };
    Ok((report, reading))
}

fn reading(net: &NetworkEstimator, error: Option<(f64, usize)>) -> NetworkReading {
    let (frames, frames_without_area) = net.frames();
    NetworkReading {
        mean_abs_error: error.map_or(f64::NAN, |e| e.0),
        frames,
        frames_without_area,
    }
}

pub fn run(args: &TrialArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    if scenario.backend.kind == BackendKind::Real {
        return crate::real::run(args, &scenario);
    }
    if args.arm {
        bail!("--arm is for the real backend; this scenario's backend is \"sim\"");
    }
    let perception = PerceptionChoice::resolve(args.perception, &scenario);
    let sink = match (&args.save, args.spawn) {
        (Some(path), _) => Some(Sink::File(path)),
        (None, true) => Some(Sink::Spawn),
        (None, false) => None,
    };
    let recording = sink.map(Recording::open).transpose()?;
    let (report, reading) = run_recorded(
        &scenario,
        args.seed,
        perception,
        args.model.as_deref(),
        recording.as_ref(),
    )?;
    if let Some(recording) = recording {
        recording.close()?;
        if let Some(path) = &args.save {
            eprintln!(
                "recorded to {} (view it with `rerun {}`)",
                path.display(),
                path.display()
            );
        }
    }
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
