//! `trepan table`: the markdown tables that README and docs show, made from committed result
//! directories (each a `trepan batch --out` directory under `results/`) as `results/tables.toml`
//! lists them. A markdown file holds a table between `<!-- trepan table NAME -->` and
//! `<!-- end table -->`; `--check` fails where such a block differs from what the files make,
//! `--update` writes them anew.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail, ensure};
use serde::Deserialize;
use trepan::seeds::{SEEDS_FILE, SeedRoles};
use trepan_core::batch::BatchLine;
use trepan_core::outcome::Outcome;
use trepan_core::paired::Paired;

use crate::batch::read_results;
use crate::cli::TableArgs;
use crate::files::write_atomically;

/// Where a block of a markdown file starts: this, the table's name, ` -->`.
const BEGIN: &str = "<!-- trepan table ";
/// Where it ends.
const END: &str = "<!-- end table -->";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TablesFile {
    table: Vec<TableSpec>,
}

/// One table: its rows, and the methods each row is compared with, paired.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TableSpec {
    name: String,
    /// Methods each row is compared with: the row of that method on the same specimens with the
    /// same perception.
    #[serde(default)]
    compare_with: Vec<String>,
    row: Vec<RowSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RowSpec {
    /// What was drilled, in words ("paper eggs").
    specimens: String,
    /// The method, in words ("paper", "trepan").
    method: String,
    /// The result directory, relative to the tables file.
    result: PathBuf,
}

/// A result directory, read.
struct Row<'a> {
    spec: &'a RowSpec,
    dir: PathBuf,
    summary: serde_json::Value,
    /// Trial number → the line.
    lines: BTreeMap<u64, BatchLine>,
}

impl Row<'_> {
    fn perception(&self) -> &str {
        // read_row checked it is there.
        self.summary["perception"].as_str().unwrap_or_default()
    }

    fn seed(&self) -> Option<u64> {
        self.summary["scenario_seed"].as_u64()
    }
}

/// Runs the command.
pub fn run(args: &TableArgs) -> anyhow::Result<ExitCode> {
    let tables = Tables::load(&args.tables)?;
    if args.check.is_empty() && args.update.is_empty() {
        let name = args
            .name
            .as_deref()
            .context("name a table, or give --check or --update files")?;
        print!("{}", tables.render(name, &args.links_from)?);
        return Ok(ExitCode::SUCCESS);
    }
    // Every file is made before any is written: a table that cannot be made leaves all as
    // they were.
    let mut filled = Vec::new();
    for file in args.check.iter().chain(&args.update) {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read {}", file.display()))?;
        let links_from = file.parent().unwrap_or(Path::new("."));
        let fresh = tables.fill(&text, links_from, file)?;
        if fresh.text != text {
            filled.push((file, fresh));
        }
    }
    let mut stale = Vec::new();
    for (file, fresh) in filled {
        if args.update.contains(file) {
            write_atomically(file, |tmp| Ok(std::fs::write(tmp, &fresh.text)?))?;
            println!(
                "{}: {} table(s) written",
                file.display(),
                fresh.changed.len()
            );
        } else {
            for name in fresh.changed {
                stale.push(format!("{}: table {name}", file.display()));
            }
        }
    }
    if stale.is_empty() {
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "these tables differ from what `trepan table` makes of their result files \
         (`trepan table --update FILE` writes them):"
    );
    for s in stale {
        eprintln!("  {s}");
    }
    Ok(ExitCode::FAILURE)
}

/// A markdown file with its blocks made anew.
struct Filled {
    text: String,
    /// The names of the blocks that changed.
    changed: Vec<String>,
}

struct Tables {
    path: PathBuf,
    file: TablesFile,
    roles: Option<SeedRoles>,
}

impl Tables {
    fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the tables file {}", path.display()))?;
        let file: TablesFile = toml::from_str(&text)
            .with_context(|| format!("{}: not a tables file", path.display()))?;
        let mut names: Vec<&str> = file.table.iter().map(|t| t.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            bail!("{}: two tables are named {:?}", path.display(), w[0]);
        }
        // The seeds' roles name each table's seeds, where the repository has them.
        let seeds = path
            .parent()
            .unwrap_or(Path::new("."))
            .join("..")
            .join(SEEDS_FILE);
        let roles = seeds
            .is_file()
            .then(|| SeedRoles::load(&seeds))
            .transpose()?;
        Ok(Self {
            path: path.to_owned(),
            file,
            roles,
        })
    }

    /// The blocks of `text` (a markdown file at `file`) made anew. A block is the lines between
    /// a line `<!-- trepan table NAME -->` and a line `<!-- end table -->`; the markers named in
    /// running text are not blocks.
    fn fill(&self, text: &str, links_from: &Path, file: &Path) -> anyhow::Result<Filled> {
        let mut out = String::with_capacity(text.len());
        let mut changed = Vec::new();
        let mut lines = text.split_inclusive('\n').enumerate();
        while let Some((n, line)) = lines.next() {
            out.push_str(line);
            let Some(name) = line
                .trim_end()
                .strip_prefix(BEGIN)
                .and_then(|rest| rest.strip_suffix("-->"))
                .map(str::trim)
            else {
                continue;
            };
            let mut old = String::new();
            let end = loop {
                match lines.next() {
                    Some((_, l)) if l.trim_end() == END => break l,
                    Some((_, l)) => old.push_str(l),
                    None => bail!(
                        "{}:{}: table {name} has no `{END}` line after it",
                        file.display(),
                        n + 1
                    ),
                }
            };
            let fresh = self.render(name, links_from)?;
            if old != fresh {
                changed.push(name.to_owned());
            }
            out.push_str(&fresh);
            out.push_str(end);
        }
        Ok(Filled { text: out, changed })
    }

    /// Table `name` in markdown, its links relative to `links_from`.
    fn render(&self, name: &str, links_from: &Path) -> anyhow::Result<String> {
        let spec = self
            .file
            .table
            .iter()
            .find(|t| t.name == name)
            .with_context(|| format!("{}: no table named {name:?}", self.path.display()))?;
        let base = self.path.parent().unwrap_or(Path::new("."));
        let rows = spec
            .row
            .iter()
            .map(|r| read_row(r, &base.join(&r.result)))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut md = String::from(
            "| specimens | method | perception | success | 95 % Wilson | failures | median time |",
        );
        let mut rule = String::from("|---|---|---|---|---|---|---|");
        for m in &spec.compare_with {
            write!(md, " vs {m}: only this / only {m}, McNemar p |")?;
            rule.push_str("---|");
        }
        md.push_str(" result |\n");
        rule.push_str("---|\n");
        md.push_str(&rule);
        for row in &rows {
            let s = &row.summary;
            let (successes, trials) = (count(s, "successes")?, count(s, "trials")?);
            let in_sample = if s["in_sample"] == true {
                " (in-sample)"
            } else {
                ""
            };
            write!(
                md,
                "| {} | {} | {} | {successes} / {trials}{in_sample} | {:.1}–{:.1} % | {} | {} |",
                row.spec.specimens,
                row.spec.method,
                row.perception(),
                100.0 * number(s, "wilson95_low")?,
                100.0 * number(s, "wilson95_high")?,
                failures(s),
                s["drilling_time_s"]["median"]
                    .as_f64()
                    .map_or("—".into(), |t| format!("{:.1} min", t / 60.0)),
            )?;
            for method in &spec.compare_with {
                let cell = match rows.iter().find(|o| {
                    o.spec.method == *method
                        && o.spec.specimens == row.spec.specimens
                        && o.perception() == row.perception()
                }) {
                    Some(other) if std::ptr::eq(other, row) => "—".to_owned(),
                    Some(other) => {
                        let p = paired(row, other)?;
                        format!("{} / {}, {}", p.only_a, p.only_b, p_value(p.mcnemar_p()))
                    }
                    None => "—".to_owned(),
                };
                write!(md, " {cell} |")?;
            }
            let link = relative(&row.dir.join("summary.json"), links_from);
            writeln!(md, " [summary]({}) |", link.display())?;
        }
        md.push('\n');
        md.push_str(&self.footnote(&rows, !spec.compare_with.is_empty()));
        Ok(md)
    }

    /// Which seeds and trials the rows are, and what the test is.
    fn footnote(&self, rows: &[Row], paired: bool) -> String {
        let mut seeds: Vec<u64> = rows.iter().filter_map(Row::seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        let named: Vec<String> = seeds
            .iter()
            .map(
                |&seed| match self.roles.as_ref().and_then(|r| r.role(seed)) {
                    Some(role) => format!("{seed} ({})", role.name()),
                    None => seed.to_string(),
                },
            )
            .collect();
        let mut note = format!("Seed {}", named.join(", "));
        if let [first, ..] = rows {
            let same = rows.iter().all(|r| r.lines.keys().eq(first.lines.keys()));
            if let (true, Some(lo), Some(hi)) =
                (same, first.lines.keys().next(), first.lines.keys().last())
                && hi - lo + 1 == first.lines.len() as u64
            {
                write!(note, ", trials {lo}–{hi} in every row").unwrap();
            }
        }
        note.push('.');
        if paired {
            note.push_str(
                " Compared rows are paired on the same specimens (exact McNemar test on the \
                 trials one method drilled and the other did not).",
            );
        }
        note.push('\n');
        note
    }
}

fn read_row<'a>(spec: &'a RowSpec, dir: &Path) -> anyhow::Result<Row<'a>> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read the result {}", path.display()))?;
    let summary: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    ensure!(
        summary["perception"].is_string(),
        "{} says no perception",
        path.display()
    );
    let results = dir.join("results.jsonl");
    let (lines, _) = read_results(&results)?;
    let lines: BTreeMap<u64, BatchLine> = lines.into_iter().map(|l| (l.trial, l)).collect();
    ensure!(
        lines.len() as u64 == count(&summary, "trials")?,
        "{}: {} trials in results.jsonl, {} in summary.json",
        dir.display(),
        lines.len(),
        summary["trials"]
    );
    // A row is the batch as it was planned: one stopped early (when failures showed, say) is
    // not a result.
    let planned = planned_trials(dir)?;
    ensure!(
        lines.keys().copied().eq(planned.iter().copied()),
        "{}: {} of the {} planned trials ran; a table shows whole batches only \
         (`trepan batch --resume` runs the rest)",
        dir.display(),
        lines.keys().filter(|k| planned.contains(k)).count(),
        planned.len()
    );
    Ok(Row {
        spec,
        dir: dir.to_owned(),
        summary,
        lines,
    })
}

/// The trials a batch directory was planned to hold (`batch.json`: the batch's trials, and its
/// shard's share of them).
fn planned_trials(dir: &Path) -> anyhow::Result<std::collections::BTreeSet<u64>> {
    let path = dir.join("batch.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read the batch's plan {}", path.display()))?;
    let identity: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let field = |v: &serde_json::Value, key: &str| {
        v[key]
            .as_u64()
            .with_context(|| format!("{}: no count {key:?}", path.display()))
    };
    let trials = field(&identity, "trials")?;
    let (index, shards) = (
        field(&identity["shard"], "index")?,
        field(&identity["shard"], "count")?.max(1),
    );
    Ok((0..trials).filter(|k| k % shards == index).collect())
}

/// `row` against `other` on their trials, which must be the same specimens.
fn paired(row: &Row, other: &Row) -> anyhow::Result<Paired> {
    ensure!(
        row.lines.keys().eq(other.lines.keys()),
        "{} and {} hold different trials: they cannot be compared paired",
        row.dir.display(),
        other.dir.display()
    );
    let mut pairs = Vec::with_capacity(row.lines.len());
    for (k, a) in &row.lines {
        let b = &other.lines[k];
        let specimen = |l: &BatchLine| l.report().map(|r| (r.egg, r.skull));
        ensure!(
            a.seed() == b.seed() && specimen(a) == specimen(b),
            "trial {k} of {} and of {} are different specimens: they cannot be compared paired",
            row.dir.display(),
            other.dir.display()
        );
        pairs.push((
            a.outcome() == Outcome::Success,
            b.outcome() == Outcome::Success,
        ));
    }
    Ok(Paired::of(pairs))
}

fn count(summary: &serde_json::Value, key: &str) -> anyhow::Result<u64> {
    summary[key]
        .as_u64()
        .with_context(|| format!("summary.json has no count {key:?}"))
}

fn number(summary: &serde_json::Value, key: &str) -> anyhow::Result<f64> {
    summary[key]
        .as_f64()
        .with_context(|| format!("summary.json has no number {key:?}"))
}

/// The failures by cause, in words.
fn failures(summary: &serde_json::Value) -> String {
    let Some(causes) = summary["causes"].as_object().filter(|c| !c.is_empty()) else {
        return "—".into();
    };
    causes
        .iter()
        .map(|(cause, n)| {
            let name = match cause.as_str() {
                "membrane_ruptured" => "ruptured",
                "patch_not_removable" => "shell left",
                "sinus_entered" => "sinus",
                other => other,
            };
            format!("{name} {n}")
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn p_value(p: f64) -> String {
    if p < 0.001 {
        "p < 0.001".into()
    } else if p >= 0.995 {
        "p = 1".into()
    } else {
        format!("p = {p:.3}")
    }
}

/// `path` as a link from a file in `from` (both relative to the working directory).
fn relative(path: &Path, from: &Path) -> PathBuf {
    let norm = |p: &Path| -> Vec<String> {
        let mut parts: Vec<String> = Vec::new();
        for c in p.components() {
            match c {
                std::path::Component::CurDir => {}
                std::path::Component::ParentDir if parts.last().is_some_and(|l| l != "..") => {
                    parts.pop();
                }
                c => parts.push(c.as_os_str().to_string_lossy().into_owned()),
            }
        }
        parts
    };
    let (to, from) = (norm(path), norm(from));
    let common = to.iter().zip(&from).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..from.len() {
        out.push("..");
    }
    for part in &to[common..] {
        out.push(part);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_are_relative_to_the_file_that_shows_them() {
        let summary = Path::new("results/../results/test/a/summary.json");
        assert_eq!(
            relative(summary, Path::new("")),
            Path::new("results/test/a/summary.json")
        );
        assert_eq!(
            relative(summary, Path::new("docs")),
            Path::new("../results/test/a/summary.json")
        );
        assert_eq!(
            relative(Path::new("./results/x"), Path::new("./results")),
            Path::new("x")
        );
    }

    #[test]
    fn p_values_are_said_as_a_reader_compares_them() {
        assert_eq!(p_value(0.0002), "p < 0.001");
        assert_eq!(p_value(0.0412), "p = 0.041");
        assert_eq!(p_value(1.0), "p = 1");
    }

    #[test]
    fn failures_are_named_in_words() {
        let s = serde_json::json!({"causes": {"membrane_ruptured": 2, "patch_not_removable": 1}});
        assert_eq!(failures(&s), "ruptured 2, shell left 1");
        assert_eq!(failures(&serde_json::json!({"causes": {}})), "—");
    }
}
