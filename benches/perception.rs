//! The completion network on the CPU (burn `flex`): the shipped model (the scenarios' default,
//! `assets/models/completion-net-frame`) reading one 300×300 camera frame end to end (resize,
//! network, NMS, crop by the best box, the refinement on the frame under it) — target ≥ 30
//! frames per second on the 2-core machine — and the estimator's whole reading (plus the
//! progress bar and c_i); the plain model without the refinement beside it. For scale, the
//! paper-size network (ResNet-50, full width, 320×320 input, random weights) on the same CPU;
//! the paper ran it at 72 Hz on an RTX A5000.

use std::hint::black_box;
use std::path::Path;

use burn::tensor::{Device, Tensor};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use trepan_core::camera::{CameraModel, Frame};
use trepan_net::boxes::NormBox;
use trepan_net::estimator::NetworkEstimator;
use trepan_net::model::CompletionNetConfig;
use trepan_net::predict::Predictor;

/// The binary's allocator (src/main.rs): glibc's faults the network's buffers in afresh on
/// every reading.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let model = root.join("assets/models/completion-net-frame");
    let predictor = Predictor::open(&model).unwrap_or_else(|e| panic!("the shipped model: {e}"));
    let frame = image::open(root.join("docs/frames/70_frame.png"))
        .expect("docs/frames/70_frame.png")
        .into_rgb8();
    let (w, h) = frame.dimensions();
    let rgb = frame.into_raw();
    let mut group = c.benchmark_group("perception");
    group.throughput(Throughput::Elements(1));
    let cfg = predictor.config().clone();
    group.bench_function(
        format!(
            "shipped_resnet{}_w{}_{}px_frame_refined_read",
            cfg.depth, cfg.width, cfg.input_px
        ),
        |b| b.iter(|| black_box(predictor.read(&rgb, w, h))),
    );
    // The same backbone without the refinement, which reads the completion less well (see
    // docs/experiments/2026-12-17-completion-net-frame.md).
    let plain = Predictor::open(&root.join("assets/models/completion-net"))
        .unwrap_or_else(|e| panic!("the plain model: {e}"));
    group.bench_function("plain_read", |b| {
        b.iter(|| black_box(plain.read(&rgb, w, h)))
    });
    // The estimator's reading: the camera of the paper scenario straight above the circle.
    let camera = CameraModel::look_at(
        nalgebra::Vector3::new(0.0, 0.0, 0.15),
        nalgebra::Vector3::zeros(),
        -nalgebra::Vector3::y(),
        0.024,
        w,
        h,
    )
    .expect("camera");
    let frame = Frame {
        width: w,
        height: h,
        rgb: rgb.clone(),
        time_s: 0.0,
        camera,
    };
    let estimator = NetworkEstimator::new(predictor.clone(), 8e-3, 30);
    let identity = nalgebra::Isometry3::identity();
    group.bench_function("estimator_frame_to_points", |b| {
        b.iter(|| black_box(estimator.read(&frame, &identity)))
    });
    group.sample_size(10);
    let paper = CompletionNetConfig::new()
        .with_depth(50)
        .with_width(64)
        .with_input_px(320)
        .with_decoder_channels(128)
        .with_map_stride(2);
    let device = Device::flex();
    let net = paper.init(&device).expect("paper-size config");
    let x = Tensor::<4>::zeros([1, 3, 320, 320], &device);
    group.bench_function("paper_resnet50_320px_forward", |b| {
        b.iter(|| {
            let out = net.forward(x.clone());
            black_box(
                net.crops(out.branch, &[NormBox::WHOLE], 128, None)
                    .into_data(),
            )
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
