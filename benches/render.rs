//! The simulated camera: one 300×300 frame with its labels (completion map, drill mask),
//! rendered, read back and unpacked, mid-drilling. Target: ≥ 60 frames per second on the
//! software driver. Skips with a printed reason where no graphics adapter exists at all,
//! unless one is required (`TREPAN_REQUIRE_ADAPTER`, as CI sets it).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use trepan::scenario::Scenario;
use trepan_core::session::{DrillingSession, OracleEstimator, Platform};
use trepan_sim::render::or_skip_without_adapter;
use trepan_sim::trial::Trial;

fn bench(c: &mut Criterion) {
    let scenario = Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper-egg.toml"
    ))
    .unwrap();
    let mut trial = Trial::new(&scenario.sim_scenario(), 1).unwrap();
    if or_skip_without_adapter(trial.attach_camera()).is_none() {
        return;
    }
    let (parts, mut platform) = trial.into_parts();
    println!(
        "adapter: {}",
        platform.camera().map(|c| c.adapter()).unwrap_or("none")
    );
    // Drill for 90 s so the groove is there to see.
    let mut oracle = OracleEstimator::new();
    let mut session = DrillingSession::new(parts, &mut oracle);
    while platform.time_s() < 90.0 {
        assert!(session.step(&mut platform).is_none());
    }
    let mut group = c.benchmark_group("render");
    group.throughput(Throughput::Elements(1));
    group.bench_function("frame_300x300_with_labels", |b| {
        b.iter(|| black_box(platform.render().unwrap()))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
