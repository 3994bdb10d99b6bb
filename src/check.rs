//! `trepan check`: validate scenario files.

use std::process::ExitCode;

use trepan::scenario::Scenario;
use trepan_core::scenario::DEFAULT_SCENARIO_TOML;

use crate::cli::CheckArgs;

/// Exit code when any scenario is invalid (or missing, or unreadable).
const INVALID: u8 = 2;

pub fn run(args: &CheckArgs) -> anyhow::Result<ExitCode> {
    if args.print_default {
        print!("{DEFAULT_SCENARIO_TOML}");
        return Ok(ExitCode::SUCCESS);
    }
    let mut invalid = 0;
    for file in &args.files {
        match Scenario::load(file) {
            Ok(scenario) if args.print_resolved => {
                println!("# {} resolved", file.display());
                print!("{}", scenario.resolved_toml());
            }
            Ok(scenario) => println!(
                "ok {}: {} backend, {} perception, {} trials",
                file.display(),
                scenario.backend.name(),
                scenario.perception.kind.name(),
                scenario.trials.count
            ),
            Err(error) => {
                invalid += 1;
                eprintln!("{}", trepan_core::error::chain(&error));
            }
        }
    }
    if invalid > 0 {
        eprintln!("{invalid} of {} scenario(s) invalid", args.files.len());
        return Ok(ExitCode::from(INVALID));
    }
    Ok(ExitCode::SUCCESS)
}
