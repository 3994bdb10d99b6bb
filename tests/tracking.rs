//! The planner, the controller and the ideal arm in closed loop, without physics: the arm
//! follows the constrained spline of the paper scenario (R = 8 mm, 30 Hz).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use trepan::scenario::Scenario;
use trepan_core::arm::{Arm, VelocityArm};
use trepan_core::control::{Controller, ToolGoal};
use trepan_core::estimate::Estimate;
use trepan_core::kinematics::{SerialChain, poses};
use trepan_core::planner::{Planner, PlannerInput};

use crate::root;

/// Tracking errors (metres) over `laps` laps; the completion estimate is synthetic: point i
/// completes linearly over a time that differs from point to point, so the spline is uneven.
pub fn track(laps: u64) -> (Vec<f64>, Vec<u64>) {
    let scenario = Scenario::load(root().join("scenarios/paper-egg.toml")).unwrap();
    let params = scenario
        .planner
        .params(scenario.method.rules().unwrap())
        .unwrap();
    let mut planner = Planner::new(params, scenario.planner.start_z_m()).unwrap();
    let chain = SerialChain::cvr038();
    let controller =
        Controller::new(chain.clone(), scenario.controller.clone(), params.period_s).unwrap();
    // The drilling frame: centred under the drill at HOME_POSE, z up.
    let q0 = poses::radians(poses::HOME_DEG);
    let home_tip = chain.forward(&q0).unwrap().translation.vector;
    let frame = Isometry3::from_parts(
        Translation3::from(home_tip - Vector3::new(0.0, 0.0, scenario.planner.start_z_m())),
        UnitQuaternion::identity(),
    );
    // Start the arm on the path: move the home pose onto the first target.
    let mut arm = VelocityArm::new(&q0, controller.velocity_bounds());
    let first = ToolGoal::from_target(&frame, &planner.target());
    for _ in 0..300 {
        let out = controller.step(&arm.joint_positions(), &first, None);
        arm.command(&out.u).unwrap();
        arm.advance(params.period_s);
    }
    let n = params.n_points;
    let rates: Vec<f64> = (0..n)
        .map(|i| 1.0 / (20.0 + 60.0 * ((i * 7) % n) as f64 / n as f64))
        .collect();
    let (mut errors, mut lap_of) = (Vec::new(), Vec::new());
    while planner.target().lap < laps {
        let t = planner.time_s();
        let estimate: Vec<f64> = rates.iter().map(|r| (r * t).min(1.0)).collect();
        let estimate = Estimate::new(estimate);
        planner.take(PlannerInput::Estimate(&estimate)).unwrap();
        let goal = ToolGoal::from_target(&frame, &planner.target());
        let out = controller.step(&arm.joint_positions(), &goal, None);
        assert!(out.fault.is_none(), "{:?}", out.fault);
        arm.command(&out.u).unwrap();
        arm.advance(params.period_s);
        let target = planner.tick();
        let goal = ToolGoal::from_target(&frame, &target);
        let tip = chain
            .forward(&arm.joint_positions())
            .unwrap()
            .translation
            .vector;
        errors.push((tip - goal.position_m).norm());
        lap_of.push(target.lap);
    }
    (errors, lap_of)
}

#[test]
fn ideal_arm_tracks_the_constrained_spline_within_20_um_after_the_first_lap() {
    let (errors, lap_of) = track(3);
    let after: Vec<f64> = errors
        .iter()
        .zip(&lap_of)
        .filter(|(_, l)| **l >= 1)
        .map(|(e, _)| *e)
        .collect();
    assert!(after.len() > 1000);
    let max = after.iter().copied().fold(0.0, f64::max);
    let rms = (after.iter().map(|e| e * e).sum::<f64>() / after.len() as f64).sqrt();
    println!(
        "tracking after the first lap: max {:.3} µm, rms {:.3} µm over {} ticks",
        max * 1e6,
        rms * 1e6,
        after.len()
    );
    assert!(max <= 20e-6, "max tracking error {max} m");
}
