//! `trepan spline`: the figure and its data.

use crate::{stderr, stdout, trepan};

#[test]
fn spline_writes_the_figure_and_the_csv() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("fig.png");
    let csv = dir.path().join("data.csv");
    let out = trepan(&[
        "spline",
        "--n",
        "30",
        "--seed",
        "3",
        "--out",
        png.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "kind,angle_rad,z_m,z_constrained_m,z_cubic_m");
    assert_eq!(lines.iter().filter(|l| l.starts_with("knot,")).count(), 30);
    assert!(lines.iter().filter(|l| l.starts_with("sample,")).count() >= 1000);
    // Nothing else (no temporaries) is left in the directory.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    assert!(
        stdout(&out).contains("constrained 0.000 µm"),
        "{}",
        stdout(&out)
    );
}

#[test]
fn spline_rejects_bad_arguments() {
    // Each refused with a message that names the argument and its range: clap's own for the
    // counts, the command's for the lengths (negative numbers reach it).
    for (args, said) in [
        (&["spline", "--n", "2"][..], "3..=100000"),
        (&["spline", "--samples", "10"], "1000..=10000000"),
        (&["spline", "--depth-um", "-1"], "--depth-um must be > 0"),
        (&["spline", "--depth-um", "0"], "--depth-um must be > 0"),
        (&["spline", "--radius-mm", "-8"], "--radius-mm must be > 0"),
    ] {
        let out = trepan(args);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(stderr(&out).contains(said), "{args:?}: {}", stderr(&out));
    }
}

#[test]
fn spline_creates_missing_directories() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("new/dir/data.csv");
    let out = trepan(&["spline", "--csv", csv.to_str().unwrap()]);
    assert!(out.status.success());
    assert!(csv.exists());
}

#[test]
fn spline_into_an_impossible_path_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, "").unwrap();
    let csv = file.join("data.csv");
    let out = trepan(&["spline", "--csv", csv.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("data.csv"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
