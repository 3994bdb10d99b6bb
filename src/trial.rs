//! `trepan trial`: one simulated trial.

use anyhow::{Context, bail};
use trepan_core::scenario::{BackendKind, PerceptionKind, Scenario};
use trepan_core::session::OracleEstimator;
use trepan_sim::trial::{Trial, TrialReport};

use crate::cli::{PerceptionChoice, TrialArgs};

/// Runs a trial of `scenario` with `seed` and the chosen estimator.
pub fn run_trial(
    scenario: &Scenario,
    seed: u64,
    perception: PerceptionKind,
) -> anyhow::Result<TrialReport> {
    if scenario.backend.kind != BackendKind::Sim {
        bail!(
            "trepan trial runs the simulator; the scenario's backend is \"{}\"",
            scenario.backend.kind.name()
        );
    }
    let trial =
        Trial::new(scenario, seed).with_context(|| format!("cannot set up trial {seed}"))?;
    match perception {
        PerceptionKind::Oracle => Ok(trial.run("oracle", &mut OracleEstimator, Vec::new()).0),
        PerceptionKind::Network => bail!(
            "the network estimator is not available yet (no trained model in this build); run with --perception oracle"
        ),
    }
}

pub fn run(args: &TrialArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let perception = match args.perception {
        Some(PerceptionChoice::Oracle) => PerceptionKind::Oracle,
        Some(PerceptionChoice::Network) => PerceptionKind::Network,
        None => scenario.perception.kind,
    };
    let report = run_trial(&scenario, args.seed, perception)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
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
    }
    Ok(())
}
