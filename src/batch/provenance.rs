//! Whether a batch drills specimens its network has seen: its trials against the model's
//! recorded data (`data.json`, [`trepan_net::provenance`]), said when the batch starts and kept
//! in its summary with the commit that ran it.

use std::path::Path;

use anyhow::Context;
use serde_json::{Value, json};
use trepan_net::provenance::{DATA_FILE, ModelData, Overlap};

use trepan::seeds::{SEEDS_FILE, SeedRole, SeedRoles};

use super::store::Identity;

/// A network batch's trials against its model's data.
#[derive(Debug, Clone)]
pub struct InSample {
    /// The model's record; `None` for a model that has none.
    pub data: Option<ModelData>,
    /// The model's ranges that hold some of the batch's trials.
    pub overlaps: Vec<Overlap>,
}

impl InSample {
    /// The trials `trials` (numbers under scenario seed `seed`) against the record of the
    /// model in `model`.
    pub fn of(model: &Path, seed: u64, trials: &[u64]) -> anyhow::Result<Self> {
        let data = ModelData::read(model).context("reading the network's data record")?;
        let overlaps = data
            .as_ref()
            .map(|d| d.overlaps(seed, trials))
            .unwrap_or_default();
        Ok(Self { data, overlaps })
    }

    /// `Some(true)` when some trial is in the model's data, `None` when the model has no
    /// record.
    pub fn in_sample(&self) -> Option<bool> {
        self.data.as_ref().map(|_| !self.overlaps.is_empty())
    }

    /// What the terminal is told, if anything: the overlaps, or that they are unknown.
    pub fn message(&self, model: &Path, trials: usize) -> Option<String> {
        if self.data.is_none() {
            return Some(format!(
                "note: {} has no {DATA_FILE}: whether these trials are in the network's data is unknown",
                model.display()
            ));
        }
        if self.overlaps.is_empty() {
            return None;
        }
        let each: Vec<String> = self
            .overlaps
            .iter()
            .map(|o| {
                format!(
                    "{} of them in its {} data ({})",
                    o.trials,
                    o.role.name(),
                    o.range
                )
            })
            .collect();
        Some(format!(
            "warning: in-sample: of these {trials} trial(s), {}; the network may read them better than eggs it never saw",
            each.join(", ")
        ))
    }
}

/// Adds to a summary what made the batch: the scenario's fingerprint and seed, the trials, the
/// model and its hash, the commit, the model's data and whether `trials` are in it (an oracle
/// batch reads no model: `in_sample` false). The overlaps, for the terminal.
pub fn record(
    summary: &mut Value,
    identity: &Identity,
    trials: &[u64],
) -> anyhow::Result<Option<InSample>> {
    summary["scenario_fnv1a64"] = identity.scenario_fnv1a64.clone().into();
    summary["scenario_seed"] = identity.scenario_seed.into();
    summary["trial_numbers"] = trials.into();
    summary["model"] = identity.model.clone().into();
    summary["model_fnv1a64"] = identity.model_fnv1a64.clone().into();
    summary["git_commit"] = git_commit(Path::new(&identity.scenario)).into();
    summary["git_dirty"] = git_dirty(Path::new(&identity.scenario)).into();
    // The command line that wrote this summary, what re-makes a committed result; the binary
    // named as a user runs it, not by where this machine keeps it.
    let command: Vec<String> = std::iter::once("trepan".to_owned())
        .chain(std::env::args().skip(1))
        .collect();
    summary["command"] = command.into();
    let seen = identity
        .model
        .as_deref()
        .map(|m| InSample::of(Path::new(m), identity.scenario_seed, trials))
        .transpose()?;
    match &seen {
        Some(seen) => {
            for (key, value) in [
                ("in_sample", json!(seen.in_sample())),
                ("in_sample_overlaps", json!(seen.overlaps)),
                ("model_data", json!(seen.data)),
            ] {
                summary[key] = value;
            }
        }
        None => {
            summary["in_sample"] = false.into();
            summary["model_data"] = Value::Null;
        }
    }
    Ok(seen)
}

/// A line for the terminal when the batch's seed is the test seed or a legacy one
/// (`experiments/seeds.toml` of the working directory, where there is one).
pub fn seed_role_note(seed: u64) -> anyhow::Result<Option<String>> {
    let path = Path::new(SEEDS_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let roles = SeedRoles::load(path)?;
    Ok(match roles.role(seed) {
        Some(SeedRole::Test) => Some(format!(
            "note: seed {seed} is the test seed ({SEEDS_FILE}): read it once per frozen release \
             of the models and methods, and tune nothing on what it shows"
        )),
        Some(SeedRole::Legacy) => Some(format!(
            "note: seed {seed} is a legacy seed ({SEEDS_FILE}): the shipped models and settings \
             were made on it, so its results are not out-of-sample"
        )),
        _ => None,
    })
}

/// The commit of the repository holding `path`, if `git` can tell.
pub fn git_commit(path: &Path) -> Option<String> {
    let out = git_in(path, &["rev-parse", "HEAD"])?;
    let commit = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (out.status.success() && !commit.is_empty()).then_some(commit)
}

/// Whether the checkout holding `path` has changes to tracked files since its commit (the
/// commit then does not say what ran); `None` outside a git checkout.
pub fn git_dirty(path: &Path) -> Option<bool> {
    let out = git_in(path, &["status", "--porcelain", "--untracked-files=no"])?;
    out.status.success().then_some(!out.stdout.is_empty())
}

fn git_in(path: &Path, args: &[&str]) -> Option<std::process::Output> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::process::Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use trepan_net::provenance::{DataRange, Role};

    #[test]
    fn a_batch_is_told_whether_its_trials_are_in_the_models_data() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path();
        // No record: unknown, and said so.
        let seen = InSample::of(model, 2023, &[0, 1]).unwrap();
        assert_eq!(seen.in_sample(), None);
        assert!(seen.message(model, 2).unwrap().contains("no data.json"));
        let mut data = ModelData::default();
        data.add(
            Role::Calibrate,
            DataRange {
                scenario: "scenarios/paper-egg.toml".into(),
                seed: 2023,
                trials: [50000, 50004],
            },
        );
        data.write(model).unwrap();
        // Other trials of the seed, and the same trials of another seed: out of sample.
        for (seed, trials) in [(2023, vec![0, 1, 49999, 50004]), (202604, vec![50000])] {
            let seen = InSample::of(model, seed, &trials).unwrap();
            assert_eq!(seen.in_sample(), Some(false));
            assert_eq!(seen.message(model, trials.len()), None);
        }
        let seen = InSample::of(model, 2023, &[49999, 50000, 50003]).unwrap();
        assert_eq!(seen.in_sample(), Some(true));
        let told = seen.message(model, 3).unwrap();
        assert!(
            told.starts_with("warning: in-sample: of these 3 trial(s), 2 of them in its calibration data (trials 50000–50003 of seed 2023"),
            "{told}"
        );
        let overlaps = json!(seen.overlaps);
        assert_eq!(overlaps[0]["role"], "calibrate");
        assert_eq!(overlaps[0]["range"]["seed"], 2023);
    }
}
