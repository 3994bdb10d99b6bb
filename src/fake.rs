//! `trepan fake-controller` and `trepan fake-force-sensor`: a fake DENSO b-CAP controller
//! and a fake ATI Net F/T sensor on loopback, for dry runs.

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Context;
use trepan::scenario::Scenario;
use trepan_hw::fake::{FakeConfig, FakeController};
use trepan_hw::netft::fake::{FakeNetFt, FakeNetFtConfig, FakeNetFtFaults};
use trepan_hw::real::RealSetup;

use crate::cli::{FakeControllerArgs, FakeForceSensorArgs};

pub fn run(args: &FakeControllerArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.servo_lag_ms.is_finite() && args.servo_lag_ms >= 0.0,
        "--servo-lag-ms must be ≥ 0, got {}",
        args.servo_lag_ms
    );
    let mut config = FakeConfig {
        bind: args.bind,
        port: args.port,
        servo_time_constant_ms: args.servo_lag_ms,
        ..FakeConfig::default()
    };
    if let Some(path) = &args.scenario {
        let scenario = Scenario::load(path)?;
        let q = RealSetup::new(&scenario.drilling(), scenario.real()?)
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
        "stopped; calls: {}; faults applied: {}; watchdog stops: {}",
        stats
            .calls
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", "),
        stats.faults_applied,
        stats.watchdog_stops
    );
    Ok(())
}

pub fn run_force(args: &FakeForceSensorArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate_hz.is_finite() && args.rate_hz > 0.0 && args.rate_hz <= 10_000.0,
        "--rate-hz must lie in (0, 10000], got {}",
        args.rate_hz
    );
    for (name, v) in [
        ("--counts-per-n", args.counts_per_n),
        ("--counts-per-n-m", args.counts_per_n_m),
    ] {
        anyhow::ensure!(v.is_finite() && v > 0.0, "{name} must be > 0, got {v}");
    }
    let sensor = FakeNetFt::start(FakeNetFtConfig {
        bind: args.bind,
        port: args.port,
        rate_hz: args.rate_hz,
        counts_per_n: args.counts_per_n,
        counts_per_n_m: args.counts_per_n_m,
        faults: FakeNetFtFaults {
            drop_every: args.drop_every,
            swap_every: args.swap_every,
            duplicate_every: args.duplicate_every,
            bad_status_from: args.bad_status_from,
            silent_after: args.silent_after,
        },
    })
    .with_context(|| format!("cannot listen on {}:{}", args.bind, args.port))?;
    let f = &args.force_n;
    sensor.set_load(trepan_core::force::Wrench::new(
        nalgebra::Vector3::new(f[0], f[1], f[2]),
        nalgebra::Vector3::zeros(),
    ));
    let stop = crate::interrupt::flag("", true)?;
    eprintln!(
        "fake Net F/T on udp:{} at {} Hz, {} counts/N; Ctrl-C stops",
        sensor.addr(),
        args.rate_hz,
        args.counts_per_n
    );
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let stats = sensor.stop();
    eprintln!(
        "stopped; {} request(s), {} record(s) sent, {} bad request(s)",
        stats.requests.len(),
        stats.sent,
        stats.bad_requests
    );
    Ok(())
}
