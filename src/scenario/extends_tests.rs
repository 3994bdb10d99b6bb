//! Scenario files that extend each other, read into the whole scenario: the merge, the
//! chain's errors, and where a problem's field was set.

use trepan_core::scenario::{
    DEFAULT_SCENARIO_TOML, Dist, ExtendsProblem, PerceptionKind, ScenarioError, ScenarioFiles,
    settings_text,
};

use super::Scenario;

/// A folder holding the default scenario as `base.toml` and the given files.
fn folder(files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("base.toml"), DEFAULT_SCENARIO_TOML).unwrap();
    for (name, text) in files {
        let path = dir.path().join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }
    dir
}

fn load(dir: &tempfile::TempDir, name: &str) -> Result<Scenario, ScenarioError> {
    Scenario::load(dir.path().join(name))
}

#[test]
fn a_file_that_extends_another_changes_only_what_it_says() {
    let dir = folder(&[(
        "child.toml",
        "extends = \"base.toml\"\n[planner]\nradius_mm = 6.0\n[trials]\ncount = 3\n",
    )]);
    let base = load(&dir, "base.toml").unwrap();
    let child = load(&dir, "child.toml").unwrap();
    assert_eq!(child.planner.radius_mm, 6.0);
    assert_eq!(child.trials.count, 3);
    let mut expected = base.clone();
    expected.planner.radius_mm = 6.0;
    expected.trials.count = 3;
    assert_eq!(child, expected);
}

#[test]
fn chains_merge_in_order_and_paths_are_relative_to_the_file_that_sets_them() {
    let dir = folder(&[
        (
            "mid/mid.toml",
            "extends = \"../base.toml\"\n[trials]\ncount = 4\nseed = 9\n",
        ),
        (
            "top/top.toml",
            "extends = \"../mid/mid.toml\"\n[trials]\nseed = 10\n",
        ),
    ]);
    let top = load(&dir, "top/top.toml").unwrap();
    assert_eq!((top.trials.count, top.trials.seed), (4, 10));
    // The model path is written in base.toml, so it is relative to base.toml's folder.
    let model = top.perception.model.unwrap();
    assert_eq!(
        model,
        dir.path()
            .join("top/../mid/../../assets/models/completion-net-frame")
    );
}

#[test]
fn a_table_of_another_variant_replaces_the_one_it_extends() {
    let dir = folder(&[(
        "oracle.toml",
        "extends = \"base.toml\"\n[perception]\nkind = \"oracle\"\nperception_hz = 5.0\n\n\
         [egg]\nshell_thickness_mm = { dist = \"uniform\", min = 0.25, max = 0.45 }\n",
    )]);
    let s = load(&dir, "oracle.toml").unwrap();
    assert_eq!(s.perception.kind, PerceptionKind::Oracle);
    assert_eq!(
        s.perception.model, None,
        "the network's model is not carried over"
    );
    assert_eq!(
        s.egg.shell_thickness_mm,
        Dist::Uniform {
            min: 0.25,
            max: 0.45
        }
    );
}

#[test]
fn a_cycle_is_refused_with_the_chain_named() {
    let dir = folder(&[
        ("a.toml", "extends = \"b.toml\"\n"),
        ("b.toml", "extends = \"a.toml\"\n"),
    ]);
    let error = load(&dir, "a.toml").unwrap_err();
    let ScenarioError::Extends { chain, problem } = &error else {
        panic!("expected a refused chain, got {error:?}");
    };
    assert!(matches!(problem, ExtendsProblem::Cycle), "{problem:?}");
    let names: Vec<_> = chain.iter().map(|p| p.file_name().unwrap()).collect();
    assert_eq!(names, ["a.toml", "b.toml", "a.toml"]);
    let text = error.to_string();
    assert!(text.contains("a.toml extends"), "{text}");
    assert!(text.contains("cycle"), "{text}");
}

#[test]
fn a_missing_file_is_refused_with_the_chain_named() {
    let dir = folder(&[
        ("a.toml", "extends = \"base.toml\"\n"),
        ("b.toml", "extends = \"a.toml\"\n"),
    ]);
    std::fs::write(dir.path().join("a.toml"), "extends = \"gone.toml\"\n").unwrap();
    let error = load(&dir, "b.toml").unwrap_err();
    let ScenarioError::Extends { chain, problem } = &error else {
        panic!("expected a refused chain, got {error:?}");
    };
    assert!(
        matches!(problem, ExtendsProblem::Unreadable(_)),
        "{problem:?}"
    );
    let names: Vec<_> = chain.iter().map(|p| p.file_name().unwrap()).collect();
    assert_eq!(names, ["b.toml", "a.toml", "gone.toml"]);
}

#[test]
fn extends_must_name_a_file() {
    let dir = folder(&[("a.toml", "extends = 3\n")]);
    let error = load(&dir, "a.toml").unwrap_err();
    assert_eq!(error.problems()[0].field, "extends", "{error}");
    assert_eq!(error.problems()[0].location.map(|l| l.line), Some(1));
}

#[test]
fn an_error_points_at_the_file_and_line_that_set_the_field() {
    let bad_base = DEFAULT_SCENARIO_TOML.replacen("radius_mm = 8.0", "radius_mm = -8.0", 1);
    assert_ne!(bad_base, DEFAULT_SCENARIO_TOML);
    let line = bad_base
        .lines()
        .position(|l| l.starts_with("radius_mm"))
        .unwrap()
        + 1;
    let dir = folder(&[
        ("bad.toml", bad_base.as_str()),
        (
            "child.toml",
            "extends = \"bad.toml\"\n\n[trials]\ncount = 0\n",
        ),
    ]);
    let error = load(&dir, "child.toml").unwrap_err();
    let problems = error.problems();
    assert_eq!(problems.len(), 2, "{error}");
    // The scenario's own file first.
    assert_eq!(problems[0].field, "trials.count");
    assert_eq!(problems[0].file, None);
    assert_eq!(problems[0].location.map(|l| l.line), Some(4));
    assert_eq!(problems[1].field, "planner.radius_mm");
    assert_eq!(problems[1].file, Some(dir.path().join("bad.toml")));
    assert_eq!(
        problems[1].location.map(|l| (l.line, l.column)),
        Some((line, 13))
    );
    assert!(
        error.to_string().contains(&format!(
            "bad.toml:{line}:13: planner.radius_mm: must be > 0"
        )),
        "{error}"
    );
}

#[test]
fn settings_text_is_the_whole_chains() {
    let dir = folder(&[(
        "child.toml",
        "extends = \"base.toml\"\n[trials]\ncount = 3\n",
    )]);
    let flat = DEFAULT_SCENARIO_TOML.replacen("count = 20", "count = 3", 1);
    assert_ne!(flat, DEFAULT_SCENARIO_TOML);
    let chained = ScenarioFiles::read(&dir.path().join("child.toml")).unwrap();
    assert_eq!(chained.settings_text(), settings_text(&flat).unwrap());
    assert_eq!(chained.paths().count(), 2);
}
