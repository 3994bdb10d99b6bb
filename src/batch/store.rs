//! A batch directory's files:
//! - `batch.json`: what the batch is (scenario and model fingerprints, perception, shard); a
//!   resume or a merge refuses results of another batch.
//! - `results.jsonl`: one [`BatchLine`] per finished trial, appended and flushed as each ends
//!   (so a crash or Ctrl-C loses only running trials), sorted by trial index when the batch
//!   ends. Lines are read once, into values; nothing looks into their text.
//! - `summary.json`, `report.md` and its PNG plots: written when the batch ends.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use trepan_core::batch::{BatchLine, Shard};

use crate::files::write_atomically;

/// The identity file.
pub const IDENTITY: &str = "batch.json";
/// The results file.
pub const RESULTS: &str = "results.jsonl";
/// The summary file.
pub const SUMMARY: &str = "summary.json";

/// What a batch is: results with the same identity may be resumed and merged together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    /// The scenario file, as given.
    pub scenario: String,
    /// FNV-1a of the bytes of the scenario file and of the files it extends.
    pub scenario_fnv1a64: String,
    /// FNV-1a of the scenario's settings, the files it extends merged in, without comments or
    /// layout ([`ScenarioFiles::settings_text`](trepan_core::scenario::ScenarioFiles::settings_text)); absent in
    /// identities written before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario_settings_fnv1a64: Option<String>,
    /// The scenario's batch seed.
    pub scenario_seed: u64,
    /// `oracle` or `network`.
    pub perception: String,
    /// The network's directory and FNV-1a of its weights (network batches only).
    pub model: Option<String>,
    pub model_fnv1a64: Option<String>,
    /// Trials of the whole batch (all shards).
    pub trials: u64,
    /// Which part of it this directory holds.
    pub shard: Shard,
}

impl Identity {
    /// Whether results of `other` belong to the same experiment (trial counts and shards may
    /// differ).
    pub fn same_experiment(&self, other: &Identity) -> bool {
        let same_scenario = match (
            &self.scenario_settings_fnv1a64,
            &other.scenario_settings_fnv1a64,
        ) {
            (Some(a), Some(b)) => a == b,
            // One identity predates the settings' fingerprint: only the bytes can tell.
            _ => self.scenario_fnv1a64 == other.scenario_fnv1a64,
        };
        same_scenario && self.same_apart_from_the_scenario(other)
    }

    /// Whether `other` has this identity's seed, estimator and network.
    pub fn same_apart_from_the_scenario(&self, other: &Identity) -> bool {
        self.scenario_seed == other.scenario_seed
            && self.perception == other.perception
            && self.model_fnv1a64 == other.model_fnv1a64
    }

    /// Whether this identity, written before the settings' fingerprint was kept, may be of the
    /// experiment `now` describes with a scenario file whose bytes have changed since (its
    /// comments, say): everything else agrees. A finished trial that reproduces bit for bit
    /// then decides (see `trepan batch --resume`).
    pub fn predates_settings_of(&self, now: &Identity) -> bool {
        self.scenario_settings_fnv1a64.is_none()
            && self.shard == now.shard
            && self.same_apart_from_the_scenario(now)
    }

    /// How the report and the printed table name the batch.
    pub fn title(&self) -> String {
        format!("{} ({} perception)", self.scenario, self.perception)
    }

    /// Reads `dir/batch.json`.
    pub fn read(dir: &Path) -> anyhow::Result<Identity> {
        let path = dir.join(IDENTITY);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a batch identity", path.display()))
    }
}

/// 64-bit FNV-1a of `bytes` in hex ([`trepan_core::fingerprint::fnv1a64`]).
pub fn fnv1a64(bytes: &[u8]) -> String {
    format!("{:016x}", trepan_core::fingerprint::fnv1a64(bytes))
}

/// Writes `value` as pretty JSON, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    write_atomically(path, |tmp| Ok(std::fs::write(tmp, text)?))
}

/// One line's text, without the newline. The keys come out sorted (through a JSON value), as
/// every version of the batch has written them.
pub fn line_text(line: &BatchLine) -> anyhow::Result<String> {
    Ok(serde_json::to_value(line)?.to_string())
}

/// Reads a results file. A last line cut short (the process was killed while writing it) is
/// dropped and reported in the second value; any other unreadable line is an error naming the
/// file and line. A missing file holds no lines.
pub fn read_results(path: &Path) -> anyhow::Result<(Vec<BatchLine>, bool)> {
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
        match serde_json::from_str::<BatchLine>(line) {
            Ok(parsed) => out.push(parsed),
            Err(_) if last && !complete => cut = true,
            Err(e) => bail!("{}:{}: not a results line: {e}", path.display(), n + 1),
        }
    }
    Ok((out, cut))
}

/// Sorts by trial index and keeps each trial once; two different results for one trial
/// (wall time aside) are an error.
pub fn dedupe(mut lines: Vec<BatchLine>, source: &str) -> anyhow::Result<Vec<BatchLine>> {
    lines.sort_by_key(|l| l.trial);
    let mut out: Vec<BatchLine> = Vec::with_capacity(lines.len());
    for line in lines {
        if let Some(last) = out.last().filter(|l| l.trial == line.trial) {
            ensure!(
                last.without_wall_time() == line.without_wall_time(),
                "{source}: trial {} has two different results",
                line.trial
            );
            continue;
        }
        out.push(line);
    }
    Ok(out)
}

/// Writes a whole results file, atomically.
pub fn write_results(path: &Path, lines: &[BatchLine]) -> anyhow::Result<()> {
    let mut text = String::new();
    for line in lines {
        text.push_str(&line_text(line)?);
        text.push('\n');
    }
    write_atomically(path, |tmp| Ok(std::fs::write(tmp, text)?))
}

/// A results file open for appending, one whole line per write.
pub struct Appender {
    path: PathBuf,
    file: File,
}

impl Appender {
    /// Opens (or creates) `path` for appending.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        Ok(Self {
            path: path.to_owned(),
            file,
        })
    }

    /// Appends one line and flushes it: an interruption leaves whole lines, or a cut last
    /// one, which a resume drops.
    pub fn append(&mut self, line: &BatchLine) -> anyhow::Result<()> {
        let text = line_text(line)? + "\n";
        self.file
            .write_all(text.as_bytes())
            .and_then(|()| self.file.flush())
            .with_context(|| format!("cannot append to {}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trepan_core::batch::{NotRun, TrialResult};

    fn not_run(trial: u64, detail: &str, wall: f64) -> BatchLine {
        BatchLine {
            trial,
            result: TrialResult::NotRun(NotRun {
                seed: 1,
                estimator: "oracle".into(),
                detail: detail.into(),
                wall_time_s: wall,
            }),
            network: None,
        }
    }

    #[test]
    fn a_cut_last_line_is_dropped_and_a_broken_middle_line_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RESULTS);
        let good = line_text(&not_run(0, "x", 1.0)).unwrap();
        std::fs::write(&path, format!("{good}\n{{\"trial\":1,\"se")).unwrap();
        let (read, cut) = read_results(&path).unwrap();
        assert!(cut);
        assert_eq!(read, [not_run(0, "x", 1.0)]);
        std::fs::write(&path, format!("{good}\nnot json\n{good}\n")).unwrap();
        let e = read_results(&path).unwrap_err().to_string();
        assert!(e.contains("results.jsonl:2"), "{e}");
    }

    #[test]
    fn appended_lines_read_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RESULTS);
        let mut file = Appender::open(&path).unwrap();
        file.append(&not_run(1, "b", 2.0)).unwrap();
        file.append(&not_run(0, "a", 1.0)).unwrap();
        let (read, cut) = read_results(&path).unwrap();
        assert!(!cut);
        assert_eq!(read, [not_run(1, "b", 2.0), not_run(0, "a", 1.0)]);
        // Keys sorted, as every version has written them.
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with(r#"{"cause":"error","detail":"b","estimator":"oracle","outcome":"failure","seed":1,"trial":1,"wall_time_s":2.0}"#),
            "{text}"
        );
    }

    #[test]
    fn duplicates_must_agree_apart_from_wall_time() {
        let kept = dedupe(vec![not_run(3, "a", 1.0), not_run(3, "a", 2.0)], "x").unwrap();
        assert_eq!(kept.len(), 1);
        let e = dedupe(vec![not_run(3, "a", 1.0), not_run(3, "b", 1.0)], "x").unwrap_err();
        assert!(e.to_string().contains("trial 3"), "{e}");
        let sorted = dedupe(vec![not_run(2, "a", 1.0), not_run(0, "a", 1.0)], "x").unwrap();
        assert_eq!(sorted.iter().map(|l| l.trial).collect::<Vec<_>>(), [0, 2]);
    }

    #[test]
    fn fnv1a_matches_the_reference_values() {
        assert_eq!(fnv1a64(b""), "cbf29ce484222325");
        assert_eq!(fnv1a64(b"a"), "af63dc4c8601ec8c");
    }
}
