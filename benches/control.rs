//! One control tick: forward kinematics + Jacobian + the QP, for the CVR038 and its drill.
//! Target: ≤ 0.5 ms median (the b-CAP slave cycle is 8 ms).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use trepan_core::control::{Controller, ControllerConfig, HalfSpace, SolvePath, ToolGoal};
use trepan_core::kinematics::{SerialChain, poses};

fn bench(c: &mut Criterion) {
    let controller = Controller::new(
        SerialChain::cvr038(),
        ControllerConfig::default(),
        1.0 / 30.0,
    )
    .unwrap();
    let q = poses::radians(poses::HOME_DEG);
    let tip = controller.chain().forward(&q).unwrap().translation.vector;
    let down = -Vector3::z_axis();

    c.bench_function("kinematics/fk_and_jacobian", |b| {
        b.iter(|| controller.chain().jacobian(black_box(&q)).unwrap())
    });

    // The usual tick while drilling: a small error, no constraint active.
    let near = ToolGoal {
        position_m: tip + Vector3::new(20e-6, -10e-6, -5e-6),
        velocity_m_per_s: Vector3::new(0.0, 2e-3, 0.0),
        axis: down,
    };
    assert_eq!(
        controller.step(&q, &near, None).path,
        SolvePath::Unconstrained
    );
    c.bench_function("control/tick_unconstrained", |b| {
        b.iter(|| controller.step(black_box(&q), black_box(&near), None))
    });

    // A tick where the half-space is active: clarabel solves the QP.
    let plane = HalfSpace {
        point_m: tip - Vector3::new(0.0, 0.0, 1e-4),
        normal: Vector3::z_axis(),
    };
    let deep = ToolGoal::at_rest(tip - Vector3::new(0.0, 0.0, 3e-3), down);
    assert_eq!(controller.step(&q, &deep, Some(&plane)).path, SolvePath::Qp);
    c.bench_function("control/tick_qp_half_space", |b| {
        b.iter(|| controller.step(black_box(&q), black_box(&deep), Some(&plane)))
    });

    // Far from the target: joint velocity limits active.
    let far = ToolGoal::at_rest(tip + Vector3::new(0.05, 0.05, 0.0), down);
    assert_eq!(controller.step(&q, &far, None).path, SolvePath::Qp);
    c.bench_function("control/tick_qp_velocity_limits", |b| {
        b.iter(|| controller.step(black_box(&q), black_box(&far), None))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
