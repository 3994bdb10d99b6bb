//! `trepan batch` and `trepan merge`: determinism across runs and job counts, interruption and
//! resume, shards, and trials that fail to run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use trepan_sim::trial::trial_seed;

use crate::{LEVEL_AND_CENTRED, extending, root, stderr, stdout, trepan, trepan_with_camera};

/// The paper scenario with the oracle (or, with `network`, the shipped network at a low
/// perception rate), cut to `max_time_min` of drilling, and `delta` laid over it, written into
/// `dir`.
fn scenario(dir: &Path, name: &str, max_time_min: f64, network: bool, delta: &str) -> PathBuf {
    let (shipped, placement) = if network {
        // The network tests read the groove from the start: upright and centred, it shows
        // all round at once.
        ("paper-egg.toml", LEVEL_AND_CENTRED)
    } else {
        ("paper-egg-oracle.toml", "")
    };
    let text = format!("{delta}\n[sim]\nmax_time_min = {max_time_min:?}\n\n{placement}");
    extending(dir, name, shipped, &text)
}

fn batch(scenario: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "batch",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    trepan(&args)
}

/// The results lines without their wall times.
fn results(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("results.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("wall_time_s");
            v
        })
        .collect()
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn batches_are_identical_across_runs_and_job_counts() {
    let dir = tempfile::tempdir().unwrap();
    // Long enough for whole oracle trials: successes and their drilling times.
    let s = scenario(dir.path(), "s.toml", 60.0, false, "");
    let outs: Vec<PathBuf> = ["a", "b", "c"].iter().map(|n| dir.path().join(n)).collect();
    for (out, jobs) in outs.iter().zip(["1", "2", "2"]) {
        let o = batch(&s, out, &["--trials", "4", "--jobs", jobs]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            stdout(&o).contains("95 % Wilson interval"),
            "{}",
            stdout(&o)
        );
    }
    let first = results(&outs[0]);
    assert_eq!(first.len(), 4);
    for (k, line) in first.iter().enumerate() {
        assert_eq!(line["trial"], k as u64);
        assert_eq!(line["seed"], trial_seed(202604, k as u64));
        for field in [
            "outcome",
            "drilling_time_s",
            "max_membrane_penetration_um",
            "egg",
        ] {
            assert!(
                !line[field].is_null() || line["outcome"] == "failure",
                "{field}"
            );
        }
    }
    assert!(first.iter().any(|l| l["outcome"] == "success"));
    assert_eq!(results(&outs[1]), first, "--jobs 2 differs from --jobs 1");
    assert_eq!(results(&outs[2]), first, "a second run differs");
    let sum = summary(&outs[0]);
    assert_eq!(sum["trials"], 4);
    let rate = sum["success_rate"].as_f64().unwrap();
    assert!(sum["wilson95_low"].as_f64().unwrap() <= rate);
    assert!(rate <= sum["wilson95_high"].as_f64().unwrap());
    assert!(sum["drilling_time_s"]["median"].as_f64().unwrap() > 60.0);
    // The oracle reads no model: nothing is in its data. The summary holds what made it.
    assert_eq!(sum["in_sample"], false);
    assert_eq!(sum["model_data"], Value::Null);
    assert_eq!(sum["scenario_seed"], 202604);
    assert_eq!(sum["trial_numbers"], serde_json::json!([0, 1, 2, 3]));
    assert!(
        sum["scenario_fnv1a64"]
            .as_str()
            .is_some_and(|f| f.len() == 16),
        "{sum}"
    );
    for file in [
        "report.md",
        "drilling_time.png",
        "outcome_tilt.png",
        "outcome_thickness.png",
    ] {
        let bytes = std::fs::read(outs[0].join(file)).unwrap();
        assert!(bytes.len() > 300, "{file}: {} bytes", bytes.len());
    }
    let report = std::fs::read_to_string(outs[0].join("report.md")).unwrap();
    assert!(report.contains("![outcome against tilt](outcome_tilt.png)"));
}

#[test]
fn network_batches_are_identical_across_job_counts() {
    let dir = tempfile::tempdir().unwrap();
    // 24 s with the burr starting on the shell (at the paper's 0.1 mm above it, it first
    // touches after about 40 s).
    let s = scenario(
        dir.path(),
        "n.toml",
        0.4,
        true,
        "[planner]\nstart_height_mm = 0.0\n[trials]\nseed = 2023\n",
    );
    let Some((lines, with_two, told)) = with_one_job_and_two(&s, dir.path(), "2") else {
        return;
    };
    assert_eq!(lines.len(), 2);
    // Trials 0 and 1 of the legacy seed 2023 are among the shipped network's training trials
    // (its data.json): the terminal and the summary say so.
    assert!(
        told.contains("warning: in-sample: of these 2 trial(s), 2 of them in its training data (trials 0–128 of seed 2023"),
        "{told}"
    );
    let sum = summary(&dir.path().join("b"));
    assert_eq!(sum["in_sample"], true, "{sum}");
    assert_eq!(sum["in_sample_overlaps"][0]["role"], "train");
    assert_eq!(sum["in_sample_overlaps"][0]["trials"], 2);
    assert_eq!(
        sum["model_data"]["train"][0]["trials"],
        serde_json::json!([0, 129])
    );
    for line in &lines {
        assert_eq!(line["estimator"], "network");
        // 24 s at 5 Hz; the burr cuts from the start, so once the groove shows (after about
        // 15 s: trial 0 measured 79 frames without an area) the network finds the area and
        // reads the points near the truth (0.0095). A network that finds nothing has 121.
        let frames = line["network"]["frames"].as_u64().unwrap();
        assert!((119..=121).contains(&frames), "{line}");
        let without = line["network"]["frames_without_area"].as_u64().unwrap();
        assert!(without + 20 <= frames, "{line}");
        let error = line["network"]["mean_abs_error"].as_f64().unwrap();
        assert!(error < 0.03, "{line}");
    }
    assert_eq!(with_two, lines);
    assert!(
        summary(&dir.path().join("a"))["network_mean_abs_error"]
            .as_f64()
            .is_some()
    );
}

/// The results lines of `trials` trials of `scenario` run with one job (into `dir/a`) and
/// with two (`dir/b`), and what the second run told the terminal; `None` where no graphics
/// adapter renders and the test may skip.
fn with_one_job_and_two(
    scenario: &Path,
    dir: &Path,
    trials: &str,
) -> Option<(Vec<Value>, Vec<Value>, String)> {
    let (a, b) = (dir.join("a"), dir.join("b"));
    let o = trepan_with_camera(&[
        "batch",
        scenario.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
        "--trials",
        trials,
        "--jobs",
        "1",
    ])?;
    assert!(o.status.success(), "{}", stderr(&o));
    let o = batch(scenario, &b, &["--trials", trials, "--jobs", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    Some((results(&a), results(&b), stderr(&o)))
}

/// Whole trials of the paper network scenario as shipped (trials 0–3 of its seed) give the
/// same lines, wall times aside, with one job and with two, where two jobs on two cores also
/// draw their frames on the trials' own threads (`LP_NUM_THREADS=0`, src/batch/threads.rs).
/// Minutes in a release build: `scripts/long-tests.sh`.
#[test]
#[ignore = "four whole network trials twice: scripts/long-tests.sh"]
fn paper_network_trials_are_identical_across_job_counts() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = root().join("scenarios/paper-egg.toml");
    let Some((lines, with_two, _)) = with_one_job_and_two(&shipped, dir.path(), "4") else {
        return;
    };
    assert_eq!(lines.len(), 4);
    for line in &lines {
        assert_eq!(line["estimator"], "network");
        // Whole trials: past the approach (about 40 s from 0.1 mm above the shell) into the
        // groove, so the frames the network read are most of a trial's.
        let frames = line["network"]["frames"].as_u64().unwrap();
        assert!(frames > 300, "{line}");
    }
    assert_eq!(with_two, lines);
}

/// Starts a batch of `trials` trials with one job and waits until `lines` are written.
// The child is returned for the caller to signal and wait on.
#[allow(clippy::zombie_processes)]
fn start_and_wait(s: &Path, out: &Path, trials: &str, lines: usize) -> std::process::Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_trepan"))
        .args(["batch", s.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["--trials", trials, "--jobs", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let results = out.join("results.jsonl");
    loop {
        let written = std::fs::read_to_string(&results)
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if written >= lines {
            return child;
        }
        if started.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("no results after 300 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_batch_resumes_with_every_trial_once() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "s.toml", 60.0, false, "");
    let out = dir.path().join("killed");
    let mut child = start_and_wait(&s, &out, "5", 1);
    child.kill().unwrap(); // SIGKILL: no handler runs
    child.wait().unwrap();
    let written = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert!(
        written.lines().count() < 5,
        "the batch finished before it was killed"
    );
    // Going on without --resume would mix two batches: refused.
    let o = batch(&s, &out, &["--trials", "5"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
    let o = batch(&s, &out, &["--trials", "5", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("already done"), "{}", stderr(&o));
    let lines = results(&out);
    let trials: Vec<u64> = lines.iter().map(|l| l["trial"].as_u64().unwrap()).collect();
    assert_eq!(trials, vec![0, 1, 2, 3, 4], "each trial once, in order");
    let seeds: Vec<u64> = lines.iter().map(|l| l["seed"].as_u64().unwrap()).collect();
    let expected: Vec<u64> = (0..5).map(|k| trial_seed(202604, k)).collect();
    assert_eq!(seeds, expected);
    assert_eq!(summary(&out)["trials"], 5);
}

#[test]
fn ctrl_c_stops_starting_trials_and_leaves_whole_lines() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "s.toml", 60.0, false, "");
    let out = dir.path().join("interrupted");
    let child = start_and_wait(&s, &out, "8", 1);
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("interrupted"), "{}", stderr(&o));
    let lines = results(&out);
    assert!(
        !lines.is_empty() && lines.len() < 8,
        "{} lines",
        lines.len()
    );
    let trials: Vec<u64> = lines.iter().map(|l| l["trial"].as_u64().unwrap()).collect();
    let mut sorted = trials.clone();
    sorted.sort();
    assert_eq!(
        trials, sorted,
        "the results are sorted when the batch stops"
    );
    assert!(
        !out.join("summary.json").exists(),
        "no summary of an unfinished batch"
    );
}

#[test]
fn shards_merge_into_the_whole_batch() {
    let dir = tempfile::tempdir().unwrap();
    // Short trials (timeouts): this is about bookkeeping.
    let s = scenario(dir.path(), "s.toml", 0.3, false, "");
    let whole = dir.path().join("whole");
    let o = batch(&s, &whole, &["--trials", "5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let shards: Vec<PathBuf> = (0..2)
        .map(|i| {
            let out = dir.path().join(format!("shard{i}"));
            let o = batch(&s, &out, &["--trials", "5", "--shard", &format!("{i}/2")]);
            assert!(o.status.success(), "{}", stderr(&o));
            out
        })
        .collect();
    assert_eq!(results(&shards[0]).len(), 3); // trials 0, 2, 4
    let merged = dir.path().join("merged");
    let mut args = vec!["merge"];
    args.extend(shards.iter().map(|p| p.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let o = trepan(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(results(&merged), results(&whole));
    assert_eq!(summary(&merged)["causes"], summary(&whole)["causes"]);
    // One shard alone merges with a warning about the missing trials.
    let partial = dir.path().join("partial");
    let o = trepan(&[
        "merge",
        shards[1].to_str().unwrap(),
        "--out",
        partial.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("3 of 5 trial(s) missing"),
        "{}",
        stderr(&o)
    );
    // Another scenario's results do not merge.
    let other = scenario(dir.path(), "other.toml", 0.4, false, "");
    let o = batch(&other, &dir.path().join("other"), &["--trials", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trepan(&[
        "merge",
        shards[0].to_str().unwrap(),
        dir.path().join("other").to_str().unwrap(),
        "--out",
        dir.path().join("bad").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("another batch"), "{}", stderr(&o));
    // Nor does a resume of another scenario into a batch directory.
    let o = batch(&other, &whole, &["--trials", "5", "--resume"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("holds another batch"), "{}", stderr(&o));
}

#[test]
fn trials_that_cannot_run_are_recorded_as_errors_and_the_batch_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("broken-model");
    std::fs::create_dir(&model).unwrap();
    let shipped = root().join("assets/models/completion-net-frame");
    std::fs::copy(shipped.join("model.json"), model.join("model.json")).unwrap();
    std::fs::write(model.join("model.bpk"), b"not weights").unwrap();
    let s = scenario(dir.path(), "n.toml", 0.2, true, "");
    let out = dir.path().join("out");
    let o = batch(
        &s,
        &out,
        &["--trials", "2", "--model", model.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = results(&out);
    assert_eq!(lines.len(), 2);
    for line in &lines {
        assert_eq!(line["cause"], "error");
        assert!(
            line["detail"].as_str().unwrap().contains("model.bpk"),
            "{line}"
        );
    }
    assert_eq!(summary(&out)["causes"]["error"], 2);
    // A missing model directory is named before any trial runs.
    let o = batch(&s, &dir.path().join("none"), &["--model", "/no/such/model"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("/no/such/model"), "{}", stderr(&o));
    // So is a bad shard.
    let o = batch(&s, &dir.path().join("none"), &["--shard", "2/2"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("2/2"), "{}", stderr(&o));
}

/// A copy of the batch that trepan wrote before results lines were typed (the fixture's
/// README), with its scenario, in `dir`.
/// `--seed` draws the batch from another scenario seed, and the summary says so and how it was
/// made; a resume under another seed is refused.
#[test]
fn a_batch_on_another_seed_records_it_and_its_command() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "s.toml", 0.05, false, "");
    let out = dir.path().join("b");
    let o = batch(
        &s,
        &out,
        &["--trials", "2", "--jobs", "1", "--seed", "202603"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = results(&out);
    for (k, line) in lines.iter().enumerate() {
        assert_eq!(line["seed"], trial_seed(202603, k as u64));
    }
    let sum = summary(&out);
    assert_eq!(sum["scenario_seed"], 202603);
    let command: Vec<&str> = sum["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    assert_eq!(command[..2], ["trepan", "batch"], "{command:?}");
    assert!(command.ends_with(&["--seed", "202603"]), "{command:?}");
    // The scenario lies outside any git checkout: no commit to name, clean or not.
    assert_eq!(sum["git_commit"], Value::Null);
    assert_eq!(sum["git_dirty"], Value::Null);
    // The test seed is said to be one on the terminal, from the checkout's seeds' roles.
    let test = dir.path().join("t");
    let o = batch(&s, &test, &["--trials", "1", "--seed", "202605"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("note: seed 202605 is the test seed"),
        "{}",
        stderr(&o)
    );
    let again = batch(&s, &out, &["--trials", "2", "--resume"]);
    assert!(
        !again.status.success(),
        "a resume under the scenario's own seed went on: {}",
        stdout(&again)
    );
}

fn batch_before_typed_lines(dir: &Path) -> (PathBuf, PathBuf) {
    let fixture = root().join("tests/fixtures/batch-before-typed-lines");
    let out = dir.join("old");
    std::fs::create_dir_all(&out).unwrap();
    for file in ["batch.json", "results.jsonl"] {
        std::fs::copy(fixture.join(file), out.join(file)).unwrap();
    }
    let scenario = dir.join("scenario.toml");
    std::fs::copy(fixture.join("scenario.toml"), &scenario).unwrap();
    (scenario, out)
}

#[test]
fn a_batch_of_an_older_simulator_is_not_resumed_after_its_scenario_changed() {
    // The fixture's trials were drilled before the clamp, the wearing membrane and the
    // compliant cut: with its scenario's comments edited, its trial 0 no longer reproduces,
    // so resuming it would mix two simulators' results. Refused, and nothing written.
    let dir = tempfile::tempdir().unwrap();
    let (s, old) = batch_before_typed_lines(dir.path());
    let text = std::fs::read_to_string(&s).unwrap();
    std::fs::write(&s, format!("# Edited.\n{text}")).unwrap();
    let before = std::fs::read(old.join("results.jsonl")).unwrap();
    let o = batch(&s, &old, &["--trials", "4", "--resume"]);
    assert!(!o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("holds another batch"), "{}", stderr(&o));
    assert_eq!(std::fs::read(old.join("results.jsonl")).unwrap(), before);
}

#[test]
fn a_batch_written_before_typed_lines_is_read_and_merged_but_not_added_to() {
    let dir = tempfile::tempdir().unwrap();
    let (s, old) = batch_before_typed_lines(dir.path());
    let before = results(&old);
    assert_eq!(before.len(), 3);
    // Its lines parse: re-read as it is, it is summarised, nothing run.
    let o = batch(&s, &old, &["--trials", "3", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("0 trial(s) to run (3 already done)"),
        "{}",
        stderr(&o)
    );
    assert_eq!(summary(&old)["trials"], 3);
    // Its trials were drilled by an older simulator, which this one does not reproduce: a
    // fourth trial would put two simulators' results in one batch. Refused, nothing written.
    let written = std::fs::read(old.join("results.jsonl")).unwrap();
    let o = batch(&s, &old, &["--trials", "4", "--resume"]);
    assert!(!o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o)
            .contains("holds trials this trepan does not reproduce (trial 0 ends otherwise now"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(old.join("results.jsonl")).unwrap(), written);
    // The fixture merges.
    let merged = dir.path().join("merged");
    let fixture = root().join("tests/fixtures/batch-before-typed-lines");
    let o = trepan(&[
        "merge",
        fixture.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(results(&merged), before);
}

#[test]
fn a_batch_whose_trials_no_longer_reproduce_is_not_resumed() {
    // Same scenario, seed and estimator; its first line as another simulator would have
    // drilled it (more shell removed). Going on would mix the two: refused, nothing written.
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "s.toml", 0.5, false, "");
    let out = dir.path().join("b");
    let o = batch(&s, &out, &["--trials", "2", "--jobs", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // As it is, it goes on: trial 0 runs again and reproduces.
    let o = batch(&s, &out, &["--trials", "3", "--resume", "--jobs", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("trial 0 reproduces bit for bit"),
        "{}",
        stderr(&o)
    );
    let path = out.join("results.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let removed = lines[0]["removed_volume_mm3"].as_f64().unwrap();
    lines[0]["removed_volume_mm3"] = (removed * 1.01).into();
    let edited: String = lines.iter().map(|l| format!("{l}\n")).collect();
    std::fs::write(&path, &edited).unwrap();
    let o = batch(&s, &out, &["--trials", "4", "--resume", "--jobs", "1"]);
    assert!(!o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("does not reproduce (trial 0 ends otherwise now"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), edited);
    // Re-reading it as it is adds nothing and runs nothing.
    let o = batch(&s, &out, &["--trials", "3", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("again"), "{}", stderr(&o));
}

/// A batch of 3 trials of the fixture's scenario written by this trepan, its identity stripped
/// of the settings fingerprint as trepan wrote it before the fingerprint existed: an old batch
/// whose trials this simulator reproduces (the fixture's own trials were drilled by an older
/// simulator and no longer do).
fn batch_without_fingerprint(dir: &Path) -> (PathBuf, PathBuf) {
    let fixture = root().join("tests/fixtures/batch-before-typed-lines");
    let out = dir.join("old");
    let scenario = dir.join("scenario.toml");
    std::fs::create_dir_all(dir).unwrap();
    std::fs::copy(fixture.join("scenario.toml"), &scenario).unwrap();
    let o = batch(&scenario, &out, &["--trials", "3", "--jobs", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let path = out.join("batch.json");
    let mut identity: Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let removed = identity
        .as_object_mut()
        .unwrap()
        .remove("scenario_settings_fnv1a64");
    assert!(removed.is_some(), "{identity}");
    std::fs::write(&path, serde_json::to_string_pretty(&identity).unwrap()).unwrap();
    (scenario, out)
}

#[test]
fn an_old_batch_resumes_after_a_comment_changes_but_not_after_a_setting_does() {
    let dir = tempfile::tempdir().unwrap();
    let (s, old) = batch_without_fingerprint(dir.path());
    let text = std::fs::read_to_string(&s).unwrap();
    // Another comment: the bytes differ, the settings do not; trial 0 runs again and
    // reproduces, so the batch goes on.
    std::fs::write(&s, format!("# Edited.\n{text}")).unwrap();
    let o = batch(&s, &old, &["--trials", "4", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("reproduces bit for bit"),
        "{}",
        stderr(&o)
    );
    assert_eq!(results(&old).len(), 4);
    let identity: Value =
        serde_json::from_str(&std::fs::read_to_string(old.join("batch.json")).unwrap()).unwrap();
    assert!(
        identity["scenario_settings_fnv1a64"].is_string(),
        "{identity}"
    );
    // A changed setting (a faster traverse) does not reproduce the old trial: refused.
    let (s, old) = batch_without_fingerprint(&dir.path().join("second"));
    let faster = text.replace(
        "tangential_speed_mm_per_s = 2.0",
        "tangential_speed_mm_per_s = 2.5",
    );
    assert_ne!(faster, text, "the fixture names the traverse speed");
    std::fs::write(&s, faster).unwrap();
    let o = batch(&s, &old, &["--trials", "4", "--resume"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("holds another batch"), "{}", stderr(&o));
    assert_eq!(results(&old).len(), 3, "nothing was written");
}
