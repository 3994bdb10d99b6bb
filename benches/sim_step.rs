//! The simulator's hot path: one control tick with the burr cutting (8 physics substeps with
//! material removal, plus the oracle, planner and controller), and a whole oracle trial of
//! the paper scenario, whose sim time over wall time is the real-time factor.

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use trepan_core::scenario::Scenario;
use trepan_core::session::{DrillingSession, OracleEstimator, Platform};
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
    let (planner, controller, mut platform, timing) =
        Trial::new(&scenario, 1).unwrap().into_parts();
    let mut oracle = OracleEstimator;
    let mut session = DrillingSession::new(planner, &controller, &mut oracle, timing);
    while platform.time_s() < 60.0 {
        assert!(session.step(&mut platform).is_none());
    }
    assert!(
        platform.stats().last.interference_m3 > 0.0,
        "the burr is cutting"
    );
    c.bench_function("sim/control_tick_in_contact", |b| {
        b.iter(|| black_box(session.step(&mut platform)))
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
