//! The trepan method's per-observation and per-window work (docs/design.md, "Methods"), to
//! set against the loop's period (33 ms at 30 Hz; an estimate every 200 ms at 5 Hz; a force
//! window every 0.84 s per pass, 240 contact readings a second):
//! - `method/trepan_fuse_30_points`: one observation of 30 points fused (image weighed against
//!   the force model's reading, the geometry, the holds) and taken by the planner;
//! - `method/trepan_fuse_30_points_median_9`: the same with `[method.reading] median_of` 9 (each
//!   point's median of its last 9 readings);
//! - `method/contact_reading`: one force sample through the tare, the window, the contact and
//!   the breakthrough detector;
//! - `force_model/window`: the shipped force model reading one pass's window (burn `flex`).

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use trepan_core::breakthrough::{BreakthroughDetector, BreakthroughParams};
use trepan_core::contact::{ContactParams, ThrustMonitor, ThrustReading};
use trepan_core::force::{ForceSample, Wrench};
use trepan_core::force_window::{BINS, PassWindow};
use trepan_core::method::MethodRules;
use trepan_core::planner::{Planner, PlannerInput, PlannerParams};
use trepan_core::session::{Estimate, ForceEstimate, ForceEstimator};
use trepan_core::spline::SplineKind;
use trepan_net::force_net::ForceNetEstimator;

const N: usize = 30;

fn planner(median_of: Option<usize>) -> Planner {
    let mut method = MethodRules::trepan();
    method.reading.median_of = median_of;
    let params = PlannerParams {
        n_points: N,
        radius_m: 8e-3,
        v0_m_per_s: 6e-6,
        period_s: 1.0 / 30.0,
        tangential_speed_m_per_s: 2e-3,
        interpolation: SplineKind::Constrained,
        tool_axis: -Vector3::z_axis(),
        method,
    };
    let mut planner = Planner::new(params, 0.0).unwrap();
    // Two laps of contact all round: the surface fitted, every point passed.
    for tick in 0..(2 * 25 * 30) {
        let target = planner.target();
        let reading = ThrustReading {
            time_s: tick as f64 / 30.0,
            thrust_n: 0.05,
            force_n: 0.06,
            in_contact: (tick / 10) % 2 == 0,
        };
        let thrust = PlannerInput::Thrust {
            angle_rad: target.angle_rad,
            z_m: target.position_m.z,
            lap: target.lap,
            reading: &reading,
        };
        planner.take(thrust).unwrap();
        planner.tick();
    }
    for i in 0..N {
        let read = ForceEstimate {
            completion: 0.4,
            std: 0.1,
        };
        planner
            .take(PlannerInput::ForceReading { point: i, read })
            .unwrap();
    }
    planner
}

fn bench(c: &mut Criterion) {
    let image: Vec<f64> = (0..N).map(|i| 0.3 + 0.01 * i as f64).collect();
    let std = vec![0.08; N];
    let estimate = Estimate::with_std(image.clone(), std.clone());
    for (name, median_of) in [
        ("method/trepan_fuse_30_points", None),
        ("method/trepan_fuse_30_points_median_9", Some(9)),
    ] {
        let mut base = planner(median_of);
        // Fill every point's window but one, so that the benched observation takes a full
        // median (none for a window of one: the bench as it was).
        for _ in 1..median_of.unwrap_or(1) {
            base.take(PlannerInput::Estimate(&estimate)).unwrap();
        }
        c.bench_function(name, |b| {
            b.iter_batched_ref(
                || base.clone(),
                |p| {
                    p.take(PlannerInput::Estimate(black_box(&estimate)))
                        .unwrap()
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }

    let mut monitor = ThrustMonitor::new(ContactParams::default());
    let mut detector = BreakthroughDetector::new(BreakthroughParams::default());
    let sample = |k: u64| ForceSample {
        time_s: k as f64 / 240.0,
        wrench: Wrench::new(
            Vector3::new(0.01, -0.02, 1.2 - 0.05 * ((k / 100) % 2) as f64),
            Vector3::zeros(),
        ),
    };
    let mut k = 0u64;
    while monitor.tare().is_none() {
        monitor.push(&sample(k), &UnitQuaternion::identity());
        k += 1;
    }
    c.bench_function("method/contact_reading", |b| {
        b.iter(|| {
            k += 1;
            if let Some(r) = monitor.push(black_box(&sample(k)), &UnitQuaternion::identity()) {
                black_box(detector.push(&r));
            }
        })
    });

    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut force = ForceNetEstimator::open(&root.join("assets/models/force-net"))
        .unwrap_or_else(|e| panic!("the shipped force model: {e}"));
    let window = PassWindow {
        point: 3,
        time_s: 100.0,
        features: (0..BINS)
            .map(|b| [0.6 + 0.02 * b as f32, 0.4, 2.0 + 0.05 * b as f32])
            .collect(),
    };
    c.bench_function("force_model/window", |b| {
        b.iter(|| force.estimate(black_box(&window)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
