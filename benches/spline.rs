//! Building and evaluating the closed splines: the planner rebuilds the spline every control
//! tick and evaluates it once per tick (the target) and many times for plots and recordings.

use std::f64::consts::TAU;
use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use trepan_core::spline::{ClosedSpline, SplineKind};

const EVALUATIONS: usize = 10_000;

fn depths(n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    (0..n)
        .map(|_| -300e-6 * rng.random_range(0.0..1.0))
        .collect()
}

fn bench(c: &mut Criterion) {
    let angles: Vec<f64> = (0..EVALUATIONS)
        .map(|k| TAU * k as f64 / EVALUATIONS as f64)
        .collect();
    for kind in [SplineKind::Constrained, SplineKind::PeriodicCubic] {
        let name = format!("{kind:?}");
        let z = depths(30);

        let mut group = c.benchmark_group(format!("spline/{name}/n30"));
        group.bench_function("build", |b| {
            b.iter(|| ClosedSpline::new(kind, black_box(&z)).unwrap())
        });
        let mut spline = ClosedSpline::new(kind, &z).unwrap();
        group.bench_function("rebuild_in_place", |b| {
            b.iter(|| spline.rebuild(black_box(&z)).unwrap())
        });
        // The acceptance figure: build for n = 30, then evaluate 10,000 points; divide the time
        // by 10,000 for ns per evaluation.
        group.throughput(Throughput::Elements(EVALUATIONS as u64));
        group.bench_function(BenchmarkId::new("build_and_eval", EVALUATIONS), |b| {
            b.iter(|| {
                let s = ClosedSpline::new(kind, black_box(&z)).unwrap();
                angles.iter().map(|&a| s.eval(a)).sum::<f64>()
            })
        });
        group.bench_function(BenchmarkId::new("eval_with_slope", EVALUATIONS), |b| {
            let s = ClosedSpline::new(kind, &z).unwrap();
            b.iter(|| {
                angles
                    .iter()
                    .map(|&a| s.eval_with_slope(black_box(a)).1)
                    .sum::<f64>()
            })
        });
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
