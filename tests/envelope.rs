//! The safety envelope over the simulated arm: the same guard as the real arm's, so a command
//! that would take the burr out of the box around the circle is stopped in a simulated trial.

use trepan::scenario::Scenario;
use trepan_core::arm::ArmError;
use trepan_core::envelope::{DEFAULT_WORKSPACE_MARGIN_M, SafetyViolation};
use trepan_core::session::Platform;
use trepan_sim::trial::Trial;

use crate::root;

#[test]
fn a_sideways_excursion_in_the_simulator_is_stopped_by_the_envelope() {
    let scenario = Scenario::load(root().join("scenarios/paper-egg.toml")).unwrap();
    let period_s = 1.0 / scenario.planner.control_hz;
    let half_m = scenario.planner.radius_mm * 1e-3 + DEFAULT_WORKSPACE_MARGIN_M;
    let mut trial = Trial::new(&scenario.sim_scenario(), 1).unwrap();
    let platform = trial.platform_mut();
    let dof = platform.arm().dof();
    // The base joint at a tenth of its speed limit swings the burr sideways, a millimetre or
    // so a period, out of the box within a few dozen periods.
    let limit = trepan_core::kinematics::SerialChain::cvr038().velocity_limits()[0];
    let mut swing = vec![0.0; dof];
    swing[0] = 0.1 * limit;
    let mut refused = None;
    for _ in 0..1000 {
        if let Err(e) = platform.arm().command(&swing) {
            refused = Some(e);
            break;
        }
        platform.tick(period_s).unwrap();
    }
    let error = refused.expect("the envelope stops the swing");
    assert!(
        matches!(
            error,
            ArmError::Envelope(SafetyViolation::OutsideWorkspace { .. })
        ),
        "{error}"
    );
    let guarded = platform.guarded_arm();
    assert!(guarded.tripped().is_some());
    assert_eq!(
        guarded.inner().velocity(),
        vec![0.0; dof],
        "the arm was stopped"
    );
    // The refused command never ran: the burr is still in the box.
    let burr = guarded
        .envelope()
        .burr_in_frame(guarded.inner().joints())
        .unwrap();
    assert!(
        burr.x.abs() <= half_m && burr.y.abs() <= half_m,
        "burr at ({:.2}, {:.2}) mm, box ±{:.2} mm",
        burr.x * 1e3,
        burr.y * 1e3,
        half_m * 1e3
    );
    // Stopping is always allowed.
    platform.arm().command(&vec![0.0; dof]).unwrap();
}
