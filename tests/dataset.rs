//! `trepan dataset`: frames, targets and COCO boxes.

use crate::{root, stderr, trepan_with_camera};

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
        "20",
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
}
