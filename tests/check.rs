//! `trepan check` on the shipped scenarios and on malformed ones.

use std::path::PathBuf;

use crate::{root, stderr, stdout, trepan};

fn shipped_scenarios() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("scenarios"))
        .expect("scenarios/ exists")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_shipped_scenario_is_valid() {
    let files = shipped_scenarios();
    assert!(!files.is_empty());
    for file in &files {
        let out = trepan(&["check", file.to_str().unwrap()]);
        assert!(out.status.success(), "{}: {}", file.display(), stderr(&out));
        assert!(stdout(&out).starts_with("ok "), "{}", stdout(&out));
    }
}

#[test]
fn printed_default_is_a_valid_scenario() {
    let out = trepan(&["check", "--print-default"]);
    assert!(out.status.success());
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("default.toml");
    std::fs::write(&file, &out.stdout).unwrap();
    let check = trepan(&["check", file.to_str().unwrap()]);
    assert!(check.status.success(), "{}", stderr(&check));
    // Commented: every field of the default carries an explanation.
    assert!(stdout(&out).matches('#').count() > 20);
}

/// One malformed scenario: how it is made from the shipped paper scenario, and what the error
/// must name.
struct Case {
    name: &'static str,
    make: Make,
    field: &'static str,
}

enum Make {
    /// Replace the first occurrence of a text.
    Replace(&'static str, &'static str),
    /// Drop every line that starts with this.
    DropLines(&'static str),
    /// Use this text as the whole file.
    Whole(&'static str),
    /// Point at a file that does not exist.
    Missing,
}

fn paper() -> String {
    std::fs::read_to_string(root().join("scenarios/paper-egg.toml")).unwrap()
}

const CASES: &[Case] = &[
    Case {
        name: "unknown field",
        make: Make::Replace("radius_mm = 8.0", "radius_cm = 0.8"),
        field: "radius_cm",
    },
    Case {
        name: "unknown section",
        make: Make::Replace("[trials]", "[trails]"),
        field: "trails",
    },
    Case {
        name: "wrong type",
        make: Make::Replace("n_points = 30", "n_points = \"thirty\""),
        field: "planner.n_points",
    },
    Case {
        name: "negative radius",
        make: Make::Replace("radius_mm = 8.0", "radius_mm = -8.0"),
        field: "planner.radius_mm",
    },
    Case {
        name: "n = 2",
        make: Make::Replace("n_points = 30", "n_points = 2"),
        field: "planner.n_points",
    },
    Case {
        name: "negative n",
        make: Make::Replace("n_points = 30", "n_points = -30"),
        field: "planner.n_points",
    },
    Case {
        name: "fraction 1.5",
        make: Make::Replace(
            "preset = \"paper\"",
            "preset = \"paper\"\n[method.stop]\npoint_fraction = 1.5",
        ),
        field: "method.stop.point_fraction",
    },
    Case {
        name: "zero completion threshold",
        make: Make::Replace(
            "preset = \"paper\"",
            "preset = \"paper\"\n[method.stop]\ncompletion = 0.0",
        ),
        field: "method.stop.completion",
    },
    Case {
        name: "a knob the method does not use",
        make: Make::Replace(
            "preset = \"paper\"",
            "preset = \"paper\"\n[method.hold]\nlift_um = 40.0",
        ),
        field: "method.hold.lift_um",
    },
    Case {
        name: "NaN speed",
        make: Make::Replace("v0_um_per_s = 6.0", "v0_um_per_s = nan"),
        field: "planner.v0_um_per_s",
    },
    Case {
        name: "infinite tangential speed",
        make: Make::Replace(
            "tangential_speed_mm_per_s = 2.0",
            "tangential_speed_mm_per_s = inf",
        ),
        field: "planner.tangential_speed_mm_per_s",
    },
    Case {
        name: "zero control rate",
        make: Make::Replace("control_hz = 30.0", "control_hz = 0.0"),
        field: "planner.control_hz",
    },
    Case {
        name: "perception faster than control",
        make: Make::Replace("perception_hz = 5.0", "perception_hz = 120.0"),
        field: "perception.perception_hz",
    },
    Case {
        name: "unknown backend",
        make: Make::Replace("kind = \"sim\"", "kind = \"simulated\""),
        field: "backend.kind",
    },
    Case {
        name: "unknown estimator",
        make: Make::Replace("kind = \"network\"", "kind = \"magic\""),
        field: "perception.kind",
    },
    Case {
        name: "network without a model",
        make: Make::DropLines("model ="),
        field: "perception.model",
    },
    Case {
        name: "missing field",
        make: Make::DropLines("control_hz"),
        field: "planner.control_hz",
    },
    Case {
        name: "missing section",
        make: Make::Replace("[trials]\n", "[unused]\n"),
        field: "unused",
    },
    Case {
        name: "zero trials",
        make: Make::Replace("count = 20", "count = 0"),
        field: "trials.count",
    },
    Case {
        name: "uniform with min above max",
        make: Make::Replace(
            "dist = \"uniform\", min = 0.07, max = 0.1",
            "dist = \"uniform\", min = 0.1, max = 0.07",
        ),
        field: "egg.membrane_thickness_mm.max",
    },
    Case {
        name: "negative standard deviation",
        make: Make::Replace("mean = 0.33, std = 0.03", "mean = 0.33, std = -0.03"),
        field: "egg.shell_thickness_mm.std",
    },
    Case {
        name: "unknown distribution",
        make: Make::Replace(
            "dist = \"uniform\", min = 0.05",
            "dist = \"beta\", min = 0.05",
        ),
        field: "egg.asymmetry",
    },
    Case {
        name: "egg broader than long",
        make: Make::Replace(
            "breadth_mm = { dist = \"normal\", mean = 43.0, std = 1.0, min = 40.0, max = 46.0 }",
            "breadth_mm = { dist = \"fixed\", value = 60.0 }",
        ),
        field: "egg.breadth_mm",
    },
    Case {
        name: "circle larger than the egg",
        make: Make::Replace("radius_mm = 8.0", "radius_mm = 25.0"),
        field: "planner.radius_mm",
    },
    Case {
        name: "substeps not a multiple of the control rate",
        make: Make::Replace("substep_hz = 240.0", "substep_hz = 250.0"),
        field: "sim.substep_hz",
    },
    Case {
        name: "voxels too coarse",
        make: Make::Replace("voxel_um = 20.0", "voxel_um = 50.0"),
        field: "sim.voxel_um",
    },
    Case {
        name: "unknown sim field",
        make: Make::Replace("contact_gap_um = 10.0", "contact_gap_mm = 0.01"),
        field: "sim.contact_gap_mm",
    },
    Case {
        name: "controller gain too high for the period",
        make: Make::Replace("position_gain_per_s = 10.0", "position_gain_per_s = 100.0"),
        field: "controller.position_gain_per_s",
    },
    Case {
        name: "camera view narrower than the band",
        make: Make::Replace("view_mm = 24.0", "view_mm = 10.0"),
        field: "camera.view_mm",
    },
    Case {
        name: "not TOML",
        make: Make::Whole("this is = not [toml\n"),
        field: "not valid TOML",
    },
    Case {
        name: "binary garbage",
        make: Make::Whole("\u{0}\u{1}\u{2}PK\u{3}\u{4}"),
        field: "not valid TOML",
    },
    Case {
        name: "empty file",
        make: Make::Whole(""),
        field: "backend",
    },
    Case {
        name: "missing file",
        make: Make::Missing,
        field: "cannot read scenario",
    },
];

#[test]
fn malformed_scenarios_exit_2_and_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let paper = paper();
    for (k, case) in CASES.iter().enumerate() {
        let file = dir.path().join(format!("case-{k}.toml"));
        match case.make {
            Make::Replace(from, to) => {
                assert!(paper.contains(from), "{}: {from:?} not found", case.name);
                std::fs::write(&file, paper.replacen(from, to, 1)).unwrap();
            }
            Make::DropLines(prefix) => {
                let text: String = paper
                    .lines()
                    .filter(|l| !l.starts_with(prefix))
                    .map(|l| format!("{l}\n"))
                    .collect();
                assert_ne!(text.len(), paper.len(), "{}: nothing dropped", case.name);
                std::fs::write(&file, text).unwrap();
            }
            Make::Whole(text) => std::fs::write(&file, text).unwrap(),
            Make::Missing => {}
        }
        let out = trepan(&["check", file.to_str().unwrap()]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{}: {err}", case.name);
        assert!(!err.contains("panicked"), "{}: {err}", case.name);
        assert!(
            err.contains(case.field),
            "{}: message does not name {:?}:\n{err}",
            case.name,
            case.field
        );
        assert!(
            err.contains(&format!("case-{k}.toml")),
            "{}: message does not name the file:\n{err}",
            case.name
        );
    }
}

#[test]
fn one_bad_file_among_good_ones_fails_the_check() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, paper().replacen("count = 20", "count = 0", 1)).unwrap();
    let good = root().join("scenarios/paper-egg.toml");
    let out = trepan(&["check", good.to_str().unwrap(), bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stdout(&out).contains("paper-egg.toml"));
    assert!(stderr(&out).contains("1 of 2"), "{}", stderr(&out));
}

#[test]
fn field_errors_carry_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    let text = paper().replacen("radius_mm = 8.0", "radius_mm = -8.0", 1);
    let line = text
        .lines()
        .position(|l| l.starts_with("radius_mm"))
        .unwrap()
        + 1;
    std::fs::write(&file, text).unwrap();
    let out = trepan(&["check", file.to_str().unwrap()]);
    let err = stderr(&out);
    assert!(
        err.contains(&format!(
            "bad.toml:{line}:13: planner.radius_mm: must be > 0"
        )),
        "{err}"
    );
}
