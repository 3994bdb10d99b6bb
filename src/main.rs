//! `trepan`: the command line of the drilling testbed.

mod batch;
mod calibrate;
mod check;
mod cli;
mod dataset;
mod dataset_import;
mod estimators;
mod eval;
mod fake;
mod files;
mod interrupt;
mod kinematics;
mod placement;
mod progress;
mod real;
#[cfg(feature = "rerun")]
mod record;
mod render;
mod report;
mod skull_map;
mod spline_figure;
mod table;
mod train;
mod train_force;
mod trial;
mod trial_log;

use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command};

/// mimalloc keeps freed memory for reuse, where glibc's allocator hands the network's large
/// per-op buffers back to the system and faults them in again on the next reading
/// (docs/network.md#speed; see docs/experiments/2026-12-17-perception-speed.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Check(args) => check::run(&args),
        Command::Kinematics(args) => kinematics::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Trial(args) => trial::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Batch(args) => batch::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Merge(args) => batch::merge(&args).map(|()| ExitCode::SUCCESS),
        Command::Table(args) => table::run(&args),
        Command::Render(args) => render::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Dataset(args) => match (&args.command, &args.simulate) {
            (Some(cli::DatasetCommand::Import(import)), _) => dataset_import::run(import),
            (None, Some(simulate)) => dataset::run(simulate),
            (None, None) => Err(anyhow::anyhow!(
                "give a scenario (`trepan dataset SCENARIO --out DIR --frames N`) or `trepan dataset import`"
            )),
        }
        .map(|()| ExitCode::SUCCESS),
        Command::Train(args) => train::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Eval(args) => eval::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Calibrate(args) => calibrate::run(&args).map(|()| ExitCode::SUCCESS),
        Command::TrainForce(args) => train_force::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Spline(args) => spline_figure::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Placement(args) => placement::run(&args).map(|()| ExitCode::SUCCESS),
        Command::SkullMap(args) => skull_map::run(&args).map(|()| ExitCode::SUCCESS),
        Command::FakeController(args) => fake::run(&args).map(|()| ExitCode::SUCCESS),
        Command::FakeForceSensor(args) => fake::run_force(&args).map(|()| ExitCode::SUCCESS),
    };
    outcome.unwrap_or_else(|error| {
        eprintln!("error: {error:#}");
        ExitCode::FAILURE
    })
}
