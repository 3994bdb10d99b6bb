//! `trepan table`: the tables README and docs show are the ones their committed result files
//! make, and a table that differs from its files is named.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{Value, json};
use trepan_core::batch::wilson_interval;

use crate::{root, stderr, stdout};

fn trepan_in(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_trepan"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("trepan runs")
}

/// Every markdown file of README and docs/.
fn markdown_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "md") {
                out.push(path);
            }
        }
    }
    let mut files = vec![PathBuf::from("README.md")];
    let mut docs = Vec::new();
    walk(&root().join("docs"), &mut docs);
    files.extend(
        docs.into_iter()
            .map(|p| p.strip_prefix(root()).unwrap().to_owned()),
    );
    files
}

#[test]
fn the_tables_of_readme_and_docs_are_made_from_the_committed_results() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    assert!(
        readme.contains("<!-- trepan table "),
        "README shows no table made by `trepan table`"
    );
    let files = markdown_files();
    let mut args = vec!["table", "--check"];
    args.extend(files.iter().map(|f| f.to_str().unwrap()));
    let out = trepan_in(&root(), &args);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// A results line: the golden paper trial as trial `k` of a batch, on egg `k`, drilled or not.
fn line(k: u64, success: bool, egg_length_mm: f64) -> Value {
    let text = std::fs::read_to_string(root().join("tests/golden/paper-egg-oracle.json")).unwrap();
    let mut l: Value = serde_json::from_str(&text).unwrap();
    l["trial"] = k.into();
    l["seed"] = (1000 + k).into();
    l["wall_time_s"] = 1.0.into();
    l["egg"]["length_mm"] = egg_length_mm.into();
    if !success {
        l["outcome"] = "failure".into();
        l["cause"] = "patch_not_removable".into();
    }
    l
}

/// A result directory of `outcomes`, trial k on egg k (of length 50 + k mm).
fn result(dir: &Path, outcomes: &[bool]) {
    std::fs::create_dir_all(dir).unwrap();
    let lines: Vec<String> = outcomes
        .iter()
        .enumerate()
        .map(|(k, &s)| line(k as u64, s, 50.0 + k as f64).to_string() + "\n")
        .collect();
    std::fs::write(dir.join("results.jsonl"), lines.concat()).unwrap();
    let plan = json!({"trials": outcomes.len(), "shard": {"index": 0, "count": 1}});
    std::fs::write(dir.join("batch.json"), plan.to_string()).unwrap();
    let (n, s) = (
        outcomes.len() as u64,
        outcomes.iter().filter(|&&s| s).count() as u64,
    );
    let (low, high) = wilson_interval(s, n, 1.959_963_984_540_054);
    let summary = json!({
        "trials": n, "successes": s, "wilson95_low": low, "wilson95_high": high,
        "causes": if s < n { json!({"patch_not_removable": n - s}) } else { json!({}) },
        "drilling_time_s": {"mean": 180.0, "median": 180.0, "p90": 180.0},
        "perception": "oracle", "scenario_seed": 7, "in_sample": false,
    });
    std::fs::write(dir.join("summary.json"), summary.to_string()).unwrap();
}

const TABLES: &str = r#"
[[table]]
name = "methods"
compare_with = ["paper"]

[[table.row]]
specimens = "paper eggs"
method = "trepan"
result = "trepan"

[[table.row]]
specimens = "paper eggs"
method = "paper"
result = "paper"
"#;

/// A directory with [`TABLES`] and its two rows: trepan's outcomes and the paper method's.
fn two_rows(trepan: &[bool], paper: &[bool]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tables.toml"), TABLES).unwrap();
    result(&dir.path().join("trepan"), trepan);
    result(&dir.path().join("paper"), paper);
    dir
}

#[test]
fn a_table_that_differs_from_its_results_is_named_and_written_anew() {
    // Trepan drills all ten; the paper method the first three: seven discordant pairs, one way.
    let paper: Vec<bool> = (0..10).map(|k| k < 3).collect();
    let dir = two_rows(&[true; 10], &paper);
    let d = dir.path();
    let page = "# Results\n\nA table: `<!-- trepan table NAME -->` in running text is none.\n\n<!-- trepan table methods -->\n| an old table |\n<!-- end table -->\n\nAfter.\n";
    std::fs::write(d.join("page.md"), page).unwrap();

    let check = trepan_in(
        d,
        &["table", "--tables", "tables.toml", "--check", "page.md"],
    );
    assert_eq!(check.status.code(), Some(1), "{}", stderr(&check));
    assert!(
        stderr(&check).contains("page.md: table methods"),
        "{}",
        stderr(&check)
    );
    assert_eq!(std::fs::read_to_string(d.join("page.md")).unwrap(), page);

    let update = trepan_in(
        d,
        &["table", "--tables", "tables.toml", "--update", "page.md"],
    );
    assert!(update.status.success(), "{}", stderr(&update));
    let written = std::fs::read_to_string(d.join("page.md")).unwrap();
    assert!(written.starts_with("# Results\n\nA table: `<!-- trepan table NAME -->` in running text is none.\n\n<!-- trepan table methods -->\n| specimens |"));
    assert!(
        written.ends_with("<!-- end table -->\n\nAfter.\n"),
        "{written}"
    );
    // 7 against 0 discordant pairs: p = 2 · 2⁻⁷.
    assert!(
        written.contains("| paper eggs | trepan | oracle | 10 / 10 | 72.2–100.0 % | — | 3.0 min | 7 / 0, p = 0.016 | [summary](trepan/summary.json) |"),
        "{written}"
    );
    assert!(
        written.contains("| paper eggs | paper | oracle | 3 / 10 | "),
        "{written}"
    );
    assert!(written.contains("| shell left 7 |"), "{written}");
    let check = trepan_in(
        d,
        &["table", "--tables", "tables.toml", "--check", "page.md"],
    );
    assert!(check.status.success(), "{}", stderr(&check));
    // The same table printed.
    let printed = trepan_in(d, &["table", "methods", "--tables", "tables.toml"]);
    assert!(written.contains(&stdout(&printed)), "{}", stdout(&printed));
}

#[test]
fn rows_on_different_specimens_are_not_compared_paired() {
    let dir = two_rows(&[true; 4], &[true; 4]);
    let d = dir.path();
    // Trial 2 of the paper row is another egg.
    let path = d.join("paper/results.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            if v["trial"] == 2 {
                v["egg"]["length_mm"] = 60.5.into();
            }
            v.to_string() + "\n"
        })
        .collect();
    std::fs::write(&path, lines.concat()).unwrap();
    let out = trepan_in(d, &["table", "methods", "--tables", "tables.toml"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("trial 2 of") && stderr(&out).contains("different specimens"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn a_batch_that_ran_fewer_trials_than_planned_is_not_a_row() {
    let dir = two_rows(&[true; 4], &[true; 4]);
    let d = dir.path();
    let plan = json!({"trials": 6, "shard": {"index": 0, "count": 1}});
    std::fs::write(d.join("paper/batch.json"), plan.to_string()).unwrap();
    let out = trepan_in(d, &["table", "methods", "--tables", "tables.toml"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("paper: 4 of the 6 planned trials ran"),
        "{}",
        stderr(&out)
    );
}
