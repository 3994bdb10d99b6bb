//! The simulator's hot path: one control tick with the burr cutting (8 physics substeps with
//! material removal, plus the oracle, planner and controller), and a whole oracle trial of
//! the paper scenario, whose sim time over wall time is the real-time factor.

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use trepan_core::control::ToolGoal;
use trepan_core::scenario::Scenario;
use trepan_core::session::{CompletionEstimator, OracleEstimator, Platform};
use trepan_sim::trial::Trial;

fn paper() -> Scenario {
    Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper-egg.toml"
    ))
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let scenario = paper();

    // Drill for 60 s of sim time so the burr is in its groove, cutting; then time ticks.
    let (mut planner, controller, mut platform, _) = Trial::new(&scenario, 1).unwrap().into_parts();
    let frame = platform.drilling_frame();
    let period = planner.params().period_s;
    let mut oracle = OracleEstimator;
    let mut tick = |planner: &mut trepan_core::planner::Planner,
                    platform: &mut trepan_sim::platform::SimPlatform| {
        let observation = platform.observe().unwrap();
        planner
            .observe(&oracle.estimate(&observation).unwrap())
            .unwrap();
        let goal = ToolGoal::from_target(&frame, &planner.target());
        let out = controller.step(&platform.arm().joint_positions(), &goal, None);
        platform.arm_mut().command(&out.u).unwrap();
        platform.tick(period).unwrap();
        planner.tick();
    };
    while platform.time_s() < 60.0 {
        tick(&mut planner, &mut platform);
    }
    assert!(
        platform.stats().last.interference_m3 > 0.0,
        "the burr is cutting"
    );
    c.bench_function("sim/control_tick_in_contact", |b| {
        b.iter(|| tick(black_box(&mut planner), &mut platform))
    });

    let mut group = c.benchmark_group("sim/whole_trial");
    group.sample_size(10);
    let mut factors = Vec::new();
    group.bench_function("paper_oracle_seed1", |b| {
        b.iter(|| {
            let started = Instant::now();
            let trial = Trial::new(&scenario, 1).unwrap();
            let report = trial.run("oracle", &mut OracleEstimator, Vec::new()).0;
            factors.push(report.drilling_time_s / started.elapsed().as_secs_f64());
            report
        })
    });
    group.finish();
    if !factors.is_empty() {
        factors.sort_by(f64::total_cmp);
        println!(
            "real-time factor of a whole oracle trial (paper scenario, seed 1, one core): median {:.0}x",
            factors[factors.len() / 2]
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
