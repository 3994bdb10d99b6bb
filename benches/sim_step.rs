//! The simulator's hot path: one control tick with the burr cutting (8 physics substeps with
//! material removal, plus the oracle, planner and controller), and a whole oracle trial of
//! the paper scenario, whose sim time over wall time is the real-time factor.
//!
//! The ticks timed are ticks of a session that is drilling the nominal egg, upright and
//! centred, so that the whole circle is cut from the first lap (a drawn egg's tilt leaves part
//! of its circle untouched for minutes): each run of them starts from a fresh trial drilled for
//! 60 s, and stops 40 s later, before the stop rule holds; the bench asserts that no timed
//! tick ended the session and that the burr was in the shell at most of them.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use trepan::scenario::Scenario;
use trepan_core::session::{DrillingSession, OracleEstimator, Platform};
use trepan_sim::egg::EggParams;
use trepan_sim::platform::SimPlatform;
use trepan_sim::trial::Trial;

/// Sim time drilled before ticks are timed: the burr is in its groove by then.
const LEAD_IN_S: f64 = 60.0;
/// Sim time after the lead-in during which ticks are timed.
const WINDOW_S: f64 = 40.0;

fn paper() -> Scenario {
    Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper-egg.toml"
    ))
    .unwrap()
}

/// The nominal egg in the paper scenario, drilled with the oracle for [`LEAD_IN_S`].
fn drilling(scenario: &Scenario) -> (DrillingSession<'static>, SimPlatform) {
    let (parts, mut platform) = Trial::with_egg(&scenario.sim_scenario(), 1, EggParams::nominal())
        .unwrap()
        .into_parts();
    let oracle: &'static mut OracleEstimator = Box::leak(Box::new(OracleEstimator::new()));
    let mut session = DrillingSession::new(parts, oracle);
    while platform.time_s() < LEAD_IN_S {
        assert!(session.step(&mut platform).is_none());
    }
    (session, platform)
}

fn bench(c: &mut Criterion) {
    let scenario = paper();

    let (mut session, mut platform) = drilling(&scenario);
    let (mut timed, mut cutting, mut ended) = (0u64, 0u64, 0u64);
    c.bench_function("sim/control_tick_in_contact", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                if platform.time_s() >= LEAD_IN_S + WINDOW_S {
                    (session, platform) = drilling(&scenario);
                }
                let period = session.planner().params().period_s;
                let room = ((LEAD_IN_S + WINDOW_S - platform.time_s()) / period).ceil() as u64;
                let n = left.min(room.max(1));
                let started = Instant::now();
                for _ in 0..n {
                    ended += u64::from(black_box(session.step(&mut platform)).is_some());
                    cutting += u64::from(platform.stats().last.interference_m3 > 0.0);
                }
                total += started.elapsed();
                timed += n;
                left -= n;
            }
            total
        })
    });
    assert_eq!(ended, 0, "a timed tick ended the session");
    let fraction = cutting as f64 / timed as f64;
    println!(
        "ticks timed: {timed}, with the burr in the shell: {:.0} %",
        100.0 * fraction
    );
    assert!(
        fraction >= 0.7,
        "the burr cut at only {:.0} % of the timed ticks",
        100.0 * fraction
    );

    let mut group = c.benchmark_group("sim/whole_trial");
    group.sample_size(10);
    let mut factors = Vec::new();
    group.bench_function("paper_oracle_seed1", |b| {
        b.iter(|| {
            let started = Instant::now();
            let trial = Trial::new(&scenario.sim_scenario(), 1).unwrap();
            let report = trial
                .run("oracle", &mut OracleEstimator::new(), Vec::new())
                .0;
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
