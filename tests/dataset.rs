//! `trepan dataset`: frames, targets and COCO boxes.

use std::path::Path;

use crate::{root, stderr, trepan, trepan_with_camera};

#[test]
fn dataset_writes_frames_targets_and_coco_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("data");
    let scenario = root().join("scenarios/paper-egg.toml");
    let Some(run) = trepan_with_camera(&[
        "dataset",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--frames",
        "12",
        "--every",
        "40",
        "--full-completion-every",
        "2",
    ]) else {
        return;
    };
    assert!(run.status.success(), "{}", stderr(&run));
    let coco: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("annotations.json")).unwrap()).unwrap();
    let images = coco["images"].as_array().unwrap();
    let annotations = coco["annotations"].as_array().unwrap();
    assert_eq!(images.len(), 12);
    assert!(!annotations.is_empty());
    assert_eq!(coco["categories"][0]["name"], "drilling_area");
    for a in annotations {
        let image = &images[a["image_id"].as_u64().unwrap() as usize];
        let [x, y, w, h] = [0, 1, 2, 3].map(|k| a["bbox"][k].as_u64().unwrap());
        assert!(w > 0 && h > 0 && x + w <= 300 && y + h <= 300);
        for key in ["drill", "completion"] {
            let file = image["trepan"]["target"][key].as_str().unwrap();
            let png = std::fs::read(out.join(file)).unwrap();
            assert_eq!(&png[..4], b"\x89PNG");
        }
    }
    assert!(out.join(images[0]["file_name"].as_str().unwrap()).exists());
    // Frames span the drilling: the first has nothing cut, a later one is well cut.
    let progress = |i: &serde_json::Value| {
        let p = i["trepan"]["point_completion"].as_array().unwrap();
        p.iter().map(|c| c.as_f64().unwrap()).sum::<f64>() / p.len() as f64
    };
    assert_eq!(progress(&images[0]), 0.0);
    assert!(images.iter().map(progress).fold(0.0, f64::max) > 0.5);
    // Trial 0 ran on to full completion (every point 98 % done, or the membrane gone), trial 1
    // under the scenario's stop rule: trial 0's last frame shows a nearly finished groove.
    assert_eq!(coco["info"]["full_completion_every"], 2);
    let of = |k: u64| -> Vec<&serde_json::Value> {
        images
            .iter()
            .filter(|i| i["trepan"]["trial"] == k)
            .collect()
    };
    let (first, second) = (of(0), of(1));
    assert!(
        !first.is_empty() && !second.is_empty(),
        "frames of trials 0 and 1"
    );
    assert!(first.iter().all(|i| i["trepan"]["full_completion"] == true));
    assert!(
        second
            .iter()
            .all(|i| i["trepan"]["full_completion"] == false)
    );
    let last = progress(first.last().unwrap());
    assert!(last > 0.9, "trial 0 ended at a mean completion of {last}");
}

/// What a lab's annotator draws on a frame: the paper's six classes, the completion rounded to
/// the nearest 25 % step (under 12.5 % left unlabelled, as shell), the drill where it shows.
fn six_class_mask(completion: &[u16], drill: &[u8]) -> Vec<u8> {
    completion
        .iter()
        .zip(drill)
        .map(|(&c, &d)| {
            let level = (c as f64 / 65535.0 * 4.0).round() as u8;
            match (d > 127, level) {
                (true, _) => 1,
                (false, 0) => 0,
                (false, l) => 2 + l,
            }
        })
        .collect()
}

/// The mask as COCO polygons, one rectangle per run of a class along a row (exact at pixel
/// centres), under category names in the styles labelling tools use.
fn polygons(mask: &[u8], width: usize, image_id: usize, out: &mut Vec<serde_json::Value>) {
    for (y, row) in mask.chunks(width).enumerate() {
        let mut x = 0;
        while x < width {
            let class = row[x];
            let start = x;
            while x < width && row[x] == class {
                x += 1;
            }
            if class != 0 {
                let (x0, x1, y0, y1) = (start as f64, x as f64, y as f64, y as f64 + 1.0);
                out.push(serde_json::json!({
                    "id": out.len() + 1,
                    "image_id": image_id,
                    "category_id": class,
                    "segmentation": [[x0, y0, x1, y0, x1, y1, x0, y1]],
                }));
            }
        }
    }
}

fn grey16(path: &Path) -> (Vec<u16>, u32, u32) {
    let img = image::open(path).unwrap().into_luma16();
    let (w, h) = img.dimensions();
    (img.into_raw(), w, h)
}

#[test]
fn hand_annotated_frames_import_to_the_simulators_targets_and_fine_tune() {
    let dir = tempfile::tempdir().unwrap();
    let rendered = dir.path().join("rendered");
    let Some((_, labels)) = crate::render::paper_egg_frames(&rendered) else {
        return;
    };
    // The lab's folder: frames, masks drawn on them, and the same drawing as COCO polygons.
    let (images, masks) = (dir.path().join("images"), dir.path().join("masks"));
    std::fs::create_dir_all(&images).unwrap();
    std::fs::create_dir_all(&masks).unwrap();
    let (mut coco_images, mut coco_polygons) = (Vec::new(), Vec::new());
    let mut truth = Vec::new();
    for k in 0..labels.len() {
        let name = format!("lab_{k:02}.png");
        std::fs::copy(
            rendered.join(format!("frame_{k:04}.png")),
            images.join(&name),
        )
        .unwrap();
        let (completion, w, h) = grey16(&rendered.join(format!("completion_{k:04}.png")));
        let drill = image::open(rendered.join(format!("drill_{k:04}.png")))
            .unwrap()
            .into_luma8()
            .into_raw();
        let mask = six_class_mask(&completion, &drill);
        image::GrayImage::from_raw(w, h, mask.clone())
            .unwrap()
            .save(masks.join(&name))
            .unwrap();
        coco_images.push(serde_json::json!({"id": k, "file_name": name, "width": w, "height": h}));
        polygons(&mask, w as usize, k, &mut coco_polygons);
        truth.push((completion, drill, w, h));
    }
    let categories = serde_json::json!([
        {"id": 1, "name": "drill"}, {"id": 2, "name": "0%"}, {"id": 3, "name": "25 %"},
        {"id": 4, "name": "completion_50"}, {"id": 5, "name": "75"}, {"id": 6, "name": "Drilled_100%"},
    ]);
    let coco = dir.path().join("coco.json");
    std::fs::write(
        &coco,
        serde_json::json!({"images": coco_images, "annotations": coco_polygons, "categories": categories})
            .to_string(),
    )
    .unwrap();
    let import = |from: &[&str], out: &Path| {
        let mut args = vec!["dataset", "import", "--images", images.to_str().unwrap()];
        args.extend_from_slice(from);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let run = trepan(&args);
        assert!(run.status.success(), "{}", stderr(&run));
        serde_json::from_slice::<serde_json::Value>(
            &std::fs::read(out.join("annotations.json")).unwrap(),
        )
        .unwrap()
    };
    let (by_mask, by_polygon) = (dir.path().join("by-mask"), dir.path().join("by-polygon"));
    let a = import(&["--masks", masks.to_str().unwrap()], &by_mask);
    let b = import(&["--coco", coco.to_str().unwrap()], &by_polygon);
    // Masks and polygons of the same drawing give the same set, bit for bit.
    assert_eq!(a["images"], b["images"].clone());
    assert_eq!(a["annotations"], b["annotations"]);
    let boxed = a["annotations"].as_array().unwrap();
    let with_cut = labels.iter().filter(|l| l["bbox_coco"].is_array()).count();
    assert!(boxed.len() >= 2, "{a}");
    assert!(
        boxed.len() <= with_cut,
        "a box only where the simulator saw a cut"
    );
    // Against the simulator's exact labels: the box grows by the smoothing's reach (3σ, σ = 2
    // px) and may lose the groove's shallowest edge (< 12.5 %, left unlabelled); the maps are
    // the exact ones smoothed alike, to within the 12.5 % of rounding to the classes.
    let sigma = 2.0;
    let reach = (3.0f64 * sigma).ceil() as i64 + 2;
    for ann in boxed {
        let k = ann["image_id"].as_u64().unwrap() as usize;
        let image = &a["images"][k];
        assert_eq!(image["trepan"]["source"], format!("lab_{k:02}.png"));
        let exact = labels[k]["bbox_coco"].as_array().unwrap();
        let got = ann["bbox"].as_array().unwrap();
        let edges = |b: &[serde_json::Value]| {
            let v: Vec<i64> = b.iter().map(|v| v.as_i64().unwrap()).collect();
            [v[0], v[1], v[0] + v[2], v[1] + v[3]]
        };
        for (g, e) in edges(got).iter().zip(edges(exact)) {
            assert!(
                (g - e).abs() <= reach,
                "frame {k}: box {got:?} against {exact:?}"
            );
        }
        let (completion, drill, w, h) = &truth[k];
        let completion: Vec<f32> = completion.iter().map(|&c| c as f32 / 65535.0).collect();
        let smoothed = trepan_core::perception::gaussian_smooth(&completion, *w, *h, sigma);
        let drill: Vec<f32> = drill.iter().map(|&d| d as f32 / 255.0).collect();
        let v: Vec<u32> = edges(got).iter().map(|&e| e as u32).collect();
        let bbox = trepan_core::perception::PixelBox {
            x0: v[0],
            y0: v[1],
            x1: v[2],
            y1: v[3],
        };
        for (key, full, bound) in [
            ("completion", &smoothed, 0.125 + 1e-3),
            ("drill", &drill, 1e-3),
        ] {
            let want = trepan_core::perception::crop_resize(full, *w, &bbox, 128);
            let file = image["trepan"]["target"][key].as_str().unwrap();
            let (got, _, _) = grey16(&by_mask.join(file));
            let worst = got
                .iter()
                .zip(&want)
                .map(|(&g, &t)| (g as f32 / 65535.0 - t).abs())
                .fold(0.0f32, f32::max);
            assert!(worst <= bound, "frame {k} {key}: worst {worst}");
            assert_eq!(
                std::fs::read(by_mask.join(file)).unwrap(),
                std::fs::read(by_polygon.join(file)).unwrap()
            );
        }
    }
    // The shipped network fine-tunes on the imported frames.
    let tuned = dir.path().join("tuned");
    let shipped = root().join("assets/models/completion-net-frame");
    let run = trepan(&[
        "train",
        "--data",
        by_mask.to_str().unwrap(),
        "--out",
        tuned.to_str().unwrap(),
        "--init-from",
        shipped.to_str().unwrap(),
        "--refine-channels",
        "16",
        "--refine-detail",
        "2",
        "--epochs",
        "1",
        "--batch-size",
        "4",
        "--limit",
        "4",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tuned.join("state.json")).unwrap()).unwrap();
    assert_eq!(state["epochs_done"], 1);
    let model = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("model.json")).unwrap()).unwrap()
    };
    assert_eq!(model(&tuned), model(&shipped));
}

#[test]
fn a_bad_annotation_is_named_and_nothing_is_imported() {
    let dir = tempfile::tempdir().unwrap();
    let (images, masks) = (dir.path().join("images"), dir.path().join("masks"));
    std::fs::create_dir_all(&images).unwrap();
    std::fs::create_dir_all(&masks).unwrap();
    image::RgbImage::new(8, 6)
        .save(images.join("a.png"))
        .unwrap();
    image::RgbImage::new(8, 6)
        .save(images.join("b.png"))
        .unwrap();
    let mut good = vec![0u8; 48];
    good[20] = 6;
    image::GrayImage::from_raw(8, 6, good.clone())
        .unwrap()
        .save(masks.join("a.png"))
        .unwrap();
    let mut bad = good.clone();
    bad[8 * 3 + 5] = 9;
    image::GrayImage::from_raw(8, 6, bad)
        .unwrap()
        .save(masks.join("b.png"))
        .unwrap();
    let out = dir.path().join("out");
    let import = |from: &[&str]| {
        let mut args = vec!["dataset", "import", "--images", images.to_str().unwrap()];
        args.extend_from_slice(from);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let run = trepan(&args);
        assert!(!run.status.success());
        stderr(&run)
    };
    let masks_arg = ["--masks", masks.to_str().unwrap()];
    // A class outside 0–6: the frame and the pixel are named, and no part of the set is left.
    let e = import(&masks_arg);
    assert!(e.contains("b.png: pixel (5, 3) has class 9"), "{e}");
    assert!(!out.exists());
    let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(leftovers.len(), 2, "only images/ and masks/: {leftovers:?}");
    // A mask of another size, and one missing.
    image::GrayImage::from_raw(4, 3, vec![0; 12])
        .unwrap()
        .save(masks.join("b.png"))
        .unwrap();
    let e = import(&masks_arg);
    assert!(e.contains("is 4×3, its frame") && e.contains("8×6"), "{e}");
    std::fs::remove_file(masks.join("b.png")).unwrap();
    let e = import(&masks_arg);
    assert!(
        e.contains("cannot read the mask") && e.contains("b.png"),
        "{e}"
    );
    // An RGB mask is not class indices.
    image::RgbImage::new(8, 6)
        .save(masks.join("b.png"))
        .unwrap();
    let e = import(&masks_arg);
    assert!(e.contains("expected 8-bit grey class indices"), "{e}");
    // A COCO category that is no class, and an RLE segmentation.
    let coco = dir.path().join("coco.json");
    let write_coco = |category: &str, segmentation: serde_json::Value| {
        std::fs::write(
            &coco,
            serde_json::json!({
                "images": [{"id": 7, "file_name": "a.png", "width": 8, "height": 6}],
                "annotations": [{"id": 1, "image_id": 7, "category_id": 3, "segmentation": segmentation}],
                "categories": [{"id": 3, "name": category}],
            })
            .to_string(),
        )
        .unwrap();
    };
    let coco_arg = ["--coco", coco.to_str().unwrap()];
    write_coco("60%", serde_json::json!([[0, 0, 4, 0, 4, 4]]));
    let e = import(&coco_arg);
    assert!(e.contains("category 3") && e.contains("\"60%\""), "{e}");
    write_coco("50%", serde_json::json!({"counts": [1, 2], "size": [6, 8]}));
    let e = import(&coco_arg);
    assert!(e.contains("annotation 1") && e.contains("RLE"), "{e}");
    // An --out that holds something is left as it was.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    write_coco("50%", serde_json::json!([[0, 0, 4, 0, 4, 4]]));
    let e = import(&coco_arg);
    assert!(e.contains("exists and is not empty"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
}
