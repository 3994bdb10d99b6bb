//! `trepan trial` on the real backend: the COBOTTA over b-CAP, a real (or replayed) camera
//! and the network estimator. Nothing moves unless the run is armed (`--arm` and the
//! controller's address confirmed); Ctrl-C stops the loop, leaves slave mode and switches the
//! motor off.

use std::io::{BufRead, IsTerminal, Write};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde::Serialize;
use trepan::scenario::Scenario;
use trepan_core::error::chain;
use trepan_core::method::REPORTED_COMPLETION;
use trepan_core::scenario::PerceptionKind;
use trepan_core::session::{
    AsyncEstimator, CompletionEstimator, DrillingSession, Observation, SessionEnd,
};
use trepan_hw::cobotta::{CobottaArm, CobottaLink, ShutdownReport};
use trepan_hw::real::{RealPlatform, RealSetup};
use trepan_hw::schedule::PeriodStats;
use trepan_hw::settings::RealConfig;

use crate::cli::{PerceptionChoice, TrialArgs};
use crate::estimators::open_network;

/// What a real run did, as `--json` prints it.
#[derive(Debug, Serialize)]
struct RealReport {
    controller: String,
    armed: bool,
    end: String,
    drilling_time_s: f64,
    completed_points: usize,
    points: usize,
    slv_moves: u64,
    cycles: u64,
    watchdog_holds: u64,
    buf_full: u64,
    overruns: u64,
    /// The control loop's periods (the slave cycle's own are `cycles` and `overruns`).
    loop_period: Option<LoopPeriod>,
    /// Whether the loop's and the slave cycle's threads ran under SCHED_FIFO.
    loop_realtime: bool,
    cycle_realtime: bool,
    /// Estimates the perception worker published.
    estimates: u64,
    fault: Option<String>,
    shutdown: Vec<ShutdownStep>,
}

/// The control loop's period statistics, milliseconds.
#[derive(Debug, Serialize)]
struct LoopPeriod {
    period_ms: f64,
    ticks: u64,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    overruns: u64,
}

impl From<PeriodStats> for LoopPeriod {
    fn from(s: PeriodStats) -> Self {
        Self {
            period_ms: s.period_s * 1e3,
            ticks: s.ticks,
            p50_ms: s.p50_s * 1e3,
            p99_ms: s.p99_s * 1e3,
            max_ms: s.max_s * 1e3,
            overruns: s.overruns,
        }
    }
}

/// The perception worker's first estimate must come within this (or the staleness limit, if
/// longer) before the arm is put in slave mode.
const FIRST_ESTIMATE_WITHIN_S: f64 = 10.0;

/// One step of the shutdown sequence: `error` is null when it succeeded.
#[derive(Debug, Serialize)]
struct ShutdownStep {
    step: String,
    error: Option<String>,
}

fn print_shutdown(report: &ShutdownReport) {
    for (step, result) in &report.steps {
        match result {
            Ok(()) => eprintln!("  shutdown: {step}: ok"),
            Err(e) => eprintln!("  shutdown: {step}: FAILED: {e}"),
        }
    }
}

/// Asks for the controller's address unless `--confirm-address` gave it.
fn confirm(args: &TrialArgs, real: &RealConfig) -> anyhow::Result<()> {
    let typed = match args.confirm_address {
        Some(a) => a,
        None if std::io::stdin().is_terminal() => {
            eprint!(
                "ARMING: the arm will move. Type the controller's address ({}) to go on: ",
                real.address
            );
            std::io::stderr().flush()?;
            let mut line = String::new();
            std::io::stdin().lock().read_line(&mut line)?;
            line.trim()
                .parse()
                .with_context(|| format!("{:?} is not an IP address; not armed", line.trim()))?
        }
        None => bail!(
            "--arm needs the controller's address confirmed: type it at the prompt or pass --confirm-address {}",
            real.address
        ),
    };
    if typed != real.address {
        bail!(
            "confirmed address {typed} is not the scenario's controller {}; not armed",
            real.address
        );
    }
    // The MD1200 has no documented computer interface (docs/hardware.md): the operator
    // switches it.
    if std::io::stdin().is_terminal() && args.confirm_address.is_none() {
        eprint!("The drill has no computer interface: switch it on now, then press Enter: ");
        std::io::stderr().flush()?;
        std::io::stdin().lock().read_line(&mut String::new())?;
    } else {
        eprintln!("note: the drill has no computer interface; it must be switched on by hand now");
    }
    Ok(())
}

/// The b-CAP session until the arm's cycle takes it over: however the run leaves before
/// that (an error, not armed), the shutdown sequence runs and its steps are printed, once.
struct LinkGuard(Option<CobottaLink>);

impl LinkGuard {
    fn link(&mut self) -> &mut CobottaLink {
        self.0
            .as_mut()
            .expect("the link is held until it is handed over")
    }

    /// The link, for the arm's cycle, which shuts it down itself from then on.
    fn hand_over(mut self) -> CobottaLink {
        self.0
            .take()
            .expect("the link is held until it is handed over")
    }
}

impl Drop for LinkGuard {
    fn drop(&mut self) {
        if let Some(mut link) = self.0.take() {
            print_shutdown(&link.shutdown());
        }
    }
}

pub fn run(args: &TrialArgs, scenario: &Scenario) -> anyhow::Result<()> {
    if args.save.is_some() || args.spawn {
        bail!("--save and --spawn record simulated trials; a real run reports with --json");
    }
    let setup = RealSetup::new(&scenario.drilling(), scenario.real()?)?;
    let real = setup.config();
    if PerceptionChoice::resolve(args.perception, scenario) != PerceptionKind::Network {
        bail!(
            "the oracle reads the simulator's ground truth; the real backend needs the network estimator"
        );
    }
    let p = &scenario.planner;
    let mut network = open_network(scenario, args.model.as_deref())?;
    let mut camera = setup.open_camera()?;
    let frame = camera.capture().context("the camera gave no frame")?;
    let frame_size = (frame.width, frame.height);
    let first_reading = network
        .estimate(&Observation {
            time_s: 0.0,
            frame: Some(frame),
            drilling_frame: setup.drilling_frame(),
            force: Vec::new(),
        })
        .context("the network cannot read the camera's frame")?
        .completion;
    let name = setup.controller_name();
    let mut guard = LinkGuard(Some(
        setup
            .connect()
            .with_context(|| format!("b-CAP session with {name}"))?,
    ));
    eprintln!("connected to the controller at {name}");
    let q = guard.link().joints().context("cannot read the joints")?;
    let from_start_mm = setup.distance_from_start(&q)? * 1e3;
    eprintln!(
        "joints {:.2?}°; the burr is {from_start_mm:.2} mm from the start of the path; camera {}x{}; the network reads a mean completion of {:.2}",
        q.map(f64::to_degrees),
        frame_size.0,
        frame_size.1,
        first_reading.iter().sum::<f64>() / first_reading.len() as f64
    );
    if !args.arm {
        drop(guard);
        println!("not armed: no motion command was sent. Run with --arm to drill.");
        return Ok(());
    }
    setup.check_at_start(&q)?;
    confirm(args, real)?;
    let interrupted = crate::interrupt::flag(
        "stopping: holding the arm, leaving slave mode, motor off …",
        false,
    )?;
    // Perception gets its own thread (the camera and the network), started and read once
    // before slave mode: the loop never waits on either (docs/hardware.md, "Timing").
    let epoch = Instant::now();
    let staleness_s = real.estimate_staleness_ms * 1e-3;
    let mut perception = AsyncEstimator::start(
        camera,
        Box::new(network),
        setup.drilling_frame(),
        RealPlatform::clock_from(epoch),
        staleness_s,
    );
    perception
        .wait_first(Duration::from_secs_f64(
            FIRST_ESTIMATE_WITHIN_S.max(staleness_s),
        ))
        .context("perception's worker")?;
    // The force/torque sensor, biased with the arm still at the start.
    let force = match setup.connect_force_sensor(RealPlatform::clock_from(epoch)) {
        Some(client) => {
            let mut client = client.context("the force/torque sensor")?;
            std::thread::sleep(Duration::from_millis(100));
            let first = client.take().context("the force/torque sensor")?;
            if first.is_empty() {
                bail!("the force/torque sensor sent no record within 100 ms of the start");
            }
            eprintln!(
                "force/torque sensor streaming ({} records in 100 ms)",
                first.len()
            );
            Some(client)
        }
        None => None,
    };
    guard
        .link()
        .engage(real.ext_speed_percent as f32)
        .context("cannot enter slave mode")?;
    let parts = setup.parts().clone();
    let arm = match CobottaArm::start(
        guard.hand_over(),
        setup.envelope().clone(),
        parts.controller.velocity_bounds(),
        setup.cycle_config(),
    ) {
        Ok(arm) => arm,
        Err((e, shutdown)) => {
            print_shutdown(&shutdown);
            return Err(e).context("cannot start the slave-mode cycle");
        }
    };
    eprintln!("armed: drilling (Ctrl-C stops)");
    let mut platform =
        RealPlatform::starting_at(epoch, arm, None, setup.drilling_frame(), interrupted);
    if let Some(client) = force {
        platform = platform.with_force(Box::new(client));
    }
    // The loop's thread (this one) under SCHED_FIFO, after the perception worker was spawned
    // (which must not inherit it).
    let realtime = trepan_hw::realtime::raise_current_thread(trepan_hw::realtime::LOOP_PRIORITY);
    if let Err(why) = &realtime {
        eprintln!("warning: the control loop runs without real-time scheduling: {why}");
    }
    let loop_start_s = epoch.elapsed().as_secs_f64();
    let points = p.n_points;
    let report = DrillingSession::new(parts, &mut perception).run(&mut platform);
    let period = platform.period_stats();
    let (shutdown, stats, fault) = platform.into_arm().finish();
    let estimates = perception.published();
    drop(perception);
    print_shutdown(&shutdown);
    let end = match &report.end {
        SessionEnd::StopRule => "stop rule".to_owned(),
        SessionEnd::Timeout => "time limit".to_owned(),
        SessionEnd::Halted(why) => format!("halted: {why}"),
        SessionEnd::Error(e) => format!("error: {}", chain(e)),
    };
    let completed = report
        .completion
        .iter()
        .filter(|&&c| c >= REPORTED_COMPLETION)
        .count();
    let out = RealReport {
        controller: name,
        armed: true,
        end,
        drilling_time_s: report.drilling_time_s - loop_start_s,
        completed_points: completed,
        points,
        slv_moves: stats.slv_moves,
        cycles: stats.cycles,
        watchdog_holds: stats.watchdog_holds,
        buf_full: stats.buf_full,
        overruns: stats.overruns,
        loop_period: period.map(LoopPeriod::from),
        loop_realtime: realtime.is_ok(),
        cycle_realtime: stats.realtime,
        estimates,
        fault: fault.as_deref().map(|f| chain(f)),
        shutdown: shutdown
            .steps
            .iter()
            .map(|(step, result)| ShutdownStep {
                step: step.clone(),
                error: result.clone().err(),
            })
            .collect(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        if let Some(lp) = &out.loop_period {
            println!(
                "loop period {:.1} ms: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} ticks, {} overruns; {} estimates",
                lp.period_ms, lp.p50_ms, lp.p99_ms, lp.max_ms, lp.ticks, lp.overruns, estimates
            );
        }
        println!(
            "real run on {}: {} after {:.1} s; {}/{} points at ≥ {:.0} % completion; {} slvMove targets in {} cycles ({} watchdog holds, {} E_BUF_FULL, {} overruns)",
            out.controller,
            out.end,
            out.drilling_time_s,
            completed,
            points,
            REPORTED_COMPLETION * 100.0,
            stats.slv_moves,
            stats.cycles,
            stats.watchdog_holds,
            stats.buf_full,
            stats.overruns
        );
    }
    if let Some(fault) = fault {
        bail!("the arm stopped on a fault: {}", chain(&*fault));
    }
    if !shutdown.complete() {
        bail!("the shutdown sequence did not complete; check the controller");
    }
    match report.end {
        SessionEnd::StopRule => Ok(()),
        _ => bail!("the run ended before the stop rule ({})", out.end),
    }
}
