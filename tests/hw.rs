//! The real backend end to end against the fake b-CAP controller: `trepan trial` on
//! `scenarios/real-cobotta.toml` sends no motion unless armed, refuses to arm without the
//! address or away from the start, and armed runs the whole loop (replayed camera, network,
//! planner, controller, b-CAP) to the stop rule and shuts down in order.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use trepan::scenario::Scenario;
use trepan_hw::cobotta::SHUTDOWN_CALLS;
use trepan_hw::fake::{FakeConfig, FakeController, FakeStats};

use crate::{extending, root, stderr, stdout, trepan};

/// scenarios/real-cobotta.toml pointed at `port`, in `dir`.
fn scenario(dir: &Path, port: u16) -> PathBuf {
    let delta = format!("[backend.real]\nport = {port}\n");
    extending(dir, "real.toml", "real-cobotta.toml", &delta)
}

/// A fake controller on a free port with the arm at the scenario's start (or at HOME).
fn fake(at_start: bool) -> FakeController {
    let mut config = FakeConfig {
        port: 0,
        ..FakeConfig::default()
    };
    if at_start {
        let s = Scenario::load(root().join("scenarios/real-cobotta.toml")).unwrap();
        config.q0_deg = trepan_hw::real::RealSetup::new(&s.drilling(), s.real().unwrap())
            .unwrap()
            .start_pose()
            .unwrap()
            .map(f64::to_degrees);
    }
    FakeController::start(config).unwrap()
}

/// The controller's log ends with the whole shutdown, in order, and the arm is off.
fn assert_shut_down(stats: &FakeStats) {
    let calls = &stats.sequence[stats.sequence.len() - SHUTDOWN_CALLS.len()..];
    assert_eq!(calls, SHUTDOWN_CALLS);
    assert!(!stats.motor_on && stats.mode == 0 && !stats.arm_taken);
}

fn no_motion(stats: &FakeStats) {
    for command in ["slvMove", "TakeArm", "Motor", "slvChangeMode", "ExtSpeed"] {
        assert_eq!(
            stats.count(command),
            0,
            "{command} sent: {:?}",
            stats.sequence
        );
    }
}

#[test]
fn unarmed_run_connects_and_sends_no_motion() {
    let dir = tempfile::tempdir().unwrap();
    let fake = fake(true);
    let path = scenario(dir.path(), fake.addr().port());
    let out = trepan(&["trial", path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("not armed: no motion command was sent"),
        "{}",
        stdout(&out)
    );
    assert!(
        stderr(&out).contains("0.00 mm from the start"),
        "{}",
        stderr(&out)
    );
    let stats = fake.stop();
    no_motion(&stats);
    assert_eq!(
        stats.sequence,
        [
            "ServiceStart",
            "Controller_Connect",
            "Controller_GetRobot",
            "CurJnt",
            "Robot_Release",
            "Controller_Disconnect",
            "ServiceStop"
        ]
    );
}

#[test]
fn arming_needs_the_address_and_the_start_pose() {
    let dir = tempfile::tempdir().unwrap();
    let fake_at_start = fake(true);
    let path = scenario(dir.path(), fake_at_start.addr().port());
    let p = path.to_str().unwrap();
    // No terminal to ask on and no --confirm-address.
    let out = trepan(&["trial", p, "--arm"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("--confirm-address 127.0.0.1"),
        "{}",
        stderr(&out)
    );
    let out = trepan(&["trial", p, "--arm", "--confirm-address", "10.0.0.1"]);
    assert!(
        stderr(&out).contains("not the scenario's controller"),
        "{}",
        stderr(&out)
    );
    no_motion(&fake_at_start.stop());

    let fake_home = fake(false);
    let path = scenario(dir.path(), fake_home.addr().port());
    let out = trepan(&[
        "trial",
        path.to_str().unwrap(),
        "--arm",
        "--confirm-address",
        "127.0.0.1",
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("jog the drill"), "{}", stderr(&out));
    no_motion(&fake_home.stop());

    // The simulator refuses --arm; a real scenario without its table names the field.
    let sim = root().join("scenarios/paper-egg-oracle.toml");
    let out = trepan(&["trial", sim.to_str().unwrap(), "--arm"]);
    assert!(
        stderr(&out).contains("--arm is for the real backend"),
        "{}",
        stderr(&out)
    );
    let broken = extending(
        dir.path(),
        "broken.toml",
        "paper-egg.toml",
        "[backend]\nkind = \"real\"\n",
    );
    let out = trepan(&["check", broken.to_str().unwrap()]);
    assert!(stderr(&out).contains("backend.real"), "{}", stderr(&out));
}

/// Tests that measure time: `scripts/test.sh` runs them in a step of their own, so that the
/// batch tests do not share their two cores.
mod timing {
    use super::*;

    #[test]
    fn armed_run_drills_to_the_stop_rule_against_the_fake_controller() {
        let dir = tempfile::tempdir().unwrap();
        let fake = fake(true);
        let q0 = fake.stats().q_deg;
        let path = scenario(dir.path(), fake.addr().port());
        let out = trepan(&[
            "trial",
            path.to_str().unwrap(),
            "--arm",
            "--confirm-address",
            "127.0.0.1",
            "--json",
        ]);
        assert!(out.status.success(), "{}\n{}", stdout(&out), stderr(&out));
        let report: Value = serde_json::from_str(stdout(&out).trim()).unwrap();
        assert_eq!(report["end"], "stop rule", "{report}");
        assert!(report["fault"].is_null());
        let steps = report["shutdown"].as_array().unwrap();
        assert_eq!(steps.len(), SHUTDOWN_CALLS.len(), "{report}");
        assert!(steps.iter().all(|s| s["error"].is_null()), "{report}");
        assert!(
            report["completed_points"].as_u64().unwrap() >= 24,
            "{report}"
        );
        let slv_moves = report["slv_moves"].as_u64().unwrap();
        let stats = fake.stop();
        assert_eq!(stats.count("slvMove"), slv_moves);
        // About 15 s at 8 ms a target.
        assert!(slv_moves > 800, "{report}");
        assert!(stats.q_deg != q0, "the arm moved");
        assert_shut_down(&stats);
    }

    #[test]
    fn ctrl_c_holds_the_arm_and_shuts_down_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let fake = fake(true);
        let path = scenario(dir.path(), fake.addr().port());
        let child = Command::new(env!("CARGO_BIN_EXE_trepan"))
            .args([
                "trial",
                path.to_str().unwrap(),
                "--arm",
                "--confirm-address",
                "127.0.0.1",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Interrupt once the slave cycle is running, well before the stop rule.
        let started = Instant::now();
        while fake.stats().count("slvMove") < 100 {
            assert!(started.elapsed() < Duration::from_secs(60), "never armed");
            std::thread::sleep(Duration::from_millis(10));
        }
        let sent = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success());
        let out = child.wait_with_output().unwrap();
        assert!(!out.status.success(), "an interrupted run is not a success");
        assert!(
            stderr(&out).contains("stopped by the operator"),
            "{}",
            stderr(&out)
        );
        let stats = fake.stop();
        assert_shut_down(&stats);
    }
}
