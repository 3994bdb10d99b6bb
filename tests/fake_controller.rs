//! The COBOTTA driver against the fake b-CAP controller: a whole session over UDP and TCP,
//! the command watchdog, and every injected fault (the arm holds, a typed error comes back,
//! nothing panics, the shutdown sequence is attempted). Every test here waits on the fake's
//! watchdogs and timeouts, so they sit in `timing` (scripts/test.sh runs it in a step of its own).

use std::thread::sleep;
use std::time::{Duration, Instant};

use trepan::scenario::Scenario;
use trepan_core::arm::Arm;
use trepan_hw::bcap::{BcapError, Client, ClientConfig, Hresult, Protocol};
use trepan_hw::cobotta::{CobottaArm, CobottaLink, DriverError, LinkConfig};
use trepan_hw::fake::{FakeConfig, FakeController, Fault, FaultRule};
use trepan_hw::real::RealSetup;

mod timing {
    use super::*;

    fn scenario() -> RealSetup {
        let s = Scenario::load(crate::root().join("scenarios/real-cobotta.toml")).unwrap();
        RealSetup::new(&s.drilling(), s.real().unwrap()).unwrap()
    }

    /// A fake with the arm at the scenario's start pose, on a free port.
    fn fake(s: &RealSetup) -> FakeController {
        let q = s.start_pose().unwrap();
        FakeController::start(FakeConfig {
            port: 0,
            q0_deg: q.map(f64::to_degrees),
            ..FakeConfig::default()
        })
        .unwrap()
    }

    fn engaged_arm(s: &RealSetup, fake: &FakeController, protocol: Protocol) -> CobottaArm {
        let client = Client::connect(
            fake.addr(),
            protocol,
            ClientConfig {
                timeout: Duration::from_millis(500),
                retries: 3,
                invoke_timeout: Duration::from_secs(5),
            },
        )
        .unwrap();
        let mut link = CobottaLink::open(
            client,
            &LinkConfig {
                controller_watchdog_ms: 400,
                invoke_timeout_ms: 180_000,
                ext_speed_percent: 20.0,
                settle: Duration::ZERO,
            },
        )
        .unwrap();
        link.engage(20.0).unwrap();
        let chain = trepan_core::kinematics::SerialChain::cvr038();
        CobottaArm::start(
            link,
            s.envelope().clone(),
            &chain.velocity_limits(),
            s.cycle_config(),
        )
        .map_err(|(e, _)| e)
        .unwrap()
    }

    use trepan_hw::cobotta::SHUTDOWN_CALLS as SHUTDOWN;

    fn whole_session(protocol: Protocol) {
        let s = scenario();
        let fake = fake(&s);
        let q0 = fake.stats().q_deg;
        let mut arm = engaged_arm(&s, &fake, protocol);
        // Joint 1 at 0.02 rad/s, commanded every 20 ms for 0.4 s: 8 mrad.
        let started = Instant::now();
        while started.elapsed() < Duration::from_millis(400) {
            arm.command(&[0.02, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
            sleep(Duration::from_millis(20));
        }
        let moved_deg = fake.stats().q_deg[0] - q0[0];
        assert!(
            (moved_deg - 0.4 * 0.02f64.to_degrees()).abs() < 0.15,
            "joint 1 moved {moved_deg}°"
        );
        // No fresh command: the watchdog holds the arm within the 100 ms deadline.
        sleep(Duration::from_millis(150));
        let held = fake.stats().q_deg;
        let moves = fake.stats().count("slvMove");
        sleep(Duration::from_millis(150));
        let later = fake.stats();
        assert_eq!(later.q_deg, held, "held still");
        assert!(
            later.count("slvMove") > moves + 5,
            "targets keep coming while held"
        );
        assert!((arm.joint_positions()[0].to_degrees() - held[0]).abs() < 1e-9);
        let (report, stats, fault) = arm.finish();
        assert!(fault.is_none(), "{fault:?}");
        assert!(report.complete(), "{report:?}");
        assert_eq!(stats.watchdog_holds, 1);
        let fake = fake.stop();
        assert_eq!(fake.count("slvMove"), stats.slv_moves);
        // 0.7 s at 8 ms: ~87 cycles; allow a loaded machine to lose some.
        assert!(stats.slv_moves > 50, "{stats:?}");
        let seq = &fake.sequence;
        let head: Vec<&str> = seq.iter().take(7).map(String::as_str).collect();
        assert_eq!(
            head,
            [
                "ServiceStart",
                "Controller_Connect",
                "Controller_GetRobot",
                "TakeArm",
                "Motor",
                "ExtSpeed",
                "slvChangeMode"
            ]
        );
        // CurJnt once before the cycle, then slvMove only, then the shutdown in order.
        let tail: Vec<&str> = seq[seq.len() - 7..].iter().map(String::as_str).collect();
        assert_eq!(tail, SHUTDOWN);
        assert_eq!(fake.watchdog_ms, Some(400));
        assert_eq!(fake.ext_speed, Some([1.0, 1.0, 1.0]));
        assert!(!fake.motor_on && fake.mode == 0 && !fake.arm_taken);
    }

    #[test]
    fn whole_session_over_udp() {
        whole_session(Protocol::Udp);
    }

    #[test]
    fn whole_session_over_tcp() {
        whole_session(Protocol::Tcp);
    }

    /// Runs ~15 cycles, injects `fault` on slvMove from call `after`, and waits for the driver.
    type FaultResult = (Option<String>, u64, u64, Vec<String>, bool);

    fn with_fault(protocol: Protocol, rule: &str) -> FaultResult {
        let s = scenario();
        let fake = fake(&s);
        let rule: FaultRule = rule.parse().unwrap();
        fake.inject(rule);
        let mut arm = engaged_arm(&s, &fake, protocol);
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline && arm.shut_down().is_none() {
            let _ = arm.command(&[0.01, 0.0, 0.0, 0.0, 0.0, 0.0]);
            sleep(Duration::from_millis(10));
        }
        let at_fault = fake.stats().count("slvMove");
        // Held: no slvMove after the fault, whatever the loop still commands.
        for _ in 0..10 {
            let refused = arm.command(&[0.01, 0.0, 0.0, 0.0, 0.0, 0.0]);
            if let Some(fault) = arm.fault() {
                // The arm's own error, naming the fault that stopped it.
                match refused {
                    Err(trepan_core::arm::ArmError::Link(m)) => {
                        assert!(m.starts_with(&fault.to_string()), "{m} vs {fault}")
                    }
                    other => panic!("a held arm took a command: {other:?}"),
                }
            }
            sleep(Duration::from_millis(10));
        }
        let stats = fake.stats();
        let (report, _, fault) = arm.finish();
        let shutdown_seen: Vec<String> = stats
            .sequence
            .iter()
            .skip_while(|c| *c != "slvMove")
            .filter(|c| *c != "slvMove")
            .cloned()
            .collect();
        (
            fault.map(|f| format!("{f:?} / {f}")),
            at_fault,
            stats.count("slvMove"),
            shutdown_seen,
            report.complete(),
        )
    }

    #[test]
    fn every_fault_holds_the_arm_with_a_typed_error_and_shuts_down() {
        // (transport, rule, expected error, shutdown reaches the controller)
        let cases: &[(Protocol, &str, &str, bool)] = &[
            (Protocol::Udp, "slvMove@10:drop", "Timeout", true),
            (Protocol::Udp, "slvMove@10:delay=250*1", "Timeout", true),
            (Protocol::Udp, "slvMove@10:garbage", "Malformed", true),
            (Protocol::Udp, "slvMove@10:disconnect", "Timeout", false),
            (Protocol::Udp, "slvMove@10:buf_full", "BufferFull", true),
            (Protocol::Udp, "slvMove@10:error=0x80004005", "E_FAIL", true),
            (
                Protocol::Udp,
                "slvMove@10:executing=20/10*1",
                "StillExecuting",
                true,
            ),
            (Protocol::Tcp, "slvMove@10:delay=250*1", "Timeout", true),
            (Protocol::Tcp, "slvMove@10:garbage", "Malformed", false),
            (
                Protocol::Tcp,
                "slvMove@10:disconnect",
                "Disconnected",
                false,
            ),
            (
                Protocol::Tcp,
                "slvMove@10:error=0x83201483",
                "BufferFull",
                true,
            ),
        ];
        let mut table = String::from(
            "| transport | fault | error | slvMove at fault → end | shutdown seen by the controller |\n|---|---|---|---|---|\n",
        );
        for &(protocol, rule, expected, reaches) in cases {
            let (fault, at_fault, total, seen, complete) = with_fault(protocol, rule);
            let fault = fault.unwrap_or_else(|| panic!("{rule}: no fault reported"));
            assert!(fault.contains(expected), "{rule}: {fault}");
            assert!(
                at_fault >= 10,
                "{rule}: fault before it was injected ({at_fault})"
            );
            assert_eq!(total, at_fault, "{rule}: slvMove sent after the fault");
            if reaches {
                assert_eq!(seen, SHUTDOWN, "{rule}");
                assert!(complete, "{rule}");
            } else {
                assert!(
                    !complete,
                    "{rule}: a dead link cannot complete the shutdown"
                );
            }
            let message = fault.split_once(" / ").map_or(fault.as_str(), |(_, m)| m);
            table.push_str(&format!(
                "| {protocol:?} | `{rule}` | {message} | {at_fault} → {total} | {} |\n",
                if seen.is_empty() {
                    "none: the link is dead; every step was tried and failed".to_owned()
                } else {
                    seen.join(", ")
                }
            ));
        }
        eprintln!("{table}");
    }

    #[test]
    fn transient_faults_are_ridden_out() {
        for rule in [
            // One lost reply: the UDP retry is answered from the cache, not executed twice.
            "slvMove@10:drop*1",
            // A full buffer for two cycles (DENSO: non-fatal).
            "slvMove@10:buf_full*2",
            // A short interim stream.
            "slvMove@10:executing=3/2*1",
        ] {
            let s = scenario();
            let fake = fake(&s);
            fake.inject(rule.parse().unwrap());
            let arm = engaged_arm(&s, &fake, Protocol::Udp);
            sleep(Duration::from_millis(400));
            assert!(arm.fault().is_none(), "{rule}: {:?}", arm.fault());
            let (report, stats, _) = arm.finish();
            assert!(report.complete(), "{rule}");
            let f = fake.stop();
            assert!(f.faults_applied >= 1, "{rule}: fault never applied");
            assert!(stats.slv_moves > 20, "{rule}: {stats:?}");
            // The fake ran each call once: every target the driver counts as taken, and each one
            // refused with E_BUF_FULL (which the driver sends again as a new call). The lost
            // reply's retry was answered from the fake's cache, not run a second time.
            assert_eq!(
                f.count("slvMove"),
                stats.slv_moves + stats.buf_full,
                "{rule}: {stats:?}"
            );
        }
    }

    #[test]
    fn client_errors_are_typed() {
        let fake = FakeController::start(FakeConfig {
            port: 0,
            ..FakeConfig::default()
        })
        .unwrap();
        let mut client =
            Client::connect(fake.addr(), Protocol::Udp, ClientConfig::default()).unwrap();
        client.service_start("").unwrap();
        // A wrong provider and an unknown handle are refused by the controller.
        match client.controller_connect("", "caoProv.Other", "", "") {
            Err(BcapError::Remote { hresult, .. }) => assert_eq!(hresult, Hresult::E_INVALIDARG),
            other => panic!("{other:?}"),
        }
        match client.controller_get_robot(99, "", "") {
            Err(BcapError::Remote { hresult, .. }) => assert_eq!(hresult, Hresult::E_HANDLE),
            other => panic!("{other:?}"),
        }
        // slvMove outside slave mode fails; its error names the call.
        let h = client
            .controller_connect("", "caoProv.DENSO.VRC", "localhost", "")
            .unwrap();
        let r = client.controller_get_robot(h, "", "").unwrap();
        let e = client
            .robot_execute(
                r,
                "slvMove",
                trepan_hw::bcap::Variant::Array(trepan_hw::bcap::Array::R8(vec![0.0; 8])),
            )
            .unwrap_err();
        assert!(
            e.to_string().contains("Robot_Execute(slvMove)") && e.to_string().contains("E_FAIL"),
            "{e}"
        );
        drop(fake);
        // Nobody listening: a timeout or a refused port, never a hang or a panic.
        let mut lone = Client::connect(
            "127.0.0.1:9".parse().unwrap(),
            Protocol::Udp,
            ClientConfig {
                timeout: Duration::from_millis(50),
                retries: 2,
                invoke_timeout: Duration::from_secs(1),
            },
        )
        .unwrap();
        assert!(matches!(
            lone.service_start(""),
            Err(BcapError::Timeout { attempts: 2, .. } | BcapError::Disconnected { .. })
        ));
        assert!(matches!(
            Client::connect(
                "127.0.0.1:9".parse().unwrap(),
                Protocol::Tcp,
                ClientConfig::default()
            ),
            Err(BcapError::Connect { .. })
        ));
        let _ = DriverError::BufferFull { streak: 0 };
        let _ = Fault::Drop;
    }

    /// An engaged link (slave mode, no cycle thread) to a fake with `config`, and the start pose.
    fn engaged_link(
        s: &RealSetup,
        config: FakeConfig,
        watchdog_ms: u64,
    ) -> (FakeController, CobottaLink, [f64; 6]) {
        let q = s.start_pose().unwrap();
        let fake = FakeController::start(FakeConfig {
            port: 0,
            q0_deg: q.map(f64::to_degrees),
            ..config
        })
        .unwrap();
        let client = Client::connect(fake.addr(), Protocol::Udp, ClientConfig::default()).unwrap();
        let mut link = CobottaLink::open(
            client,
            &LinkConfig {
                controller_watchdog_ms: watchdog_ms,
                invoke_timeout_ms: 180_000,
                ext_speed_percent: 20.0,
                settle: Duration::ZERO,
            },
        )
        .unwrap();
        link.engage(20.0).unwrap();
        (fake, link, q)
    }

    #[test]
    fn the_controller_watchdog_stops_the_arm_and_slave_mode_waits_to_be_entered_again() {
        let s = scenario();
        let (fake, mut link, q) = engaged_link(&s, FakeConfig::default(), 100);
        assert!(link.slv_move(&q).is_ok());
        // Silence past the 100 ms watchdog: the controller stops the arm and leaves slave mode.
        sleep(Duration::from_millis(150));
        match link.slv_move(&q) {
            Err(DriverError::Bcap(BcapError::Remote { hresult, .. })) => {
                assert_eq!(hresult, Hresult::E_FAIL)
            }
            other => panic!("slvMove after the watchdog: {other:?}"),
        }
        let st = fake.stats();
        assert_eq!(st.watchdog_stops, 1);
        assert_eq!(st.mode, 0, "slave mode ended");
        assert!(st.motor_on, "the motor stays on");
        // Entered again, slave mode takes targets.
        link.engage(20.0).unwrap();
        assert!(link.slv_move(&q).is_ok());
        assert!(link.shutdown().complete());
        assert_eq!(fake.stop().watchdog_stops, 1);
    }

    #[test]
    fn the_drivers_cycle_keeps_the_watchdog_fed_while_the_loop_stalls() {
        // A loop that stops commanding for longer than the controller's 400 ms watchdog: the
        // driver's own cycle holds the arm (its command deadline) and keeps sending targets, so
        // the controller's watchdog never fires.
        let s = scenario();
        let fake = fake(&s);
        let mut arm = engaged_arm(&s, &fake, Protocol::Udp);
        arm.command(&[0.002, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        sleep(Duration::from_millis(600));
        let stats = arm.stats();
        assert!(stats.watchdog_holds > 0, "{stats:?}");
        let seen = fake.stats();
        assert_eq!(seen.watchdog_stops, 0);
        assert_eq!(seen.mode, 0x102, "still in slave mode");
        let (shutdown, _, fault) = arm.finish();
        assert!(fault.is_none() && shutdown.complete());
    }

    #[test]
    fn a_lagging_servo_reaches_its_target_and_the_driver_reads_where_it_is() {
        let s = scenario();
        let (fake, mut link, q) = engaged_link(
            &s,
            FakeConfig {
                servo_time_constant_ms: 30.0,
                ..FakeConfig::default()
            },
            400,
        );
        let mut target = q;
        target[0] += 1f64.to_radians();
        // The first reply, at once: the joint has barely started toward a target 1° away.
        let first = link.slv_move(&target).unwrap().unwrap();
        assert!((first[0] - q[0]).to_degrees().abs() < 0.2, "{first:?}");
        // Held for ten time constants (every 8 ms, as the cycle would), it gets there.
        let mut last = first;
        let start = Instant::now();
        let mut readings = Vec::new();
        while start.elapsed() < Duration::from_millis(300) {
            sleep(Duration::from_millis(8));
            last = link.slv_move(&target).unwrap().unwrap();
            readings.push(last[0]);
        }
        assert!((last[0] - target[0]).to_degrees().abs() < 0.01, "{last:?}");
        // Monotone approach: a first-order lag does not overshoot.
        assert!(readings.windows(2).all(|w| w[1] >= w[0] - 1e-12));
        assert!(readings.iter().all(|&x| x <= target[0] + 1e-9));
        // A target outside the joint range is refused, not clamped.
        let mut outside = target;
        outside[2] = 200f64.to_radians();
        assert!(matches!(
            link.slv_move(&outside),
            Err(DriverError::Bcap(BcapError::Remote {
                hresult: Hresult::E_INVALIDARG,
                ..
            }))
        ));
        assert!(link.shutdown().complete());
        drop(fake);
    }
}
