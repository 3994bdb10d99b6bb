//! The network's tests: shapes, the fast paths against burn's ops, the refinement's
//! surgery, the window and the crop.

use super::backbone::{bn, conv};
use super::branch::upsample_bilinear_by_ops;
use super::fast::{
    conv_rows_bn_relu, fold_rows, is_same_3x3, on_plain_cpu, same_3x3, same_3x3_by_input_groups,
};
use super::*;
use burn::module::{Param, RunningState};
use burn::tensor::TensorData;
use trepan_core::perception::{PixelBox, crop_resize as reference_crop};

fn tiny() -> CompletionNetConfig {
    CompletionNetConfig::new()
        .with_width(4)
        .with_input_px(64)
        .with_decoder_channels(4)
        .with_target_px(16)
}

#[test]
fn shapes_match_the_default_boxes() {
    let device = Device::flex();
    let config = tiny();
    let net = config.init(&device).unwrap();
    let out = net.forward(Tensor::zeros([2, 3, 64, 64], &device));
    let boxes = config.default_boxes().len();
    assert_eq!(out.loc.dims(), [2, boxes, 4]);
    assert_eq!(out.conf.dims(), [2, boxes, 2]);
    assert_eq!(out.branch.hidden.dims(), [2, 2, 64, 64]);
    let whole = [NormBox::WHOLE; 2];
    assert_eq!(
        net.crops(out.branch, &whole, 16, None).dims(),
        [2, 2, 16, 16]
    );
    let coarse = config.clone().with_map_stride(2).init(&device).unwrap();
    let out2 = coarse.forward(Tensor::zeros([1, 3, 64, 64], &device));
    assert_eq!(out2.branch.hidden.dims(), [1, 2, 32, 32]);
    let refined = config.with_refine_channels(Some(2)).init(&device).unwrap();
    let out3 = refined.forward(Tensor::zeros([2, 3, 64, 64], &device));
    assert_eq!(
        refined.crops(out3.branch, &whole, 16, None).dims(),
        [2, 2, 16, 16]
    );
    // Heads at strides 8, 16, 32, 64 of 64 px: 8² + 4² + 2² + 1 cells, 4 boxes each.
    assert_eq!(boxes, (64 + 16 + 4 + 1) * 4);
}

#[test]
fn the_one_pass_upsampling_gives_the_tensor_ops_bits() {
    let device = Device::flex();
    for (h, w, factor) in [
        (5, 7, 2),
        (3, 4, 4),
        (1, 3, 2),
        (6, 1, 4),
        (32, 32, 4),
        (64, 64, 2),
    ] {
        let v: Vec<f32> = (0..2 * 3 * h * w)
            .map(|k| ((k * 7919) % 1009) as f32 / 97.0 - 5.0)
            .collect();
        let t = Tensor::<4>::from_data(TensorData::new(v, [2, 3, h, w]), &device);
        let ops = upsample_bilinear_by_ops(t.clone(), factor);
        let fast = upsample_bilinear(t, factor);
        assert_eq!(fast.dims(), ops.dims(), "{h}×{w} ×{factor}");
        let (fast, ops) = (fast.into_data(), ops.into_data());
        let bits = |d: TensorData| -> Vec<u32> {
            d.try_to_vec::<f32>()
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(fast), bits(ops), "{h}×{w} ×{factor}");
    }
}

#[test]
fn the_fast_upsampling_and_convolution_match_burns_own() {
    use burn::tensor::module::interpolate;
    use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
    let device = Device::flex();
    for (h, w, factor) in [(5, 7, 2), (3, 4, 4), (1, 3, 2), (6, 6, 4)] {
        let v: Vec<f32> = (0..2 * 3 * h * w)
            .map(|k| ((k * 31) % 23) as f32 - 11.0)
            .collect();
        let t = Tensor::<4>::from_data(TensorData::new(v, [2, 3, h, w]), &device);
        let reference = interpolate(
            t.clone(),
            InterpolateOptions::new(InterpolateMode::Bilinear)
                .with_align_corners(false)
                .with_output_size([h * factor, w * factor]),
        );
        assert_close(
            upsample_bilinear(t, factor),
            reference,
            &format!("{h}×{w} ×{factor}"),
        );
    }
    for (c_in, c_out) in [(3, 5), (4, 2), (9, 8), (20, 16)] {
        let conv = conv(c_in, c_out, 3, 1, false, &device);
        let v: Vec<f32> = (0..2 * c_in * 11 * 9)
            .map(|k| ((k * 17) % 13) as f32 / 13.0)
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(v, [2, c_in, 11, 9]), &device);
        let reference = conv.forward(x.clone());
        assert_close(
            same_3x3_by_input_groups(&conv, x.clone()),
            reference.clone(),
            &format!("{c_in} → {c_out} channels by input groups"),
        );
        assert_close(
            same_3x3(&conv, x),
            reference,
            &format!("{c_in} → {c_out} channels"),
        );
    }
}

/// A 64 × 64 test image of the tiny network: values (i·13 mod 7)/7 + `offset`.
fn striped_image(offset: f32, device: &Device) -> Tensor<4> {
    let image: Vec<f32> = (0..3 * 64 * 64)
        .map(|i| ((i * 13) % 7) as f32 / 7.0 + offset)
        .collect();
    Tensor::<4>::from_data(TensorData::new(image, [1, 3, 64, 64]), device)
}

/// A box that is neither square nor centred.
const OFF_CENTRE_BOX: NormBox = NormBox {
    x0: 0.2,
    y0: 0.1,
    x1: 0.7,
    y1: 0.9,
};

/// `a` and `b` have the same shape and agree to 10⁻⁵ everywhere.
fn assert_close(a: Tensor<4>, b: Tensor<4>, what: &str) {
    assert_eq!(a.dims(), b.dims(), "{what}");
    let a = a.into_data().try_to_vec::<f32>().unwrap();
    let b = b.into_data().try_to_vec::<f32>().unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-5, "{what}: {x} vs {y}");
    }
}

/// A batch norm with statistics and an affine part away from the identity.
fn trained_bn(c: usize, device: &Device) -> BatchNorm {
    let v = |f: fn(usize) -> f32| {
        Tensor::<1>::from_data(TensorData::new((0..c).map(f).collect(), [c]), device)
    };
    let mut norm = bn(c, device);
    norm.gamma = Param::from_tensor(v(|i| 0.5 + 0.3 * i as f32));
    norm.beta = Param::from_tensor(v(|i| 0.2 - 0.1 * i as f32));
    norm.running_mean = RunningState::new(v(|i| 0.1 * i as f32 - 0.3));
    norm.running_var = RunningState::new(v(|i| 0.4 + 0.2 * i as f32));
    norm
}

#[test]
fn the_cpu_kernel_path_matches_burns_ops() {
    let device = Device::flex();
    for (c_in, c_out, bias, with_bn, add, relu_after) in [
        (3, 5, false, true, false, true),
        (20, 16, false, true, true, true),
        (8, 8, true, false, false, false),
        (4, 18, true, true, true, false),
    ] {
        let conv = conv(c_in, c_out, 3, 1, bias, &device);
        let norm = trained_bn(c_out, &device);
        let norm = with_bn.then_some(&norm);
        let values = |n: usize, m: usize| -> Vec<f32> {
            (0..n).map(|k| ((k * m) % 19) as f32 / 9.5 - 1.0).collect()
        };
        let x = Tensor::<4>::from_data(
            TensorData::new(values(2 * c_in * 13 * 21, 7), [2, c_in, 13, 21]),
            &device,
        );
        let addend = add.then(|| {
            Tensor::<4>::from_data(
                TensorData::new(values(2 * c_out * 13 * 21, 11), [2, c_out, 13, 21]),
                &device,
            )
        });
        // burn's own ops: the convolution, the batch norm's inference, the sum, the clamp.
        let mut want = conv.forward(x.clone());
        if let Some(norm) = norm {
            want = norm.forward(want);
        }
        if let Some(a) = addend.clone() {
            want = want + a;
        }
        if relu_after {
            want = relu(want);
        }
        assert!(on_plain_cpu(&x) && is_same_3x3(&conv));
        // Folded on the spot, and folded once beforehand: the same kernel.
        let got = conv_bn(&conv, norm, &None, x.clone(), addend.clone(), relu_after);
        assert_close(got.clone(), want, &format!("{c_in} → {c_out}"));
        let folded = fold(&conv, norm);
        assert!(folded.is_some());
        let again = conv_bn(&conv, norm, &folded, x, addend, relu_after);
        assert_eq!(
            again.into_data().try_to_vec::<f32>().unwrap(),
            got.into_data().try_to_vec::<f32>().unwrap(),
            "{c_in} → {c_out}: folded beforehand"
        );
    }
    // With autodiff it stays in burn's ops, and the gradient reaches the input.
    let device = Device::flex().autodiff();
    let conv = conv(2, 3, 3, 1, true, &device);
    let x = Tensor::<4>::ones([1, 2, 4, 4], &device).require_grad();
    assert!(!on_plain_cpu(&x));
    let y = conv_bn(&conv, None, &None, x.clone(), None, false);
    let grads = y.sum().backward();
    assert!(x.grad(&grads).is_some());
}

#[test]
fn the_branch_mixes_before_upsampling_as_the_concatenation_would() {
    let device = Device::flex();
    for config in [tiny(), tiny().with_map_stride(2)] {
        let mut net = config.init(&device).unwrap();
        net.fuse_bn = trained_bn(config.decoder_channels / 2, &device);
        let net = net.valid();
        let image: Vec<f32> = (0..3 * 64 * 64)
            .map(|i| ((i * 29) % 17) as f32 / 8.5 - 1.0)
            .collect();
        let x = Tensor::<4>::from_data(TensorData::new(image, [1, 3, 64, 64]), &device);
        let trunk = net.trunk(x);
        let side = net.map_side(&trunk.images);
        let got = net.branch(&trunk, MapWindow::whole(side)).hidden;
        // The definition: the three maps at one size, concatenated, fused by the 1×1.
        let d = &trunk.decoder;
        let n = d.len();
        let parts = if net.map_stride() == 1 {
            let fine = net.up[n - 1].forward(d[n - 1].clone(), trunk.images.clone());
            vec![
                fine,
                upsample_bilinear(d[n - 1].clone(), 2),
                upsample_bilinear(d[n - 2].clone(), 4),
            ]
        } else {
            vec![
                d[n - 1].clone(),
                upsample_bilinear(d[n - 2].clone(), 2),
                upsample_bilinear(d[n - 3].clone(), 4),
            ]
        };
        let want = relu(net.fuse_bn.forward(net.fuse.forward(Tensor::cat(parts, 1))));
        assert!(want.clone().max().into_scalar::<f32>() > 0.0);
        assert_close(got, want, &format!("map stride {}", config.map_stride));
    }
}

#[test]
fn deeper_backbones_build() {
    let device = Device::flex();
    for depth in [34, 50] {
        let net = tiny().with_depth(depth).init(&device).unwrap();
        let out = net.forward(Tensor::zeros([1, 3, 64, 64], &device));
        assert_eq!(out.branch.hidden.dims(), [1, 2, 64, 64]);
    }
}

#[test]
fn bad_configs_are_named() {
    let e = tiny().with_depth(20).validate().unwrap_err();
    assert!(e.to_string().contains("depth = 20"));
    assert!(matches!(
        tiny().with_input_px(100).validate(),
        Err(ConfigError::Field {
            field: "input_px",
            value: 100,
            ..
        })
    ));
    let e = tiny().with_refine_channels(Some(0)).validate().unwrap_err();
    assert!(e.to_string().contains("refine_channels = 0"), "{e}");
    let e = tiny()
        .with_refine_channels(Some(4))
        .with_map_stride(2)
        .validate()
        .unwrap_err();
    assert!(e.to_string().contains("map_stride = 2"), "{e}");
    let e = tiny().with_refine_detail(Some(2)).validate().unwrap_err();
    assert!(e.to_string().contains("needs refine_channels"), "{e}");
    let e = tiny()
        .with_refine_channels(Some(2))
        .with_refine_detail(Some(5))
        .validate()
        .unwrap_err();
    assert!(e.to_string().contains("refine_detail = 5"), "{e}");
}

#[test]
fn a_refinement_moved_to_the_frame_reads_its_sub_pixels_as_the_image() {
    let device = Device::flex();
    let config = tiny().with_refine_channels(Some(3));
    let mut input = config.init(&device).unwrap();
    // A refinement that does something: bn_b's γ away from its pass-through 0.
    let refine = input.refine.as_mut().unwrap();
    refine.bn_b.gamma = Param::from_tensor(Tensor::ones([2], &device));
    let input = input.valid();
    let k = 2;
    let framed_config = config.clone().with_refine_detail(Some(k));
    let framed = input.clone().with_refinement(&framed_config, &device);
    assert!(framed.reads_detail() && !input.reads_detail());
    let x = striped_image(-0.4, &device);
    let b = [OFF_CENTRE_BOX];
    let expected = input
        .crops(input.forward(x.clone()).branch, &b, 16, None)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    // Every sub-pixel equal to the input image's crop pixel: the same output.
    let detail = crop_resize(x.clone(), &b, 16)
        .reshape([1, 3, 1, 16 * 16])
        .repeat_dim(2, k * k)
        .reshape([1, 3 * k * k, 16, 16]);
    let got = framed
        .crops(
            framed.forward(x.clone()).branch,
            &b,
            16,
            Some(detail.clone()),
        )
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    for (g, e) in got.iter().zip(&expected) {
        assert!((g - e).abs() < 1e-5, "{g} vs {e}");
    }
    // Widened, it still gives the same output.
    let wide_config = framed_config.clone().with_refine_channels(Some(7));
    let wide = framed
        .clone()
        .with_refinement(&wide_config, &device)
        .valid();
    assert_eq!(wide.refine.as_ref().unwrap().conv_a.weight.dims()[0], 7);
    let widened = wide
        .crops(wide.forward(x.clone()).branch, &b, 16, Some(detail.clone()))
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    for (g, e) in widened.iter().zip(&got) {
        assert!((g - e).abs() < 1e-5, "widened: {g} vs {e}");
    }
    assert!(wide_config.init(&device).is_ok());
    // Built from its config, it loads the moved weights and reads the frame.
    let built = framed_config.init(&device).unwrap();
    assert!(built.reads_detail());
    let loaded = built.load_record(framed.clone().into_record()).valid();
    let again = loaded
        .crops(loaded.forward(x).branch, &b, 16, Some(detail))
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    assert_eq!(again, got);
}

#[test]
fn a_fresh_refinement_passes_the_cropped_maps_through() {
    let device = Device::flex();
    let plain = tiny().init(&device).unwrap().valid();
    let refined_config = tiny().with_refine_channels(Some(3));
    let refined = plain.clone().with_refinement(&refined_config, &device);
    assert!(refined.refine.is_some());
    let x = striped_image(0.0, &device);
    let b = [OFF_CENTRE_BOX];
    // The trained net's last convolution on the crop of its fused maps.
    let hidden = crop_resize(plain.forward(x.clone()).branch.hidden, &b, 16);
    let expected = sigmoid(plain.to_maps.forward(hidden)).into_data();
    let got = refined
        .crops(refined.forward(x.clone()).branch, &b, 16, None)
        .into_data();
    assert_eq!(got, expected);
    // A refinement built with the network has the same shape and loads the same record.
    let built = refined_config.init(&device).unwrap();
    let loaded = built.load_record(refined.clone().into_record()).valid();
    let again = loaded
        .crops(loaded.forward(x).branch, &b, 16, None)
        .into_data();
    assert_eq!(again, got);
}

#[test]
fn a_window_of_the_branch_crops_as_the_whole_map_does() {
    let device = Device::flex();
    let image: Vec<f32> = (0..3 * 128 * 128)
        .map(|k| ((k * 29) % 17) as f32 / 17.0 - 0.5)
        .collect();
    let x = Tensor::<4>::from_data(TensorData::new(image, [1, 3, 128, 128]), &device);
    for config in [
        tiny().with_input_px(128).with_refine_channels(Some(2)),
        tiny().with_input_px(128).with_map_stride(2),
    ] {
        let net = config.init(&device).unwrap().valid();
        let trunk = net.trunk(x.clone());
        let side = config.map_px();
        let whole = net.branch(&trunk, MapWindow::whole(side));
        for b in [
            NormBox {
                x0: 0.3,
                y0: 0.35,
                x1: 0.55,
                y1: 0.61,
            },
            NormBox {
                x0: 0.0,
                y0: 0.02,
                x1: 0.21,
                y1: 0.3,
            },
            NormBox {
                x0: 0.81,
                y0: 0.7,
                x1: 1.0,
                y1: 1.0,
            },
        ] {
            let window = MapWindow::around(&b, side);
            assert!(window.w < side && window.h < side, "{window:?}");
            assert_eq!(window.x0 % MapWindow::ALIGN, 0);
            assert_eq!(window.w % MapWindow::ALIGN, 0);
            let part = net.branch(&trunk, window);
            assert_eq!(part.hidden.dims(), [1, 2, window.h, window.w]);
            let expected = net.crops(whole.clone(), &[b], 16, None).into_data();
            let got = net.crops(part, &[b], 16, None).into_data();
            let (e, g) = (
                expected.try_to_vec::<f32>().unwrap(),
                got.try_to_vec::<f32>().unwrap(),
            );
            let worst = e
                .iter()
                .zip(&g)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-5, "{b:?} in {window:?}: differs by {worst}");
        }
    }
}

#[test]
fn crop_matches_core_crop_resize() {
    let device = Device::flex();
    let (w, h) = (20usize, 20usize);
    let map: Vec<f32> = (0..w * h).map(|k| ((k * 37) % 11) as f32 / 10.0).collect();
    let bbox = PixelBox {
        x0: 3,
        y0: 5,
        x1: 17,
        y1: 14,
    };
    let expected = reference_crop(&map, w as u32, &bbox, 8);
    let t = Tensor::<4>::from_data(TensorData::new(map, [1, 1, h, w]), &device);
    let nb = NormBox {
        x0: 3.0 / 20.0,
        y0: 5.0 / 20.0,
        x1: 17.0 / 20.0,
        y1: 14.0 / 20.0,
    };
    let got = crop_resize(t, &[nb], 8)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    for (g, e) in got.iter().zip(&expected) {
        assert!((g - e).abs() < 1e-5, "{g} vs {e}");
    }
}

#[test]
fn the_stems_kernel_matches_burns_ops() {
    let device = Device::flex();
    // The stem's 7×7 at stride 2 on three channels, and a 1×1 and a 3×3 at stride 2.
    for (c_in, c_out, k, stride) in [(3, 8, 7, 2), (8, 16, 1, 2), (5, 6, 3, 2)] {
        let conv = conv(c_in, c_out, k, stride, false, &device);
        let norm = trained_bn(c_out, &device);
        let x = Tensor::<4>::from_data(
            TensorData::new(
                (0..2 * c_in * 23 * 30)
                    .map(|i| ((i * 7) % 19) as f32 / 9.5 - 1.0)
                    .collect(),
                [2, c_in, 23, 30],
            ),
            &device,
        );
        let want = relu(norm.forward(conv.forward(x.clone())));
        let folded = fold_rows(&conv, Some(&norm));
        assert!(folded.is_some(), "{k}×{k} at stride {stride}");
        let got = conv_rows_bn_relu(&conv, &norm, folded.as_ref(), x.clone());
        assert_close(
            got.clone(),
            want,
            &format!("{c_in} → {c_out}, {k}×{k} at {stride}"),
        );
        let on_the_spot = conv_rows_bn_relu(&conv, &norm, None, x);
        assert_eq!(
            on_the_spot.into_data().try_to_vec::<f32>().unwrap(),
            got.into_data().try_to_vec::<f32>().unwrap(),
            "folded on the spot and beforehand: the same kernel"
        );
    }
}

#[test]
fn a_network_prepared_for_inference_reads_exactly_as_before() {
    let device = Device::flex();
    let config = tiny()
        .with_refine_channels(Some(4))
        .with_refine_detail(Some(2));
    let mut net = config.init(&device).unwrap();
    net.fuse_bn = trained_bn(config.decoder_channels / 2, &device);
    let net = net.valid();
    let prepared = net.clone().for_inference();
    // Every 3×3 stride-1 convolution has its kernel: the heads, each block's second
    // convolution (stage 1's first too), each decoder step's two, the refinement's two.
    assert!(prepared.fast_heads.iter().all(Option::is_some));
    assert!(prepared.up.iter().all(|u| u.is_prepared()));
    assert!(net.fast_heads.iter().all(Option::is_none));
    assert!(prepared.fast_stem.is_some() && net.fast_stem.is_none());
    let image = striped_image(0.3, &device);
    let detail = Tensor::<4>::ones([1, 12, 16, 16], &device) * 0.5;
    let boxes = [OFF_CENTRE_BOX];
    let read = |n: &CompletionNet| {
        let out = n.forward(image.clone());
        let loc = out.loc.into_data().try_to_vec::<f32>().unwrap();
        let maps = n
            .crops(out.branch, &boxes, 16, Some(detail.clone()))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        (loc, maps)
    };
    assert_eq!(read(&prepared), read(&net));
}
