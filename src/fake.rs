//! `trepan fake-controller`: a fake DENSO b-CAP controller on loopback for dry runs.

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Context;
use trepan_core::scenario::Scenario;
use trepan_hw::fake::{FakeConfig, FakeController};
use trepan_hw::real::RealSetup;

use crate::cli::FakeControllerArgs;

pub fn run(args: &FakeControllerArgs) -> anyhow::Result<()> {
    let mut config = FakeConfig {
        bind: args.bind,
        port: args.port,
        ..FakeConfig::default()
    };
    if let Some(path) = &args.scenario {
        let scenario = Scenario::load(path)?;
        let q = RealSetup::new(&scenario)
            .and_then(|setup| setup.start_pose())
            .with_context(|| format!("no start pose for {}", path.display()))?;
        config.q0_deg = q.map(f64::to_degrees);
    }
    let fake = FakeController::start(config.clone())
        .with_context(|| format!("cannot listen on {}:{}", args.bind, args.port))?;
    for rule in &args.fault {
        fake.inject(rule.clone());
    }
    let stop = crate::interrupt::flag("", true)?;
    eprintln!(
        "fake b-CAP controller on {} (TCP and UDP), joints {:.2?}°, {} fault rule(s); Ctrl-C stops",
        fake.addr(),
        config.q0_deg,
        args.fault.len()
    );
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let stats = fake.stop();
    eprintln!(
        "stopped; calls: {}; faults applied: {}",
        stats
            .calls
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", "),
        stats.faults_applied
    );
    Ok(())
}
