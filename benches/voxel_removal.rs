//! Material removal by the burr: trepan's column band against parry3d's `Voxels`, doing the
//! same job (remove every voxel whose centre is inside a 0.25 mm sphere swept along the
//! groove, 20 µm voxels), to justify the purpose-built grid.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use parry3d::bounding_volume::Aabb;
use parry3d::math::{IVector, Vector};
use parry3d::shape::Voxels;
use trepan_sim::band::{Band, BandParams, MembraneLaw};
use trepan_sim::egg::ColumnGeometry;

const VOXEL: f64 = 20e-6;
const R: f64 = 0.25e-3;
const STEPS: usize = 200;

/// A flat shell of 0.33 mm with 0.08 mm membrane, band 8 ± 0.6 mm.
fn band() -> Band {
    Band::new(
        BandParams {
            voxel_m: VOXEL,
            inner_radius_m: 7.4e-3,
            outer_radius_m: 8.6e-3,
            removal_m2_per_n: 1.0,
            suture_removal_m2_per_n: 1.0,
            contact_stiffness_n_per_m3: 5e10,
            membrane: MembraneLaw::of(&trepan_sim::settings::SimConfig::default()),
        },
        |_, _| {
            Some(ColumnGeometry {
                outer_z: 0.0,
                membrane_top_z: -0.33e-3,
                membrane_bottom_z: -0.41e-3,
                suture: false,
                no_go: false,
            })
        },
    )
    .unwrap()
}

/// The burr's path: along +y at x = 8 mm, its bottom 0.2 mm into the shell, 8 µm per step
/// (2 mm/s at 240 Hz).
fn centre(k: usize) -> Vector3<f64> {
    Vector3::new(8e-3, -0.8e-3 + k as f64 * 8e-6, R - 0.2e-3)
}

/// The same shell as parry voxels, in voxel units (parry is f32; a metre-scale world would lose
/// the micrometres), over the part of the band the sweep visits.
fn parry_voxels() -> Voxels {
    let mut keys = Vec::new();
    for i in (7.4e-3 / VOXEL) as i32..(8.6e-3 / VOXEL) as i32 {
        for j in (-1.2e-3 / VOXEL) as i32..(1.2e-3 / VOXEL) as i32 {
            for k in -20..0 {
                keys.push(IVector::new(i, j, k));
            }
        }
    }
    Voxels::new(Vector::splat(1.0), &keys)
}

fn sweep_parry(voxels: &mut Voxels) -> usize {
    let r = (R / VOXEL) as f32;
    let mut removed = 0;
    for k in 0..STEPS {
        let c = centre(k) / VOXEL;
        let c = Vector::new(c.x as f32, c.y as f32, c.z as f32);
        let aabb = Aabb::new(c - Vector::splat(r), c + Vector::splat(r));
        let inside: Vec<IVector> = voxels
            .voxels_intersecting_local_aabb(&aabb)
            .filter(|v| !v.state.is_empty() && (v.center - c).length_squared() < r * r)
            .map(|v| v.grid_coords)
            .collect();
        for key in inside {
            voxels.set_voxel(key, false);
            removed += 1;
        }
    }
    removed
}

fn sweep_band(band: &mut Band) -> u32 {
    (0..STEPS)
        .map(|k| {
            band.apply_burr(centre(k), R, 1.0 / 240.0, 1.0)
                .removed_voxels
        })
        .sum()
}

fn bench(c: &mut Criterion) {
    // Both remove about the same voxels.
    let (a, b) = (sweep_band(&mut band()), sweep_parry(&mut parry_voxels()));
    assert!(
        (a as f64 - b as f64).abs() / (a as f64) < 0.05,
        "band {a} vs parry {b}"
    );

    let mut group = c.benchmark_group("voxel_removal/sweep_200_steps");
    group.bench_function("trepan_band", |bch| {
        bch.iter_batched(
            band,
            |mut b| black_box(sweep_band(&mut b)),
            criterion::BatchSize::LargeInput,
        )
    });
    group.bench_function("parry_voxels", |bch| {
        bch.iter_batched(
            parry_voxels,
            |mut v| black_box(sweep_parry(&mut v)),
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
    let b = band();
    println!(
        "band: {} columns, {:.1} MB for the whole 8 ± 0.6 mm annulus",
        b.column_count(),
        b.memory_bytes() as f64 / 1e6
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
