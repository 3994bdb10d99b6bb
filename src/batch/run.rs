//! Running a batch's pending trials: one per worker at a time, each line appended as its
//! trial ends, a progress bar on a terminal (a line per trial elsewhere), and Ctrl-C stopping
//! new trials from starting.

use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;
use trepan::scenario::Scenario;
use trepan_core::batch::{BatchLine, NotRun, TrialResult};
use trepan_core::outcome::Outcome;
use trepan_core::scenario::PerceptionKind;
use trepan_sim::trial::trial_seed;

use super::store::Appender;
use crate::trial::run_trial;

/// What every trial of a batch shares.
pub struct Plan<'a> {
    /// The scenario.
    pub scenario: &'a Scenario,
    /// The estimator.
    pub perception: PerceptionKind,
    /// The network's directory (network batches).
    pub model: Option<&'a Path>,
    /// Worker threads.
    pub jobs: usize,
}

/// The results line of trial `k`: its report (and the network's reading), or why it could
/// not run, a panic included.
pub fn run_one(plan: &Plan<'_>, k: u64) -> BatchLine {
    let seed = trial_seed(plan.scenario.trials.seed, k);
    let started = Instant::now();
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
        run_trial(plan.scenario, seed, plan.perception, plan.model, None)
    }));
    let not_run = |detail: String| BatchLine {
        trial: k,
        result: TrialResult::NotRun(NotRun {
            seed,
            estimator: plan.perception.name().to_owned(),
            detail,
            wall_time_s: started.elapsed().as_secs_f64(),
        }),
        network: None,
    };
    match result {
        Ok(Ok((report, network))) => BatchLine {
            trial: k,
            result: TrialResult::Ran(Box::new(report)),
            network,
        },
        Ok(Err(e)) => not_run(format!("{e:#}")),
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            not_run(format!("panicked: {message}"))
        }
    }
}

/// Running counts for the progress display.
struct Tally {
    done: usize,
    successes: usize,
}

/// Runs the trials `pending` with `plan`, appending each line to `file` as its trial ends,
/// until all have run or `interrupted` is set (trials running then finish and are written).
/// `done` and `successes` are what earlier runs of the batch finished. Returns the new lines.
pub fn run_pending(
    plan: &Plan<'_>,
    pending: &[u64],
    file: Appender,
    (done, successes): (usize, usize),
    interrupted: &AtomicBool,
) -> anyhow::Result<Vec<BatchLine>> {
    let bar = crate::progress::bar(
        pending.len() as u64,
        "[{bar:30}] {pos}/{len} trials, {msg} ({elapsed}, eta {eta})",
    );
    let writer = Mutex::new((file, Tally { done, successes }));
    let write_error = Mutex::new(None::<anyhow::Error>);
    let run_all = |pool: &rayon::ThreadPool| -> Vec<BatchLine> {
        pool.install(|| {
            pending
                .par_iter()
                .with_max_len(1)
                .filter_map(|&k| {
                    if interrupted.load(Ordering::SeqCst) {
                        return None;
                    }
                    let line = run_one(plan, k);
                    let mut guard = writer.lock().unwrap_or_else(|p| p.into_inner());
                    let (file, tally) = &mut *guard;
                    if let Err(e) = file.append(&line) {
                        write_error
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .get_or_insert(e);
                        interrupted.store(true, Ordering::SeqCst);
                    }
                    tally.done += 1;
                    tally.successes += usize::from(line.outcome() == Outcome::Success);
                    let message = format!(
                        "{} of {} succeeded ({:.0} %)",
                        tally.successes,
                        tally.done,
                        100.0 * tally.successes as f64 / tally.done as f64
                    );
                    if bar.is_hidden() {
                        eprintln!("trial {k}: {} — {message}", brief(&line));
                    } else {
                        bar.set_message(message);
                        bar.inc(1);
                    }
                    Some(line)
                })
                .collect()
        })
    };
    // Scoped: every worker thread has ended (its renderer and GL state torn down) before the
    // process exits; pool threads left running at exit crashed Mesa's teardown.
    let lines = rayon::ThreadPoolBuilder::new()
        .num_threads(plan.jobs)
        .build_scoped(|thread| thread.run(), run_all)
        .context("cannot start the worker threads")?;
    bar.finish_and_clear();
    match write_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some(e) => Err(e),
        None => Ok(lines),
    }
}

/// "success after 174.3 s" / "membrane_ruptured: …" for a progress line.
fn brief(line: &BatchLine) -> String {
    match (line.cause(), line.report()) {
        (None, Some(r)) => format!("success after {:.1} s", r.drilling_time_s),
        (cause, _) => format!(
            "{}: {}",
            cause.map_or("failure", |c| c.name()),
            line.detail()
        ),
    }
}
