//! `scripts/slurm-batch.sh` on a real Slurm cluster (scripts/slurm-up.sh brings up one node):
//! a job array of two shards, one task requeued mid-run, merged, and compared with a local
//! batch of the same trials.
//!
//! Where no cluster answers the test skips, unless `TREPAN_REQUIRE_SLURM=1` (scripts/test.sh
//! sets it after bringing the cluster up), where that fails it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::{root, stderr, trepan};

/// Set to 1 where the cluster must be there (CI).
const REQUIRE_SLURM_ENV: &str = "TREPAN_REQUIRE_SLURM";

/// Whether a Slurm cluster answers here with a node that can run jobs.
fn cluster_up() -> Result<(), String> {
    let out = Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .map_err(|e| format!("no sinfo ({e}): Slurm is not installed"))?;
    let states = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        return Err(format!("sinfo failed: {}", stderr(&out)));
    }
    if states
        .lines()
        .any(|s| matches!(s.trim(), "idle" | "mixed" | "allocated"))
    {
        Ok(())
    } else {
        Err(format!("no node up (sinfo: {states:?})"))
    }
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().expect("the command runs");
    assert!(out.status.success(), "{cmd:?}: {}", stderr(&out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Whole result lines (a line being written has no newline yet).
fn lines(path: &Path) -> Vec<Value> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    let whole = text.rfind('\n').map_or("", |end| &text[..end]);
    whole
        .lines()
        .map(|l| serde_json::from_str(l).expect("a result line is JSON"))
        .collect()
}

/// Lines without their wall times, by trial.
fn comparable(mut lines: Vec<Value>) -> Vec<Value> {
    for v in &mut lines {
        v.as_object_mut().unwrap().remove("wall_time_s");
    }
    lines.sort_by_key(|v| v["trial"].as_u64());
    lines
}

/// The task logs, for a failure's message.
fn logs(dir: &Path) -> String {
    let mut text = String::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let p = entry.path();
        if p.extension().is_some_and(|e| e == "out") {
            text += &format!(
                "--- {}\n{}\n",
                p.display(),
                std::fs::read_to_string(&p).unwrap_or_default()
            );
        }
    }
    text
}

#[test]
fn a_job_array_with_a_requeued_task_merges_to_the_local_batch() {
    if let Err(why) = cluster_up() {
        assert!(
            std::env::var(REQUIRE_SLURM_ENV).as_deref() != Ok("1"),
            "a Slurm cluster is required ({REQUIRE_SLURM_ENV}=1) and {why}"
        );
        println!("skipped: {why}");
        return;
    }
    const TRIALS: usize = 6;
    let dir = tempfile::tempdir().unwrap();
    let scenario: PathBuf = root().join("scenarios/paper-egg-oracle.toml");
    let script = root().join("scripts/slurm-batch.sh");
    let submitted = run(Command::new("sbatch")
        .arg("--parsable")
        .arg("--array=0-1")
        .arg(format!("--chdir={}", dir.path().display()))
        .arg(format!(
            "--export=ALL,TREPAN={}",
            env!("CARGO_BIN_EXE_trepan")
        ))
        .arg(&script)
        .arg(&scenario)
        .arg(TRIALS.to_string())
        .arg("out"));
    let job = submitted.trim().split(';').next().unwrap().to_owned();
    assert!(!job.is_empty(), "sbatch printed no job id");
    let cancel = || {
        let _ = Command::new("scancel").arg(&job).status();
    };

    // Requeue task 0 once it has written a trial and before it has written all of its three:
    // it is then killed mid-trial, and must go on without losing or repeating one.
    let shard0 = dir.path().join("out/shard-0/results.jsonl");
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let written = lines(&shard0).len();
        if written >= 1 {
            assert!(
                written < TRIALS / 2,
                "task 0 finished before it could be requeued: {}",
                logs(dir.path())
            );
            break;
        }
        if Instant::now() > deadline {
            cancel();
            panic!("task 0 wrote no trial in 10 min: {}", logs(dir.path()));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    run(Command::new("scontrol")
        .arg("requeue")
        .arg(format!("{job}_0")));
    // Slurm holds a requeued job for two minutes before it may start again; a test need not.
    run(Command::new("scontrol")
        .arg("update")
        .arg(format!("JobId={job}_0"))
        .arg("StartTime=now"));

    // Until no task of the array is pending or running.
    loop {
        let queued = run(Command::new("squeue").args(["-h", "-j", &job]));
        if queued.trim().is_empty() {
            break;
        }
        if Instant::now() > deadline {
            cancel();
            panic!(
                "the array did not finish in 10 min: {queued}\n{}",
                logs(dir.path())
            );
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let record = run(Command::new("scontrol").args(["show", "job", &format!("{job}_0")]));
    assert!(
        !record.contains("Restarts=0"),
        "task 0 was not requeued: {record}"
    );

    let shard0_lines = lines(&shard0);
    let mut trials: Vec<u64> = shard0_lines
        .iter()
        .map(|v| v["trial"].as_u64().unwrap())
        .collect();
    trials.sort_unstable();
    assert_eq!(
        trials,
        vec![0, 2, 4],
        "task 0's trials, each once: {}",
        logs(dir.path())
    );

    let merged = dir.path().join("all");
    let o = trepan(&[
        "merge",
        dir.path().join("out/shard-0").to_str().unwrap(),
        dir.path().join("out/shard-1").to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let local = dir.path().join("local");
    let o = trepan(&[
        "batch",
        scenario.to_str().unwrap(),
        "--trials",
        &TRIALS.to_string(),
        "--out",
        local.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let merged_lines = comparable(lines(&merged.join("results.jsonl")));
    assert_eq!(merged_lines.len(), TRIALS);
    assert_eq!(
        merged_lines,
        comparable(lines(&local.join("results.jsonl")))
    );
}
