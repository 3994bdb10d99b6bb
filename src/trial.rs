//! `trepan trial`: one simulated trial (on the real backend, [`crate::real`]).
//!
//! A trial's estimator is built as one chain: the oracle or the network, wrapped by the
//! recording when the trial is recorded, wrapped by the agreement measure.

use std::path::Path;

use anyhow::{Context, bail};
use trepan::scenario::{Backend, Scenario};
use trepan_core::batch::NetworkReading;
use trepan_core::kinematics::{CVR038_URDF, SerialChain};
use trepan_core::outcome::{Outcome, TrialReport};
use trepan_core::scenario::PerceptionKind;
use trepan_core::session::{Agreement, CompletionEstimator, Observer, OracleEstimator, Platform};
use trepan_net::force_net::ForceNetEstimator;
use trepan_sim::platform::SimPlatform;
use trepan_sim::trial::Trial;

use crate::cli::{PerceptionChoice, TrialArgs};
use crate::estimators::open_network;
use crate::trial_log::{Sink, TrialLog};

/// Opens the recorder for `sink`.
#[cfg(feature = "rerun")]
fn open_recording(sink: Sink<'_>) -> anyhow::Result<Box<dyn TrialLog>> {
    Ok(Box::new(crate::record::Recording::open(sink)?))
}

/// Without the `rerun` feature there is no recorder: says how to build one.
#[cfg(not(feature = "rerun"))]
fn open_recording(sink: Sink<'_>) -> anyhow::Result<Box<dyn TrialLog>> {
    let asked = match sink {
        Sink::File(path) => format!("--save {}", path.display()),
        Sink::Spawn => "--spawn".to_string(),
    };
    bail!(
        "{asked}: recording a trial needs trepan built with the `rerun` feature \
         (`cargo run --release --features rerun -- trial ...`)"
    )
}

/// Refuses a scenario whose backend is not the simulator, naming the command.
pub fn require_sim(scenario: &Scenario, command: &str) -> anyhow::Result<()> {
    if scenario.backend != Backend::Sim {
        bail!(
            "{command} runs the simulator; the scenario's backend is \"{}\"",
            scenario.backend.name()
        );
    }
    Ok(())
}

/// Runs a trial of `scenario` with `seed` and the chosen estimator (`model` overrides the
/// scenario's network), logging it into `recording` when given. The network's reading comes
/// back with network trials.
pub fn run_trial(
    scenario: &Scenario,
    seed: u64,
    perception: PerceptionKind,
    model: Option<&Path>,
    recording: Option<&dyn TrialLog>,
) -> anyhow::Result<(TrialReport, Option<NetworkReading>)> {
    require_sim(scenario, "trepan trial")?;
    let mut trial = Trial::new(&scenario.sim_scenario(), seed)
        .with_context(|| format!("cannot set up trial {seed}"))?;
    if let Some(dir) = &scenario.perception.force_model {
        let force = ForceNetEstimator::open(dir)
            .with_context(|| format!("cannot open the force model in {}", dir.display()))?;
        trial = trial.with_force_estimator(Box::new(force));
    }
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
    let p = &scenario.planner;
    let radius_m = p.radius_mm * 1e-3;
    let mut ticks = None;
    if let Some(recording) = recording {
        recording.log_setup(CVR038_URDF, &trial.drilling_frame(), radius_m)?;
        ticks = Some(recording.observer(radius_m, p.interpolation, SerialChain::cvr038()));
    }

    let mut oracle = OracleEstimator::new();
    let base: &mut dyn CompletionEstimator = match network.as_mut() {
        Some(net) => net,
        None => &mut oracle,
    };
    let mut chain: Box<dyn CompletionEstimator + '_> = Box::new(base);
    if let Some(recording) = recording {
        chain = recording.estimator(chain);
    }
    let mut estimator = Agreement::new(chain);
    let observers: Vec<&mut dyn Observer> = ticks
        .iter_mut()
        .map(|t| -> &mut dyn Observer { t.as_mut() })
        .collect();
    // The band every 5 s of sim time (every 4th voxel: the groove's shape, a small file).
    let mut next_band_s = 0.0;
    let watch = |platform: &SimPlatform| {
        if let Some(recording) = recording
            && platform.time_s() >= next_band_s
        {
            next_band_s = platform.time_s() + 5.0;
            if let Err(e) = recording.log_band(platform, 4) {
                eprintln!("warning: recording the band: {e:#}");
            }
        }
    };
    let (report, platform) =
        trial.run_watching(perception.name(), &mut estimator, observers, watch);
    if let Some(recording) = recording {
        recording.log_band(&platform, 4)?;
        recording.log_outcome(&report)?;
    }
    let error = estimator.mean_abs_error();
    drop(estimator);
    let reading = network.map(|net| {
        let (frames, frames_without_area) = net.frames();
        NetworkReading {
            mean_abs_error: error.map(|e| e.0),
            frames,
            frames_without_area,
        }
    });
    Ok((report, reading))
}

pub fn run(args: &TrialArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    if let Backend::Real(_) = scenario.backend {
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
    let recording = sink.map(open_recording).transpose()?;
    let (report, reading) = run_trial(
        &scenario,
        args.seed,
        perception,
        args.model.as_deref(),
        recording.as_deref(),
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
                Outcome::Success => "success",
                Outcome::Failure => "failure",
            },
            report
                .cause
                .map(|c| format!(" ({})", c.name()))
                .unwrap_or_default(),
            report.drilling_time_s,
            report.drilling_time_s / 60.0,
            report.detail
        );
        if let Some(egg) = &report.egg {
            println!(
                "  egg: L {:.1} mm, B {:.1} mm, tilt {:.1}°, apex {:.2} mm off the circle's centre, heights along the circle spread {:.2} mm, shell {:.3} mm, membrane {:.3} mm; max membrane penetration {:.1} µm; wall {:.2} s",
                egg.length_mm,
                egg.breadth_mm,
                egg.tilt_deg,
                egg.apex_offset_mm.unwrap_or(f64::NAN),
                egg.height_spread_mm.unwrap_or(f64::NAN),
                egg.shell_thickness_mm,
                egg.membrane_thickness_mm,
                report.max_membrane_penetration_um,
                report.wall_time_s
            );
        }
        if let Some(skull) = &report.skull {
            println!(
                "  skull: circle centred ML {:.2} mm, AP {:.2} mm from bregma, surface tilted {:.1}° there (roll {:.1}°, pitch {:.1}°), heights along the circle spread {:.2} mm, bone {:.0} µm at the centre, dura {:.0} µm; max dura penetration {:.1} µm; wall {:.2} s",
                skull.centre_ml_mm,
                skull.centre_ap_mm,
                skull.surface_tilt_deg,
                skull.roll_deg,
                skull.pitch_deg,
                skull.height_spread_mm,
                skull.bone_thickness_um,
                skull.dura_thickness_um,
                report.max_membrane_penetration_um,
                report.wall_time_s
            );
        }
        if let Some(f) = &report.force {
            println!(
                "  force: thrust up to {:.0} mN, cutting {:.0} mN, command ahead of the cut by up to {:.1} µm, shell bent {:.1} µm, membrane worn {:.1} µm; sensor: {} samples, changed by up to {:.0} mN",
                f.max_thrust_mn,
                f.max_cutting_mn,
                f.max_lag_um,
                f.max_shell_deflection_um,
                f.max_membrane_wear_um,
                f.samples,
                f.max_sensed_change_mn
            );
        }
        if let Some(r) = reading {
            println!(
                "  network: per-point completion {:.3} from the truth on average over {} frames ({} without a drilling area)",
                r.mean_abs_error.unwrap_or(f64::NAN),
                r.frames,
                r.frames_without_area
            );
        }
    }
    Ok(())
}
