//! The whole real loop in real time against the fake controller (its servo lagging 24 ms) and
//! the fake force/torque sensor, with perception on its own
//! thread ([`AsyncEstimator`]) and an estimator made slow on purpose: the loop keeps its
//! period, the arm's watchdog never holds, and an estimator that stalls past the staleness
//! limit halts the run with the arm held and the full shutdown.
//!
//! Its tests sit in `timing`, which scripts/test.sh runs in a step of its own, one test at a
//! time, so no other test competes for the CPUs while periods are timed.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use trepan::scenario::Scenario;
use trepan_core::force::Wrench;
use trepan_core::session::{
    AsyncEstimator, CompletionEstimator, DrillingSession, Estimate, EstimatorError, Observation,
    PlatformError, SessionEnd, SessionError,
};
use trepan_hw::cobotta::{CobottaArm, SHUTDOWN_CALLS};
use trepan_hw::fake::{FakeConfig, FakeController, FakeStats, FaultRule};
use trepan_hw::netft::codec::Command;
use trepan_hw::netft::fake::{FakeNetFt, FakeNetFtConfig, FakeNetFtFaults, FakeNetFtStats};
use trepan_hw::netft::{NetFtClient, NetFtConfig};
use trepan_hw::real::{RealPlatform, RealSetup};
use trepan_hw::schedule::PeriodStats;

/// A reading every `delay`: each point's completion rises over `rise` from the first call;
/// once `stalled` is set, a call blocks until it is cleared.
struct SlowEstimator {
    points: usize,
    delay: Duration,
    rise: Duration,
    started: Option<Instant>,
    stalled: Arc<AtomicBool>,
}

impl CompletionEstimator for SlowEstimator {
    fn estimate(&mut self, observation: &Observation) -> Result<Estimate, EstimatorError> {
        assert!(observation.frame.is_some(), "the worker reads the camera");
        while self.stalled.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(self.delay);
        let started = *self.started.get_or_insert_with(Instant::now);
        let c = (started.elapsed().as_secs_f64() / self.rise.as_secs_f64()).min(1.0);
        Ok(Estimate::new(vec![c; self.points]))
    }
}

fn scenario(port: u16) -> Scenario {
    let root = crate::root();
    // The shipped scenario, pointed at the fake's port.
    let text = format!("extends = \"real-cobotta.toml\"\n[backend.real]\nport = {port}\n");
    let path = root.join("scenarios/real-cobotta-test.toml");
    Scenario::from_toml_str(&text, &path, &root.join("scenarios")).unwrap()
}

struct Run {
    end: SessionEnd,
    /// Platform time the session ran.
    loop_time_s: f64,
    period: PeriodStats,
    watchdog_holds: u64,
    shutdown_complete: bool,
    fake: FakeStats,
    /// Seconds from the stall to the end of the session (with a stall).
    halted_after_stall_s: Option<f64>,
    /// The largest joint step one slave cycle allows at the controller's speed bounds, degrees.
    step_bound_deg: f64,
    sensor: FakeNetFtStats,
    /// Shutdown steps attempted, and the driver's fault if one stopped it.
    shutdown_steps: usize,
    fault: Option<String>,
    /// Whether the loop's thread ran under SCHED_FIFO.
    realtime: bool,
}

/// One loop at a time: two timed loops on two CPUs would time each other.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs the loop with a reading every `delay`, stalling it `stall_after` into the run, with a
/// fake force/torque sensor streaming at 1 kHz (with `sensor_faults`).
fn run(delay: Duration, stall_after: Option<Duration>, sensor_faults: FakeNetFtFaults) -> Run {
    run_with(delay, stall_after, sensor_faults, &[], SERVO_LAG_MS)
}

/// The fake controller's servo lag in these runs, ms (three slave cycles; the COBOTTA's own
/// is not published).
const SERVO_LAG_MS: f64 = 24.0;

/// [`run`] with faults injected into the fake controller.
fn run_with(
    delay: Duration,
    stall_after: Option<Duration>,
    sensor_faults: FakeNetFtFaults,
    controller_faults: &[FaultRule],
    servo_lag_ms: f64,
) -> Run {
    let _alone = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let placeholder = scenario(5007);
    let setup = RealSetup::new(&placeholder.drilling(), placeholder.real().unwrap()).unwrap();
    let fake = FakeController::start(FakeConfig {
        port: 0,
        q0_deg: setup.start_pose().unwrap().map(f64::to_degrees),
        servo_time_constant_ms: servo_lag_ms,
        ..FakeConfig::default()
    })
    .unwrap();
    for rule in controller_faults {
        fake.inject(rule.clone());
    }
    let scenario = scenario(fake.addr().port());
    let setup = RealSetup::new(&scenario.drilling(), scenario.real().unwrap()).unwrap();
    let real = setup.config().clone();
    let stalled = Arc::new(AtomicBool::new(false));
    let epoch = Instant::now();
    let mut perception = AsyncEstimator::start(
        setup.open_camera().unwrap(),
        Box::new(SlowEstimator {
            points: scenario.planner.n_points,
            delay,
            rise: Duration::from_secs(8),
            started: None,
            stalled: Arc::clone(&stalled),
        }),
        setup.drilling_frame(),
        RealPlatform::clock_from(epoch),
        real.estimate_staleness_ms * 1e-3,
    );
    perception.wait_first(Duration::from_secs(10)).unwrap();
    let sensor = FakeNetFt::start(FakeNetFtConfig {
        port: 0,
        faults: sensor_faults,
        ..FakeNetFtConfig::default()
    })
    .unwrap();
    // The handpiece's weight on the sensor, which the client's bias takes out.
    sensor.set_load(Wrench::new(Vector3::new(0.0, 0.0, 0.6), Vector3::zeros()));
    let force = NetFtClient::connect(
        &NetFtConfig {
            addr: sensor.addr(),
            counts_per_n: 1e6,
            counts_per_n_m: 1e6,
            stale_after: Duration::from_millis(50),
            max_lost: 10,
        },
        RealPlatform::clock_from(epoch),
    )
    .unwrap();
    let mut link = setup.connect().unwrap();
    link.engage(real.ext_speed_percent as f32).unwrap();
    let parts = setup.parts().clone();
    let fastest = parts
        .controller
        .velocity_bounds()
        .iter()
        .fold(0.0_f64, |m, v| m.max(v.abs()));
    let step_bound_deg = (fastest * real.cycle_ms * 1e-3).to_degrees();
    let arm = CobottaArm::start(
        link,
        setup.envelope().clone(),
        parts.controller.velocity_bounds(),
        setup.cycle_config(),
    )
    .map_err(|(e, _)| e)
    .unwrap();
    let mut platform = RealPlatform::starting_at(
        epoch,
        arm,
        None,
        setup.drilling_frame(),
        Arc::new(AtomicBool::new(false)),
    )
    .with_force(Box::new(force));
    // The loop's thread under SCHED_FIFO where the privilege allows (as `trepan trial` does).
    let realtime = trepan_hw::realtime::raise_current_thread(trepan_hw::realtime::LOOP_PRIORITY);
    println!("loop thread real-time: {realtime:?}");
    let realtime = realtime.is_ok();
    let stall_at = stall_after.map(|after| Instant::now() + after);
    let staller = stall_at.map(|at| {
        let stalled = Arc::clone(&stalled);
        std::thread::spawn(move || {
            std::thread::sleep(at.saturating_duration_since(Instant::now()));
            stalled.store(true, Ordering::SeqCst);
        })
    });
    let report = DrillingSession::new(parts, &mut perception).run(&mut platform);
    let halted_after_stall_s = stall_at.map(|at| at.elapsed().as_secs_f64());
    let period = platform.period_stats().unwrap();
    let (shutdown, stats, fault) = platform.into_arm().finish();
    // Let a stalled worker go, so that dropping the estimator can join it.
    if let Some(s) = staller {
        s.join().unwrap();
    }
    stalled.store(false, Ordering::SeqCst);
    drop(perception);
    Run {
        end: report.end,
        loop_time_s: report.drilling_time_s,
        period,
        watchdog_holds: stats.watchdog_holds,
        shutdown_complete: shutdown.complete(),
        shutdown_steps: shutdown.steps.len(),
        fault: fault.map(|f| f.to_string()),
        fake: fake.stop(),
        sensor: sensor.stop(),
        halted_after_stall_s,
        step_bound_deg,
        realtime,
    }
}

/// The share of the CPU time the host stole (a virtual machine's `steal` in `/proc/stat`)
/// above which the p99 bound is not asserted. A judgement between what was measured here: 0.6 %
/// on a quiet host, and 20 % (one vCPU off for 6.7 ms of each 33 ms period on average, in
/// bursts) when the p99 reached 46 ms.
const MAX_STEAL_FOR_P99: f64 = 0.02;

/// The aggregate CPU times of `/proc/stat`'s first line, in clock ticks.
#[derive(Clone, Copy)]
struct HostCpu {
    total: u64,
    steal: u64,
}

impl HostCpu {
    /// None where there is no `/proc/stat` (not Linux) or it reads otherwise than expected.
    fn read() -> Option<HostCpu> {
        let stat = std::fs::read_to_string("/proc/stat").ok()?;
        let line = stat.lines().next()?.strip_prefix("cpu ")?;
        let fields: Vec<u64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .ok()?;
        // user nice system idle iowait irq softirq steal [guest guest_nice]; guest time is
        // already counted in user.
        let steal = *fields.get(7)?;
        Some(HostCpu {
            total: fields.iter().take(8).sum(),
            steal,
        })
    }

    fn steal_fraction_until(&self, later: &HostCpu) -> f64 {
        let total = later.total.saturating_sub(self.total).max(1);
        later.steal.saturating_sub(self.steal) as f64 / total as f64
    }
}

fn assert_shut_down(stats: &FakeStats) {
    let calls = &stats.sequence[stats.sequence.len() - SHUTDOWN_CALLS.len()..];
    assert_eq!(calls, SHUTDOWN_CALLS);
    assert!(!stats.motor_on && stats.mode == 0 && !stats.arm_taken);
}

/// Tests that measure time: `scripts/test.sh` runs them in a step of their own, so that the
/// batch tests do not share their two cores.
mod timing {
    use super::*;

    #[test]
    fn a_slow_estimator_off_the_loop_leaves_its_period_and_the_arm_alone() {
        let before = HostCpu::read();
        let r = run(Duration::from_millis(300), None, FakeNetFtFaults::default());
        let steal = before
            .zip(HostCpu::read())
            .map(|(a, b)| a.steal_fraction_until(&b));
        assert!(r.fault.is_none(), "{:?}", r.fault);
        assert!(matches!(r.end, SessionEnd::StopRule), "{:?}", r.end);
        let p = r.period;
        println!(
            "loop period {:.1} ms: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} ticks, {} overruns; largest slvMove step {:.4}°",
            p.period_s * 1e3,
            p.p50_s * 1e3,
            p.p99_s * 1e3,
            p.max_s * 1e3,
            p.ticks,
            p.overruns,
            r.fake.max_step_deg
        );
        assert!(p.ticks > 100, "{p:?}");
        // The acceptance bound, p99 within 10 % of the period, holds where the loop runs at
        // real-time priority on a host that gives this machine its CPUs (measured: p99 33.38 ms of
        // 33.33 beside a 2-job batch). On a shared virtual machine the host's steal of the CPUs
        // moves it (39–46 ms with 20 % of the CPU time stolen), which no priority inside the
        // machine can prevent: there the bound is asserted only with TREPAN_STRICT_TIMING=1. Always:
        // no overrun, the median on the period, no period twice as long.
        let strict = std::env::var("TREPAN_STRICT_TIMING").as_deref() == Ok("1")
            || (r.realtime && steal.is_some_and(|s| s < MAX_STEAL_FOR_P99));
        println!(
            "p99 bound {}: real-time {}, host steal {}",
            if strict { "asserted" } else { "not asserted" },
            r.realtime,
            steal.map_or("unknown".into(), |s| format!("{:.1} %", 100.0 * s))
        );
        if strict {
            assert!(p.p99_s <= 1.1 * p.period_s, "{p:?}");
        }
        assert_eq!(p.overruns, 0, "{p:?}");
        assert!(p.max_s < 2.0 * p.period_s, "{p:?}");
        assert!((p.p50_s - p.period_s).abs() <= 0.05 * p.period_s, "{p:?}");
        assert_eq!(r.watchdog_holds, 0, "the arm's command watchdog held it");
        // No jump: one cycle's step stays within what the joint speed bounds allow in a cycle.
        assert!(
            r.fake.max_step_deg <= r.step_bound_deg,
            "{} > {}",
            r.fake.max_step_deg,
            r.step_bound_deg
        );
        assert!(r.shutdown_complete);
        assert_shut_down(&r.fake);
        // The sensor streamed through the whole run, and was biased and stopped.
        assert!(r.sensor.sent > 5_000, "{:?}", r.sensor.sent);
        assert_eq!(
            r.sensor.requests,
            [Command::SetBias, Command::StartStreaming, Command::Stop]
        );
    }

    #[test]
    fn a_force_sensor_that_falls_silent_halts_the_run_and_shuts_down() {
        let r = run(
            Duration::from_millis(50),
            None,
            FakeNetFtFaults {
                silent_after: Some(3_000),
                ..FakeNetFtFaults::default()
            },
        );
        match &r.end {
            SessionEnd::Error(SessionError::Observe(PlatformError::Force(e))) => {
                assert!(e.to_string().contains("no record for"), "{e}");
            }
            other => panic!("expected the force sensor's failure, got {other:?}"),
        }
        assert_eq!(r.watchdog_holds, 0);
        assert!(r.shutdown_complete);
        assert_shut_down(&r.fake);
    }

    #[test]
    fn a_stalled_estimator_halts_the_run_holds_the_arm_and_shuts_down() {
        let r = run(
            Duration::from_millis(50),
            Some(Duration::from_secs(3)),
            FakeNetFtFaults::default(),
        );
        match &r.end {
            SessionEnd::Error(SessionError::Estimate(EstimatorError::Stale {
                age_s,
                limit_s,
                ..
            })) => {
                assert!(*age_s > *limit_s, "{age_s} {limit_s}");
            }
            other => panic!("expected a stale estimate, got {other:?}"),
        }
        // Stale once the last frame before the stall is older than 1.5 s, noticed at the next
        // reading of the mailbox (every 200 ms).
        let after = r.halted_after_stall_s.unwrap();
        assert!(
            (1.4..2.2).contains(&after),
            "halted {after:.2} s after the stall"
        );
        assert_eq!(r.watchdog_holds, 0);
        assert!(r.shutdown_complete);
        assert_shut_down(&r.fake);
    }

    /// Threads and open file descriptors of this process (Linux).
    fn threads_and_fds() -> (usize, usize) {
        let count = |dir: &str| std::fs::read_dir(dir).map_or(0, |d| d.count());
        (count("/proc/self/task"), count("/proc/self/fd"))
    }

    /// xorshift64*: the soak's faults reproduce from its seed.
    struct Draw(u64);

    impl Draw {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
    }

    /// The real loop against both fakes, session after session with random faults on both links,
    /// for `TREPAN_SOAK_S` seconds of loop time (default 1800): no panic, every session that a
    /// fault ends runs every shutdown step, and no thread or socket outlives its session.
    /// `scripts/long-tests.sh` runs it (about 35 min).
    #[test]
    #[ignore = "a 30-minute soak: scripts/long-tests.sh"]
    fn soak_with_random_faults_on_both_links() {
        let total_s: f64 = std::env::var("TREPAN_SOAK_S")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1800.0);
        let mut draw = Draw(0x7265_7061_6e5f_736f);
        let before = threads_and_fds();
        let (mut loop_s, mut sessions, mut completed, mut faulted, mut dead_links) =
            (0.0, 0, 0, 0, 0);
        let mut ends: std::collections::BTreeMap<String, u32> = Default::default();
        while loop_s < total_s {
            // Controller faults: transient ones the driver rides out, and now and then one that
            // ends the session.
            let at = 50 + draw.below(2000);
            let rule = match draw.below(8) {
                0 => format!("slvMove@{at}:drop*1"),
                1 => format!("slvMove@{at}:buf_full*2"),
                2 => format!("slvMove@{at}:executing=2/5*1"),
                3 => format!("slvMove@{at}:delay=30*1"),
                4 => format!("slvMove@{at}:disconnect"),
                5 => format!("slvMove@{at}:error=0x80004005*1"),
                6 => format!("slvMove@{at}:garbage*1"),
                _ => String::new(),
            };
            let rules: Vec<FaultRule> = if rule.is_empty() {
                Vec::new()
            } else {
                vec![rule.parse().unwrap()]
            };
            // Sensor faults: drops, swaps and repeats within the client's limits, and now and
            // then a fault status or silence.
            let record = 2_000 + draw.below(10_000) as u32;
            let sensor = FakeNetFtFaults {
                drop_every: [0, 0, 50, 200][draw.below(4) as usize],
                swap_every: [0, 0, 97, 301][draw.below(4) as usize],
                duplicate_every: [0, 0, 89][draw.below(3) as usize],
                bad_status_from: (draw.below(10) == 0).then_some(record),
                silent_after: (draw.below(10) == 0).then_some(record),
            };
            let stall =
                (draw.below(10) == 0).then(|| Duration::from_millis(1000 + draw.below(8000)));
            let lag = [0.0, SERVO_LAG_MS, 40.0][draw.below(3) as usize];
            let r = run_with(Duration::from_millis(100), stall, sensor, &rules, lag);
            sessions += 1;
            loop_s += r.loop_time_s;
            let kind = match &r.end {
                SessionEnd::StopRule => "stop rule",
                SessionEnd::Error(SessionError::Estimate(_)) => "estimate stale",
                SessionEnd::Error(SessionError::Observe(_)) => "force sensor",
                SessionEnd::Error(SessionError::Arm(_) | SessionError::Platform(_)) => "arm fault",
                SessionEnd::Error(_) => "other error",
                SessionEnd::Timeout => "timeout",
                SessionEnd::Halted(_) => "halted",
            };
            *ends.entry(kind.to_owned()).or_default() += 1;
            if matches!(r.end, SessionEnd::StopRule) {
                completed += 1;
            } else {
                faulted += 1;
            }
            // Every session ends with every shutdown step tried; the controller saw them all
            // unless its link was cut.
            assert_eq!(
                r.shutdown_steps,
                SHUTDOWN_CALLS.len(),
                "session {sessions} ({rule:?}, {sensor:?}): {:?}",
                r.end
            );
            if r.shutdown_complete {
                assert_shut_down(&r.fake);
            } else {
                // Only a dead link keeps the shutdown from the controller (its own watchdog then
                // stops the arm).
                let fault = r.fault.as_deref().unwrap_or_default();
                assert!(
                    fault.contains("no reply"),
                    "session {sessions} ({rule:?}): shutdown incomplete without a dead link: {fault:?} {:?}",
                    r.end
                );
                dead_links += 1;
            }
        }
        let after = threads_and_fds();
        println!(
            "soak: {sessions} sessions, {loop_s:.0} s of loop time; {completed} to the stop rule, {faulted} ended by a fault ({dead_links} with the link dead): {ends:?}; threads {} -> {}, fds {} -> {}",
            before.0, after.0, before.1, after.1
        );
        assert_eq!(after, before, "threads or sockets outlived their sessions");
    }
}
