//! Whole-system tests of the `trepan` binary.

mod batch;
mod check;
mod dataset;
mod hw;
mod kinematics;
mod network;
mod record;
mod render;
mod spline;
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
