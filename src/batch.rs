//! `trepan batch` and `trepan merge`: Monte Carlo trials over random eggs, one JSON line per
//! trial, a summary with the success rate and its Wilson interval, and a report with plots.
//!
//! Files in a batch directory:
//! - `batch.json`: what the batch is (scenario and model fingerprints, perception, shard); a
//!   resume or a merge refuses results of another batch.
//! - `results.jsonl`: one line per finished trial, appended and flushed as each ends (so a
//!   crash or Ctrl-C loses only running trials), sorted by trial index when the batch ends.
//! - `summary.json`, `report.md` and its PNG plots: written when the batch ends.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::OpenOptions;
use std::io::{IsTerminal, Write};
use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, bail, ensure};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use trepan_core::batch::{Shard, Summary, TrialLine};
use trepan_core::outcome::Outcome;
use trepan_core::scenario::{PerceptionKind, Scenario};
use trepan_sim::trial::trial_seed;

use crate::cli::{BatchArgs, MergeArgs, PerceptionChoice};
use crate::files::write_atomically;
use crate::report;
use crate::trial::run_trial;

const IDENTITY: &str = "batch.json";
const RESULTS: &str = "results.jsonl";
const SUMMARY: &str = "summary.json";

/// What a batch is: results with the same identity may be resumed and merged together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Identity {
    /// The scenario file, as given.
    scenario: String,
    /// FNV-1a of the scenario file's bytes.
    scenario_fnv1a64: String,
    /// The scenario's batch seed.
    scenario_seed: u64,
    /// `oracle` or `network`.
    perception: String,
    /// The network's directory and FNV-1a of its weights (network batches only).
    model: Option<String>,
    model_fnv1a64: Option<String>,
    /// Trials of the whole batch (all shards).
    trials: u64,
    /// Which part of it this directory holds.
    shard: Shard,
}

impl Identity {
    /// Whether results of `other` belong to the same experiment (trial counts and shards may
    /// differ).
    fn same_experiment(&self, other: &Identity) -> bool {
        self.scenario_fnv1a64 == other.scenario_fnv1a64
            && self.scenario_seed == other.scenario_seed
            && self.perception == other.perception
            && self.model_fnv1a64 == other.model_fnv1a64
    }
}

/// 64-bit FNV-1a: a fingerprint to tell files apart, not a cryptographic hash.
fn fnv1a64(bytes: &[u8]) -> String {
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{hash:016x}")
}

fn read_identity(dir: &Path) -> anyhow::Result<Identity> {
    let path = dir.join(IDENTITY);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a batch identity", path.display()))
}

fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    write_atomically(path, |tmp| Ok(std::fs::write(tmp, text)?))
}

/// One finished trial: its index and its results line (without the newline).
#[derive(Debug, Clone)]
struct Finished {
    trial: u64,
    line: String,
}

/// Reads a results file. A last line cut short (the process was killed while writing it) is
/// dropped and reported in the second value; any other unreadable line is an error naming the
/// file and line.
fn read_results(path: &Path) -> anyhow::Result<(Vec<Finished>, bool)> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), false)),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let complete = text.ends_with('\n');
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::with_capacity(lines.len());
    let mut cut = false;
    for (n, line) in lines.iter().enumerate() {
        let last = n + 1 == lines.len();
        match serde_json::from_str::<TrialLine>(line) {
            Ok(parsed) => out.push(Finished {
                trial: parsed.trial,
                line: (*line).to_owned(),
            }),
            Err(_) if last && !complete => cut = true,
            Err(e) => bail!("{}:{}: not a results line: {e}", path.display(), n + 1),
        }
    }
    Ok((out, cut))
}

/// Sorts by trial index and keeps each trial once; two different lines for one trial (wall
/// time aside) are an error.
fn dedupe(mut finished: Vec<Finished>, source: &str) -> anyhow::Result<Vec<Finished>> {
    finished.sort_by_key(|f| f.trial);
    let mut out: Vec<Finished> = Vec::with_capacity(finished.len());
    for f in finished {
        if let Some(last) = out.last().filter(|l| l.trial == f.trial) {
            ensure!(
                without_wall_time(&last.line)? == without_wall_time(&f.line)?,
                "{source}: trial {} has two different results",
                f.trial
            );
            continue;
        }
        out.push(f);
    }
    Ok(out)
}

fn without_wall_time(line: &str) -> anyhow::Result<Value> {
    let mut v: Value = serde_json::from_str(line)?;
    if let Some(map) = v.as_object_mut() {
        map.remove("wall_time_s");
    }
    Ok(v)
}

fn write_results(path: &Path, finished: &[Finished]) -> anyhow::Result<()> {
    let mut text = String::new();
    for f in finished {
        text.push_str(&f.line);
        text.push('\n');
    }
    write_atomically(path, |tmp| Ok(std::fs::write(tmp, text)?))
}

/// The results line of one trial: the trial report, its index, and the network's agreement.
fn run_one(
    scenario: &Scenario,
    k: u64,
    perception: PerceptionKind,
    model: Option<&Path>,
) -> String {
    let seed = trial_seed(scenario.trials.seed, k);
    let started = Instant::now();
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
        run_trial(scenario, seed, perception, model)
    }));
    let line = match result {
        Ok(Ok((report, reading))) => serde_json::to_value(&report).and_then(|mut v| {
            v["trial"] = k.into();
            if let Some(r) = reading {
                v["network"] = serde_json::to_value(r)?;
            }
            Ok(v)
        }),
        Ok(Err(e)) => Ok(error_line(k, seed, perception, format!("{e:#}"), started)),
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Ok(error_line(
                k,
                seed,
                perception,
                format!("panicked: {message}"),
                started,
            ))
        }
    };
    line.map(|v| v.to_string())
        .unwrap_or_else(|e| error_line(k, seed, perception, e.to_string(), started).to_string())
}

fn error_line(
    k: u64,
    seed: u64,
    perception: PerceptionKind,
    detail: String,
    started: Instant,
) -> Value {
    serde_json::json!({
        "trial": k,
        "seed": seed,
        "estimator": perception.name(),
        "outcome": Outcome::Failure,
        "cause": "error",
        "detail": detail,
        "drilling_time_s": null,
        "max_membrane_penetration_um": null,
        "egg": null,
        "wall_time_s": started.elapsed().as_secs_f64(),
    })
}

/// Running counts for the progress display.
struct Tally {
    done: usize,
    successes: usize,
}

pub fn run(args: &BatchArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let perception = PerceptionChoice::resolve(args.perception, &scenario);
    let model = match perception {
        PerceptionKind::Oracle => None,
        PerceptionKind::Network => Some(
            args.model
                .clone()
                .or_else(|| scenario.perception.model.clone())
                .context("the scenario's [perception] names no model")?,
        ),
    };
    let model_fingerprint = match &model {
        Some(dir) => {
            let weights = dir.join("model.bpk");
            let bytes = std::fs::read(&weights).with_context(|| {
                format!("cannot read the network's weights {}", weights.display())
            })?;
            Some(fnv1a64(&bytes))
        }
        None => None,
    };
    let scenario_bytes = std::fs::read(&args.scenario)
        .with_context(|| format!("cannot read {}", args.scenario.display()))?;
    let trials = args.trials.unwrap_or(scenario.trials.count);
    ensure!(trials > 0, "--trials must be at least 1");
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let identity = Identity {
        scenario: args.scenario.display().to_string(),
        scenario_fnv1a64: fnv1a64(&scenario_bytes),
        scenario_seed: scenario.trials.seed,
        perception: perception.name().into(),
        model: model.as_ref().map(|m| m.display().to_string()),
        model_fnv1a64: model_fingerprint,
        trials,
        shard,
    };

    let out = &args.out;
    let results_path = out.join(RESULTS);
    let mut finished = Vec::new();
    if out.join(IDENTITY).exists() || results_path.exists() {
        ensure!(
            args.resume,
            "{} already holds a batch; pass --resume to go on with it, or choose another --out",
            out.display()
        );
        let previous = read_identity(out)?;
        ensure!(
            previous.same_experiment(&identity) && previous.shard == identity.shard,
            "{} holds another batch ({} with {} perception, shard {}); it cannot be resumed as {} with {} perception, shard {}",
            out.display(),
            previous.scenario,
            previous.perception,
            previous.shard,
            identity.scenario,
            identity.perception,
            identity.shard
        );
        let (read, cut) = read_results(&results_path)?;
        finished = dedupe(read, &results_path.display().to_string())?;
        if cut {
            eprintln!(
                "{}: dropped a last line cut short by an interruption",
                results_path.display()
            );
            write_results(&results_path, &finished)?;
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_json(&out.join(IDENTITY), &identity)?;

    let done: BTreeSet<u64> = finished.iter().map(|f| f.trial).collect();
    let pending: Vec<u64> = (0..trials)
        .filter(|&k| shard.owns(k) && !done.contains(&k))
        .collect();
    let jobs = args
        .jobs
        .map(usize::from)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!(
        "batch {} ({} perception): {} trial(s) to run{}, {} job(s) → {}",
        args.scenario.display(),
        identity.perception,
        pending.len(),
        if done.is_empty() {
            String::new()
        } else {
            format!(" ({} already done)", done.len())
        },
        jobs,
        out.display()
    );

    let interrupted = interrupt_flag()?;
    let file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&results_path)
        .with_context(|| format!("cannot open {}", results_path.display()))?;
    let bar = progress(pending.len() as u64);
    let prior_successes = finished
        .iter()
        .filter(|f| f.line.contains(r#""outcome":"success""#))
        .count();
    let writer = Mutex::new((
        file,
        Tally {
            done: done.len(),
            successes: prior_successes,
        },
    ));
    let write_error = Mutex::new(None::<anyhow::Error>);
    let started = AtomicUsize::new(0);
    // Scoped: every worker thread has ended (its renderer and GL state torn down) before the
    // process exits; pool threads left running at exit crashed Mesa's teardown.
    let run_all =
        |pool: &rayon::ThreadPool| -> Vec<Finished> {
            pool.install(|| {
                pending
                    .par_iter()
                    .with_max_len(1)
                    .filter_map(|&k| {
                        if interrupted.load(Ordering::SeqCst) {
                            return None;
                        }
                        started.fetch_add(1, Ordering::Relaxed);
                        let line = run_one(&scenario, k, perception, model.as_deref());
                        let success = line.contains(r#""outcome":"success""#);
                        let mut guard = writer.lock().unwrap_or_else(|p| p.into_inner());
                        let (file, tally) = &mut *guard;
                        // One write per line: an interruption leaves whole lines (or a cut last one,
                        // which a resume drops).
                        if let Err(e) = file
                            .write_all(format!("{line}\n").as_bytes())
                            .and_then(|()| file.flush())
                        {
                            write_error
                                .lock()
                                .unwrap_or_else(|p| p.into_inner())
                                .get_or_insert(anyhow::Error::new(e).context(format!(
                                    "cannot append to {}",
                                    results_path.display()
                                )));
                            interrupted.store(true, Ordering::SeqCst);
                        }
                        tally.done += 1;
                        tally.successes += usize::from(success);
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
                        Some(Finished { trial: k, line })
                    })
                    .collect()
            })
        };
    let new_lines = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build_scoped(|thread| thread.run(), run_all)
        .context("cannot start the worker threads")?;
    bar.finish_and_clear();
    if let Some(e) = write_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let complete = new_lines.len() == pending.len();
    finished.extend(new_lines);
    let finished = dedupe(finished, &results_path.display().to_string())?;
    write_results(&results_path, &finished)?;
    if !complete {
        bail!(
            "interrupted: {} of {} trial(s) of this run finished and are in {}; `--resume` runs the rest",
            finished.len() - done.len(),
            pending.len(),
            results_path.display()
        );
    }
    finish(out, &identity, &finished)
}

/// Sets a flag on the first Ctrl-C (or SIGTERM, as a cluster scheduler sends): no new trial
/// starts, running ones finish and are written. A second one ends the process at once; the
/// results file still holds whole lines.
fn interrupt_flag() -> anyhow::Result<&'static AtomicBool> {
    static FLAG: AtomicBool = AtomicBool::new(false);
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    let mut result = Ok(());
    INSTALLED.call_once(|| {
        result = ctrlc::set_handler(|| {
            if FLAG.swap(true, Ordering::SeqCst) {
                eprintln!("\nstopped");
                std::process::exit(130);
            }
            eprintln!(
                "\nstopping: running trials finish and are written; press Ctrl-C again to stop now"
            );
        });
    });
    result.context("cannot install the Ctrl-C handler")?;
    Ok(&FLAG)
}

fn progress(len: u64) -> ProgressBar {
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(len)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("[{bar:30}] {pos}/{len} trials, {msg} ({elapsed}, eta {eta})")
            .expect("template"),
    );
    bar
}

/// "success after 174.3 s" / "membrane_ruptured (…)" for a progress line.
fn brief(line: &str) -> String {
    let v: Value = serde_json::from_str(line).unwrap_or(Value::Null);
    match v["cause"].as_str() {
        None => format!(
            "success after {:.1} s",
            v["drilling_time_s"].as_f64().unwrap_or(f64::NAN)
        ),
        Some(cause) => format!("{cause}: {}", v["detail"].as_str().unwrap_or("")),
    }
}

/// Writes the summary and the report of a finished batch and prints the table.
fn finish(out: &Path, identity: &Identity, finished: &[Finished]) -> anyhow::Result<()> {
    // Each line parsed once; the summary's fields are read from the parsed value.
    let values: Vec<Value> = finished
        .iter()
        .map(|f| serde_json::from_str(&f.line))
        .collect::<Result<_, _>>()
        .context("a results line")?;
    let lines: Vec<TrialLine> = values
        .iter()
        .map(TrialLine::deserialize)
        .collect::<Result<_, _>>()
        .context("a results line")?;
    let summary = Summary::of(&lines);
    let network_error = mean_of(&values, |v| v["network"]["mean_abs_error"].as_f64());
    let mut json = serde_json::to_value(&summary)?;
    json["scenario"] = identity.scenario.clone().into();
    json["perception"] = identity.perception.clone().into();
    json["network_mean_abs_error"] = network_error.into();
    json["wall_time_s"] = values
        .iter()
        .filter_map(|v| v["wall_time_s"].as_f64())
        .sum::<f64>()
        .into();
    write_json(&out.join(SUMMARY), &json)?;
    report::write(
        out,
        identity_title(identity).as_str(),
        &summary,
        &lines,
        network_error,
    )?;
    print!("{}", table(identity, &summary, network_error));
    println!(
        "results: {}  summary: {}  report: {}",
        out.join(RESULTS).display(),
        out.join(SUMMARY).display(),
        out.join("report.md").display()
    );
    Ok(())
}

fn identity_title(identity: &Identity) -> String {
    format!("{} ({} perception)", identity.scenario, identity.perception)
}

fn mean_of(values: &[Value], get: impl Fn(&Value) -> Option<f64>) -> Option<f64> {
    let xs: Vec<f64> = values.iter().filter_map(get).collect();
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// The printed summary.
fn table(identity: &Identity, s: &Summary, network_error: Option<f64>) -> String {
    let mut t = format!("{}, {} trials\n", identity_title(identity), s.trials);
    t += &format!(
        "  success              {:>4} / {:<4} {:5.1} %   95 % Wilson interval {:.1}–{:.1} %\n",
        s.successes,
        s.trials,
        100.0 * s.success_rate,
        100.0 * s.wilson95_low,
        100.0 * s.wilson95_high
    );
    for (cause, n) in &s.causes {
        let kinds = if cause == "membrane_ruptured" && !s.ruptures.is_empty() {
            let parts: Vec<String> = s.ruptures.iter().map(|(k, n)| format!("{k} {n}")).collect();
            format!("   ({})", parts.join(", "))
        } else {
            String::new()
        };
        t += &format!("  {:<20} {n:>4}{kinds}\n", cause.replace('_', " "));
    }
    if let Some(d) = s.drilling_time_s {
        t += &format!(
            "  drilling time of the successes: mean {:.1} min, median {:.1} min, p90 {:.1} min\n",
            d.mean / 60.0,
            d.median / 60.0,
            d.p90 / 60.0
        );
    }
    if let Some(e) = network_error {
        t += &format!("  network: per-point completion {e:.3} from the truth on average\n");
    }
    t
}

pub fn merge(args: &MergeArgs) -> anyhow::Result<()> {
    ensure!(!args.dirs.is_empty(), "name at least one batch directory");
    let mut identity: Option<Identity> = None;
    let mut all = Vec::new();
    let mut shards = BTreeMap::new();
    for dir in &args.dirs {
        let id = read_identity(dir)?;
        if let Some(first) = &identity {
            ensure!(
                first.same_experiment(&id),
                "{} holds another batch than {} ({} with {} perception against {} with {} perception, or other scenario or model contents)",
                dir.display(),
                args.dirs[0].display(),
                id.scenario,
                id.perception,
                first.scenario,
                first.perception
            );
        }
        let path = dir.join(RESULTS);
        ensure!(path.exists(), "{}: no results file", path.display());
        let (read, cut) = read_results(&path)?;
        if cut {
            eprintln!("{}: ignoring a last line cut short", path.display());
        }
        shards.insert(dir.display().to_string(), (id.shard, read.len()));
        all.extend(read);
        let trials = identity
            .as_ref()
            .map_or(id.trials, |f| f.trials.max(id.trials));
        identity = Some(Identity {
            trials,
            shard: Shard::WHOLE,
            ..identity.unwrap_or(id)
        });
    }
    let identity = identity.expect("at least one directory");
    let finished = dedupe(all, "the merged directories")?;
    let have: BTreeSet<u64> = finished.iter().map(|f| f.trial).collect();
    let missing: Vec<u64> = (0..identity.trials).filter(|k| !have.contains(k)).collect();
    for (dir, (shard, n)) in &shards {
        eprintln!("{dir}: shard {shard}, {n} trial(s)");
    }
    if !missing.is_empty() {
        let shown: Vec<String> = missing.iter().take(10).map(u64::to_string).collect();
        eprintln!(
            "warning: {} of {} trial(s) missing (trial {}{})",
            missing.len(),
            identity.trials,
            shown.join(", "),
            if missing.len() > 10 { ", …" } else { "" }
        );
    }
    let out = &args.out;
    ensure!(
        !out.join(RESULTS).exists() || args.force,
        "{} already holds results; pass --force to replace them",
        out.display()
    );
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_json(&out.join(IDENTITY), &identity)?;
    write_results(&out.join(RESULTS), &finished)?;
    finish(out, &identity, &finished)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_last_line_is_dropped_and_a_broken_middle_line_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RESULTS);
        let good = r#"{"trial":0,"seed":1,"outcome":"success","cause":null,"drilling_time_s":1.0}"#;
        std::fs::write(&path, format!("{good}\n{{\"trial\":1,\"se")).unwrap();
        let (read, cut) = read_results(&path).unwrap();
        assert!(cut);
        assert_eq!(read.len(), 1);
        std::fs::write(&path, format!("{good}\nnot json\n{good}\n")).unwrap();
        let e = read_results(&path).unwrap_err().to_string();
        assert!(e.contains("results.jsonl:2"), "{e}");
    }

    #[test]
    fn duplicates_must_agree_apart_from_wall_time() {
        let line = |wall: f64, t: f64| Finished {
            trial: 3,
            line: format!(
                r#"{{"trial":3,"seed":1,"outcome":"success","cause":null,"drilling_time_s":{t},"wall_time_s":{wall}}}"#
            ),
        };
        assert_eq!(
            dedupe(vec![line(1.0, 5.0), line(2.0, 5.0)], "x")
                .unwrap()
                .len(),
            1
        );
        let e = dedupe(vec![line(1.0, 5.0), line(1.0, 6.0)], "x").unwrap_err();
        assert!(e.to_string().contains("trial 3"), "{e}");
    }

    #[test]
    fn fnv1a_matches_the_reference_values() {
        assert_eq!(fnv1a64(b""), "cbf29ce484222325");
        assert_eq!(fnv1a64(b"a"), "af63dc4c8601ec8c");
    }
}
