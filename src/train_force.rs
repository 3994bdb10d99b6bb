//! `trepan train-force`: the force model (`trepan_net::force_net`) trained on the windows of
//! simulated trials and measured on held-out ones (docs/network.md, "Force model").
//!
//! The trials run the scenario's method, driven by the oracle or (`--drive network`) by the
//! scenario's network as a batch would run it, fused with the scenario's force model if it
//! names one; either way each pass's window is labelled with the simulator's exact
//! completion of its point when the pass ended. Windows of network-driven trials are the ones
//! the method meets at run time: a network that lags the cut drives the path deeper under the
//! surface than the oracle does, and a model trained on the oracle's windows reads that depth
//! as completion. Training and test
//! trials are disjoint ranges of trial indices (neither overlaps the image network's training,
//! test or calibration trials). The model directory gets `force.json`, `force.bpk` and
//! `metrics.json` (the configuration, the trial ranges and the held-out metrics).

use std::path::Path;

use anyhow::{Context, bail, ensure};
use serde::Serialize;
use trepan::scenario::Scenario;
use trepan_core::force_window::LabelledWindow;
use trepan_core::scenario::PerceptionKind;
use trepan_net::force_net::ForceNetConfig;
use trepan_net::force_train::{ForceMetrics, ForceTrainConfig, evaluate, train};
use trepan_sim::trial::trial_seed;

use crate::cli::TrainForceArgs;
use crate::trial::{require_sim, run_trial};

/// What `metrics.json` holds.
#[derive(Debug, Serialize)]
struct MetricsFile<'a> {
    scenario_seed: u64,
    method: &'static str,
    /// What drove the trials: "oracle" or "network".
    driven_by: &'static str,
    /// The force model fused while they drove (network-driven trials of a scenario naming one).
    #[serde(skip_serializing_if = "Option::is_none")]
    fused_force_model: Option<String>,
    train_trials: [u64; 2],
    test_trials: [u64; 2],
    train_windows: usize,
    epochs: usize,
    final_loss: f64,
    test: &'a ForceMetrics,
}

/// One thread's trials: each trial's index and windows.
type TrialWindows = anyhow::Result<Vec<(u64, Vec<LabelledWindow>)>>;

/// The labelled windows of trials `first..first + count`, `jobs` at a time, driven by
/// `drive`.
fn windows(
    scenario: &Scenario,
    drive: PerceptionKind,
    first: u64,
    count: u64,
    jobs: usize,
) -> anyhow::Result<Vec<LabelledWindow>> {
    let indices: Vec<u64> = (first..first + count).collect();
    let chunks: Vec<Vec<u64>> = (0..jobs)
        .map(|j| indices.iter().copied().skip(j).step_by(jobs).collect())
        .collect();
    let results: Vec<TrialWindows> = std::thread::scope(|s| {
        let handles: Vec<_> = chunks
            .iter()
            .map(|chunk| {
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|&k| {
                            let seed = trial_seed(scenario.trials.seed, k);
                            let (report, _) = run_trial(scenario, seed, drive, None, None)
                                .with_context(|| format!("trial {k}"))?;
                            eprintln!(
                                "trial {k}: {} windows, {:?} after {:.0} s",
                                report.pass_windows.len(),
                                report.outcome,
                                report.drilling_time_s
                            );
                            Ok((k, report.pass_windows))
                        })
                        .collect()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a trial thread panicked"))
            .collect()
    });
    let mut all = Vec::new();
    for r in results {
        all.extend(r?);
    }
    // Trial order, whatever the threads' interleaving: the training is reproducible.
    all.sort_by_key(|(k, _)| *k);
    Ok(all.into_iter().flat_map(|(_, w)| w).collect())
}

/// Runs the command.
pub fn run(args: &TrainForceArgs) -> anyhow::Result<()> {
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(seed) = args.trials_seed {
        scenario.trials.seed = seed;
    }
    require_sim(&scenario, "trepan train-force")?;
    let method = scenario.method.rules()?;
    ensure!(
        method.needs_force(),
        "{}: method \"{}\" reads no force; the windows need a method that does",
        args.scenario.display(),
        method.name
    );
    let drive = args.drive.kind();
    scenario.perception.kind = drive;
    if args
        .out
        .join(trepan_net::force_net::FORCE_WEIGHTS_FILE)
        .exists()
        && !args.force
    {
        bail!(
            "{} holds a force model; --force replaces it",
            args.out.display()
        );
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let train_windows = windows(&scenario, drive, args.first_trial, args.trials, jobs)?;
    let test_first = args.first_test_trial;
    ensure!(
        test_first >= args.first_trial + args.trials
            || test_first + args.test_trials <= args.first_trial,
        "the test trials {test_first}.. overlap the training trials {}..{}",
        args.first_trial,
        args.first_trial + args.trials
    );
    let test_windows = windows(&scenario, drive, test_first, args.test_trials, jobs)?;
    let config = ForceTrainConfig::new(ForceNetConfig::new())
        .with_epochs(args.epochs as usize)
        .with_seed(args.seed);
    let mut final_loss = f64::NAN;
    let net = train(&train_windows, &config, |epoch, loss| {
        final_loss = loss;
        if epoch % 10 == 9 || epoch + 1 == args.epochs as usize {
            eprintln!("epoch {}: loss {loss:.4}", epoch + 1);
        }
    })?;
    let metrics = evaluate(&net, &test_windows);
    print_metrics(&metrics, train_windows.len());
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    net.save(&config.model, &args.out)?;
    let file = MetricsFile {
        scenario_seed: scenario.trials.seed,
        method: method.name,
        driven_by: drive.name(),
        fused_force_model: match drive {
            PerceptionKind::Network => scenario
                .perception
                .force_model
                .as_ref()
                .map(|p| p.display().to_string()),
            PerceptionKind::Oracle => None,
        },
        train_trials: [args.first_trial, args.first_trial + args.trials],
        test_trials: [test_first, test_first + args.test_trials],
        train_windows: train_windows.len(),
        epochs: args.epochs as usize,
        final_loss,
        test: &metrics,
    };
    write_metrics(&args.out, &file)?;
    println!("wrote {}", args.out.display());
    Ok(())
}

fn write_metrics(dir: &Path, file: &MetricsFile<'_>) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(file)?;
    crate::files::write_atomically(&dir.join("metrics.json"), |tmp| {
        Ok(std::fs::write(tmp, format!("{text}\n"))?)
    })
}

fn print_metrics(m: &ForceMetrics, train: usize) {
    println!(
        "{} test windows ({} for training): completion error {:.3} mean, {:.3} rms; \
         {:.0} % within 1 stated σ, {:.0} % within 2; {:.0} µs per window",
        m.windows,
        train,
        m.mean_abs_error,
        m.rms_error,
        100.0 * m.within_1_std,
        100.0 * m.within_2_std,
        m.latency_us
    );
    println!("true completion   windows   mean |error|   mean error   mean σ");
    for b in &m.by_band {
        println!(
            "{:.1}–{:.1}           {:>6}    {:.3}          {:+.3}       {:.3}",
            b.from, b.to, b.count, b.mean_abs_error, b.mean_signed_error, b.mean_std
        );
    }
}
