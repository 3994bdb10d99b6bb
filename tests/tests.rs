//! Whole-system tests of the `trepan` binary.

mod batch;
mod check;
mod dataset;
mod envelope;
mod fake_controller;
mod golden;
mod hw;
mod kinematics;
mod network;
mod real_loop;
mod record;
mod render;
mod skull;
mod slurm;
mod spline;
mod streams;
mod tables;
mod toy_method;
mod tracking;
mod trial;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the built `trepan` binary with arguments.
fn trepan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trepan"))
        .args(args)
        .output()
        .expect("trepan runs")
}

/// The repository root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_owned()
}

/// The settings of an egg upright in the clamp with the circle on its axis: no height spread
/// along the circle, so the groove shows all round at once (for tests of reading it). A
/// scenario delta for [`extending`].
const LEVEL_AND_CENTRED: &str = "[egg]
offset_x_mm = { dist = \"fixed\", value = 0.0 }
offset_y_mm = { dist = \"fixed\", value = 0.0 }
tilt_x_deg = { dist = \"fixed\", value = 0.0 }
tilt_y_deg = { dist = \"fixed\", value = 0.0 }
";

/// Writes `dir/name`, a scenario that extends the shipped `scenarios/{shipped}` and sets what
/// `delta` says (TOML tables). A setting that does not exist is refused when the file is read,
/// and an override cannot silently miss the line it meant to change, as a text edit can.
fn extending(dir: &Path, name: &str, shipped: &str, delta: &str) -> PathBuf {
    let base = root().join("scenarios").join(shipped);
    assert!(base.is_file(), "{} is a shipped scenario", base.display());
    let path = dir.join(name);
    let text = format!("extends = {:?}\n\n{delta}", base.to_str().unwrap());
    std::fs::write(&path, text).unwrap();
    path
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Runs a `trepan` command that needs the camera; `None` (with the reason printed) where the
/// machine has no graphics adapter at all. Where one is required
/// (`TREPAN_REQUIRE_ADAPTER`, which CI sets), its absence fails the test instead.
fn trepan_with_camera(args: &[&str]) -> Option<Output> {
    let out = trepan(args);
    if stderr(&out).contains("no graphics adapter") {
        assert!(
            !trepan_sim::render::adapter_required(),
            "a graphics adapter is required ({}) and there is none: {}",
            trepan_sim::render::REQUIRE_ADAPTER_ENV,
            stderr(&out)
        );
        println!("skipped: {}", stderr(&out));
        return None;
    }
    Some(out)
}
