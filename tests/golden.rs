//! Golden trials: a short trial of every shipped simulated scenario, and one with the network,
//! compared exactly (wall time aside) with the JSON committed under `tests/golden/`. Any change
//! to what a trial does shows here; `scripts/bless-golden.sh` writes the files anew, and the
//! commit that does so says why the trials changed.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::{extending, root, stderr, stdout, trepan, trepan_with_camera};

/// Set (to 1) by `scripts/bless-golden.sh`: write the golden files instead of comparing.
const BLESS_ENV: &str = "TREPAN_BLESS_GOLDEN";

/// The seed of every golden trial.
const SEED: &str = "1";

fn golden_dir() -> PathBuf {
    root().join("tests/golden")
}

/// Runs `scenarios/{name}.toml` cut to `minutes` of drilling with `perception`, and compares
/// its JSON with `tests/golden/{name}-{perception}.json` (or writes it, when blessing).
fn golden(name: &str, perception: &str, minutes: f64) {
    let dir = tempfile::tempdir().unwrap();
    let delta = format!("[sim]\nmax_time_min = {minutes:?}\n");
    let scenario = extending(dir.path(), "golden.toml", &format!("{name}.toml"), &delta);
    let args = [
        "trial",
        scenario.to_str().unwrap(),
        "--seed",
        SEED,
        "--perception",
        perception,
        "--json",
    ];
    let out = if perception == "network" {
        match trepan_with_camera(&args) {
            Some(out) => out,
            None => return,
        }
    } else {
        trepan(&args)
    };
    assert!(out.status.success(), "{name}: {}", stderr(&out));
    let mut trial: Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    trial
        .as_object_mut()
        .expect("a trial prints one JSON object")
        .remove("wall_time_s")
        .expect("a trial reports its wall time");
    let file = golden_dir().join(format!("{name}-{perception}.json"));
    if std::env::var(BLESS_ENV).is_ok_and(|v| v == "1") {
        write(&file, &trial);
        return;
    }
    let text = std::fs::read_to_string(&file)
        .unwrap_or_else(|e| panic!("{}: {e}; scripts/bless-golden.sh writes it", file.display()));
    let expected: Value = serde_json::from_str(&text).unwrap();
    if trial != expected {
        let got = file.with_extension("got.json");
        write(&got, &trial);
        panic!(
            "{name} with {perception} perception no longer drills its golden trial: compare {} \
             with {} (scripts/bless-golden.sh re-blesses, and its commit says why)",
            got.display(),
            file.display()
        );
    }
}

fn write(file: &Path, trial: &Value) {
    let text = serde_json::to_string_pretty(trial).unwrap() + "\n";
    std::fs::write(file, text).unwrap();
}

/// A golden trial for a shipped scenario: `name` as the test, the scenario's file name.
macro_rules! golden_trial {
    ($test:ident, $file:literal, $perception:literal, $minutes:expr) => {
        #[test]
        fn $test() {
            golden($file, $perception, $minutes);
        }
    };
}

golden_trial!(paper_egg_oracle, "paper-egg", "oracle", ORACLE_MINUTES);
golden_trial!(
    paper_egg_oracle_file,
    "paper-egg-oracle",
    "oracle",
    ORACLE_MINUTES
);
golden_trial!(
    paper_egg_journal,
    "paper-egg-journal",
    "oracle",
    ORACLE_MINUTES
);
golden_trial!(
    paper_egg_trepan,
    "paper-egg-trepan",
    "oracle",
    ORACLE_MINUTES
);
golden_trial!(hard_egg, "hard-egg", "oracle", ORACLE_MINUTES);
golden_trial!(
    hard_egg_journal,
    "hard-egg-journal",
    "oracle",
    ORACLE_MINUTES
);
golden_trial!(hard_egg_trepan, "hard-egg-trepan", "oracle", ORACLE_MINUTES);
golden_trial!(mouse_skull, "mouse-skull", "oracle", ORACLE_MINUTES);
golden_trial!(
    mouse_skull_journal,
    "mouse-skull-journal",
    "oracle",
    ORACLE_MINUTES
);
golden_trial!(
    mouse_skull_paper,
    "mouse-skull-paper",
    "oracle",
    ORACLE_MINUTES
);
golden_trial!(paper_egg_network, "paper-egg", "network", NETWORK_MINUTES);

/// Simulated minutes of an oracle golden trial: long enough for most trials to end on their
/// own (the holds, floors and finishing limits of the later passes act), short enough that
/// the oracle trials together take well under a minute of CI.
const ORACLE_MINUTES: f64 = 8.0;
/// Simulated minutes of the network's golden trial: past the first contact, so that the
/// network reads a groove.
const NETWORK_MINUTES: f64 = 1.0;
