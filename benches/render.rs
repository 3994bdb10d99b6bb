//! The simulated camera: one 300×300 frame with its labels (completion map, drill mask),
//! rendered, read back and unpacked, mid-drilling. Target: ≥ 60 frames per second on the
//! software driver. Skips with a printed reason where no graphics adapter exists at all.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use trepan_core::scenario::Scenario;
use trepan_core::session::{OracleEstimator, Platform};
use trepan_sim::render::RenderError;
use trepan_sim::trial::{Trial, step_once};

fn bench(c: &mut Criterion) {
    let scenario = Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper-egg.toml"
    ))
    .unwrap();
    let mut trial = Trial::new(&scenario, 1).unwrap();
    match trial.attach_camera() {
        Ok(()) => {}
        Err(RenderError::NoAdapter(e)) => {
            println!("render bench skipped: no graphics adapter ({e})");
            return;
        }
        Err(e) => panic!("{e}"),
    }
    let (mut planner, controller, mut platform, _) = trial.into_parts();
    println!(
        "adapter: {}",
        platform.camera().map(|c| c.adapter()).unwrap_or("none")
    );
    // Drill for 90 s so the groove is there to see.
    let mut oracle = OracleEstimator;
    while platform.time_s() < 90.0 {
        step_once(&mut planner, &controller, &mut platform, &mut oracle).unwrap();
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
