//! `trepan batch` and `trepan merge`: Monte Carlo trials over random eggs, one JSON line per
//! trial, a summary with the success rate and its Wilson interval, and a report with plots.
//! The directory's files and their formats: [`store`]; running the trials: [`run`].

mod provenance;
mod run;
mod store;
mod threads;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use anyhow::{Context, anyhow, bail, ensure};
use trepan::scenario::Scenario;
use trepan_core::batch::{BatchLine, Shard, Summary};
use trepan_core::outcome::Outcome;
use trepan_core::scenario::PerceptionKind;
use trepan_core::scenario::ScenarioFiles;

use crate::cli::{BatchArgs, MergeArgs, PerceptionChoice};
use crate::report;
pub use store::read_results;
use store::{
    Appender, IDENTITY, Identity, RESULTS, SUMMARY, dedupe, fnv1a64, write_json, write_results,
};

/// The fingerprint of what the scenario's network estimator reads in `dir`: the weights, and
/// the calibration too where the method reads calibrated completions.
fn model_fingerprint(scenario: &Scenario, dir: &std::path::Path) -> anyhow::Result<String> {
    let weights = dir.join("model.bpk");
    let mut bytes = std::fs::read(&weights)
        .with_context(|| format!("cannot read the network's weights {}", weights.display()))?;
    if scenario.method.rules()?.reading.calibrated {
        let path = dir.join(trepan_net::calibration_file::CALIBRATION_FILE);
        bytes.extend(std::fs::read(&path).with_context(|| {
            format!("cannot read the network's calibration {}", path.display())
        })?);
    }
    if let Some(force) = &scenario.perception.force_model {
        let path = force.join(trepan_net::force_net::FORCE_WEIGHTS_FILE);
        bytes.extend(std::fs::read(&path).with_context(|| {
            format!("cannot read the force model's weights {}", path.display())
        })?);
    }
    Ok(fnv1a64(&bytes))
}

pub fn run(args: &BatchArgs) -> anyhow::Result<()> {
    // The whole chain of files: a change to a file this one extends is a change of the batch.
    let files = ScenarioFiles::read(&args.scenario)?;
    let mut scenario = Scenario::from_files(&files)?;
    if let Some(seed) = args.seed {
        scenario.trials.seed = seed;
    }
    let perception = PerceptionChoice::resolve(args.perception, &scenario);
    let model = match perception {
        PerceptionKind::Oracle => None,
        PerceptionKind::Network => {
            Some(crate::estimators::model_dir(&scenario, args.model.as_deref())?.to_path_buf())
        }
    };
    let model_fingerprint = model
        .as_deref()
        .map(|dir| model_fingerprint(&scenario, dir))
        .transpose()?;
    let scenario_bytes = files.bytes();
    let settings = files.settings_text();
    let trials = args.trials.unwrap_or(scenario.trials.count);
    ensure!(trials > 0, "--trials must be at least 1");
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let identity = Identity {
        scenario: args.scenario.display().to_string(),
        scenario_fnv1a64: fnv1a64(&scenario_bytes),
        scenario_settings_fnv1a64: Some(fnv1a64(settings.as_bytes())),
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
        let previous = Identity::read(out)?;
        let (read, cut) = read_results(&results_path)?;
        finished = dedupe(read, &results_path.display().to_string())?;
        let same = previous.same_experiment(&identity) && previous.shard == identity.shard;
        let another = || {
            anyhow!(
                "{} holds another batch ({} with {} perception, shard {}); it cannot be resumed as {} with {} perception, shard {}",
                out.display(),
                previous.scenario,
                previous.perception,
                previous.shard,
                identity.scenario,
                identity.perception,
                identity.shard
            )
        };
        if !same && !previous.predates_settings_of(&identity) {
            return Err(another());
        }
        // New lines go beside the old ones only if this simulator still drills the old ones
        // as they are (a re-read of a finished batch adds nothing and runs nothing).
        let adds = !pending_trials(trials, &shard, &finished).is_empty();
        if (adds || !same) && !finished.is_empty() {
            let why = if same {
                "the batch is resumed"
            } else {
                "the batch predates the scenario's settings fingerprint and the file's bytes have changed"
            };
            let plan = run::Plan {
                scenario: &scenario,
                perception,
                model: model.as_deref(),
                jobs: 1,
            };
            if let Some(trial) = first_not_reproduced(&finished, why, &plan)? {
                if !same {
                    return Err(another());
                }
                bail!(
                    "{} holds trials this trepan does not reproduce (trial {trial} ends otherwise now: the simulator, the planner or the estimator changed since they were drilled); mixing them would make one batch of two experiments. Run the batch into another --out",
                    out.display()
                );
            }
        }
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

    // Lines are one per trial (deduplicated as read).
    let done = finished.len();
    let pending = pending_trials(trials, &shard, &finished);
    let jobs = args
        .jobs
        .map(usize::from)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    threads::budget_for(jobs);
    eprintln!(
        "batch {} ({} perception): {} trial(s) to run{}, {} job(s) → {}",
        args.scenario.display(),
        identity.perception,
        pending.len(),
        if done == 0 {
            String::new()
        } else {
            format!(" ({done} already done)")
        },
        jobs,
        out.display()
    );
    if let Some(note) = provenance::seed_role_note(scenario.trials.seed)? {
        eprintln!("{note}");
    }
    if let Some(dir) = model.as_deref() {
        let batch_trials: Vec<u64> = (0..trials).filter(|&k| shard.owns(k)).collect();
        let seen = provenance::InSample::of(dir, scenario.trials.seed, &batch_trials)?;
        if let Some(message) = seen.message(dir, batch_trials.len()) {
            eprintln!("{message}");
        }
    }

    // The first Ctrl-C (or SIGTERM, as a cluster scheduler sends) lets running trials finish
    // and be written; a second ends the process at once, the file still holding whole lines.
    let interrupted = crate::interrupt::flag(
        "stopping: running trials finish and are written; press Ctrl-C again to stop now",
        true,
    )?;
    let prior_successes = finished
        .iter()
        .filter(|l| l.outcome() == Outcome::Success)
        .count();
    let plan = run::Plan {
        scenario: &scenario,
        perception,
        model: model.as_deref(),
        jobs,
    };
    let new_lines = run::run_pending(
        &plan,
        &pending,
        Appender::open(&results_path)?,
        (done, prior_successes),
        &interrupted,
    )?;
    let complete = new_lines.len() == pending.len();
    finished.extend(new_lines);
    let finished = dedupe(finished, &results_path.display().to_string())?;
    write_results(&results_path, &finished)?;
    if !complete {
        bail!(
            "interrupted: {} of {} trial(s) of this run finished and are in {}; `--resume` runs the rest",
            finished.len() - done,
            pending.len(),
            results_path.display()
        );
    }
    finish(out, &identity, &finished)
}

/// The trials of `shard` among the batch's first `trials` that `finished` does not hold, in
/// order.
fn pending_trials(trials: u64, shard: &Shard, finished: &[BatchLine]) -> Vec<u64> {
    let done: BTreeSet<u64> = finished.iter().map(|l| l.trial).collect();
    (0..trials)
        .filter(|&k| shard.owns(k) && !done.contains(&k))
        .collect()
}

/// Runs the first finished trial again (by `plan`), saying `why`, and compares the lines, wall time aside:
/// trials are reproducible bit for bit, so a changed setting, simulator or estimator that
/// matters shows there. `Some(trial)` when it ends otherwise now.
fn first_not_reproduced(
    finished: &[BatchLine],
    why: &str,
    plan: &run::Plan,
) -> anyhow::Result<Option<u64>> {
    let Some(first) = finished.first() else {
        return Ok(None);
    };
    eprintln!(
        "{IDENTITY}: {why}; running trial {} again to check that it reproduces",
        first.trial
    );
    let again = run::run_one(plan, first.trial);
    if again.without_wall_time() == first.without_wall_time() {
        eprintln!(
            "trial {} reproduces bit for bit: the same experiment",
            first.trial
        );
        Ok(None)
    } else {
        Ok(Some(first.trial))
    }
}

/// Writes the summary and the report of a finished batch and prints the table.
fn finish(out: &Path, identity: &Identity, lines: &[BatchLine]) -> anyhow::Result<()> {
    let summary = Summary::of(lines);
    let network_error = mean_of(lines.iter().filter_map(|l| l.network?.mean_abs_error));
    let mut json = serde_json::to_value(&summary)?;
    json["scenario"] = identity.scenario.clone().into();
    json["perception"] = identity.perception.clone().into();
    json["network_mean_abs_error"] = network_error.into();
    json["wall_time_s"] = lines.iter().map(BatchLine::wall_time_s).sum::<f64>().into();
    let trials: Vec<u64> = lines.iter().map(|l| l.trial).collect();
    let seen = provenance::record(&mut json, identity, &trials)?;
    write_json(&out.join(SUMMARY), &json)?;
    report::write(out, &identity.title(), &summary, lines, network_error)?;
    print!("{}", table(identity, &summary, network_error));
    if let (Some(seen), Some(model)) = (&seen, identity.model.as_deref())
        && let Some(message) = seen.message(Path::new(model), lines.len())
    {
        println!("{message}");
    }
    println!(
        "results: {}  summary: {}  report: {}",
        out.join(RESULTS).display(),
        out.join(SUMMARY).display(),
        out.join("report.md").display()
    );
    Ok(())
}

fn mean_of(values: impl Iterator<Item = f64>) -> Option<f64> {
    let xs: Vec<f64> = values.collect();
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// The printed summary.
fn table(identity: &Identity, s: &Summary, network_error: Option<f64>) -> String {
    let mut t = format!("{}, {} trials\n", identity.title(), s.trials);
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
            let causes: Vec<String> = s
                .rupture_causes
                .iter()
                .map(|(k, n)| format!("{} {n}", k.replace('_', "-")))
                .collect();
            format!("   ({}; {})", parts.join(", "), causes.join(", "))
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
        let id = Identity::read(dir)?;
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
    let have: BTreeSet<u64> = finished.iter().map(|l| l.trial).collect();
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
    fn the_trepan_methods_model_fingerprint_covers_its_calibration() {
        let dir = std::env::temp_dir().join(format!("trepan-fingerprint-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("model.bpk"), b"weights").unwrap();
        let paper = Scenario::default_with_base(&dir);
        let mut trepan = paper.clone();
        trepan.method = trepan_core::scenario::MethodConfig::of_preset("trepan");
        // The paper's method reads no calibration: none needed, none fingerprinted.
        let weights_only = model_fingerprint(&paper, &dir).unwrap();
        assert_eq!(weights_only, fnv1a64(b"weights"));
        let e = format!("{:#}", model_fingerprint(&trepan, &dir).unwrap_err());
        assert!(e.contains("calibration.json"), "{e}");
        let calibration = dir.join(trepan_net::calibration_file::CALIBRATION_FILE);
        std::fs::write(&calibration, b"one").unwrap();
        let one = model_fingerprint(&trepan, &dir).unwrap();
        std::fs::write(&calibration, b"two").unwrap();
        let two = model_fingerprint(&trepan, &dir).unwrap();
        assert_ne!(one, two);
        assert_eq!(model_fingerprint(&paper, &dir).unwrap(), weights_only);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
