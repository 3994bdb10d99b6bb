//! Monte Carlo throughput: the paper's 20-trial batch for each method (`scenarios/paper-egg.toml`,
//! `paper-egg-journal.toml`, `paper-egg-trepan.toml`), timed whole, with the oracle and with the
//! network estimator, on every core (`trepan batch`'s default).
//!
//! Not a criterion bench: one network batch takes minutes and criterion wants at least ten
//! samples. `cargo bench --bench batch` runs each batch once and prints its wall time and
//! trials per minute (`TREPAN_BENCH_RUNS=3` repeats them; `TREPAN_BENCH_PERCEPTION=oracle`
//! runs only the oracle rows). In test mode (`cargo test --benches`, which passes no
//! `--bench`) it runs two short oracle trials, to show it works.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// The method a `paper-egg*.toml` scenario drills with, by its name.
fn method_of(scenario: &Path) -> &str {
    scenario
        .file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.strip_prefix("paper-egg-"))
        .filter(|m| *m != "oracle")
        .unwrap_or("paper")
}

fn batch(scenario: &Path, perception: &str, trials: u32, extra: &[&str]) -> f64 {
    let method = method_of(scenario);
    let dir = tempfile::tempdir().expect("a temporary directory");
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_trepan"))
        .arg("batch")
        .arg(scenario)
        .args(["--perception", perception, "--trials", &trials.to_string()])
        .arg("--out")
        .arg(dir.path().join("batch"))
        .args(extra)
        .output()
        .expect("trepan runs");
    let wall = started.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let rate = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("success"))
        .unwrap_or("")
        .trim();
    println!(
        "batch/{method}/{perception}_{trials}_trials: {wall:.1} s wall, {:.1} trials/min ({rate})",
        trials as f64 / wall * 60.0
    );
    wall
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if !std::env::args().any(|a| a == "--bench") {
        // Test mode: the same path, small.
        let dir = tempfile::tempdir().expect("a temporary directory");
        let short = dir.path().join("short.toml");
        let oracle = root.join("scenarios/paper-egg-oracle.toml");
        let text = format!("extends = {oracle:?}\n[sim]\nmax_time_min = 0.2\n");
        std::fs::write(&short, text).expect("a scenario");
        batch(&short, "oracle", 2, &[]);
        return;
    }
    let runs: u32 = std::env::var("TREPAN_BENCH_RUNS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(1);
    let only = std::env::var("TREPAN_BENCH_PERCEPTION").ok();
    for method in ["paper-egg", "paper-egg-journal", "paper-egg-trepan"] {
        let scenario = root.join(format!("scenarios/{method}.toml"));
        for perception in ["oracle", "network"] {
            if only.as_deref().is_some_and(|p| p != perception) {
                continue;
            }
            let walls: Vec<f64> = (0..runs)
                .map(|_| batch(&scenario, perception, 20, &[]))
                .collect();
            let mean = walls.iter().sum::<f64>() / walls.len() as f64;
            println!(
                "batch/{}/{perception}_20_trials: mean {mean:.1} s over {runs} run(s)",
                method_of(&scenario)
            );
        }
    }
}
