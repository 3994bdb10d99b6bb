//! Detections in COCO's results format, so that pycocotools can score them against the
//! dataset's `annotations.json` (itself COCO-style, docs/dataset.md): a JSON array of
//! `{"image_id", "category_id", "bbox": [x, y, width, height], "score"}`, boxes in pixels of
//! the original frame, category 1 (`drilling_area`).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::eval::FrameDetections;

/// The dataset's one category, `drilling_area`.
pub const DRILLING_AREA: u32 = 1;

/// One detection as COCO's results list has it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CocoResult {
    /// The frame's `id` in `annotations.json`.
    pub image_id: u64,
    /// Always [`DRILLING_AREA`].
    pub category_id: u32,
    /// `[x, y, width, height]`, pixels.
    pub bbox: [u32; 4],
    /// Confidence in [0, 1].
    pub score: f64,
}

/// Why the results could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write the detections to {path}")]
pub struct CocoWriteError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    #[source]
    pub source: std::io::Error,
}

/// Every frame's boxes as one results list, frame by frame, best first within a frame.
pub fn results(frames: &[FrameDetections]) -> Vec<CocoResult> {
    frames
        .iter()
        .flat_map(|f| {
            f.boxes.iter().map(|d| CocoResult {
                image_id: f.image_id,
                category_id: DRILLING_AREA,
                bbox: d.bbox.coco(),
                score: d.score,
            })
        })
        .collect()
}

/// Writes `results` to `path` whole or not at all (a temporary file beside it, renamed).
pub fn write_results(path: &Path, results: &[CocoResult]) -> Result<(), CocoWriteError> {
    let fail = |source| CocoWriteError {
        path: path.to_path_buf(),
        source,
    };
    let json = serde_json::to_vec(results).map_err(|e| fail(std::io::Error::other(e)))?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    let written = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(&json).and_then(|()| f.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use trepan_core::perception::{Detection, PixelBox};

    use super::*;

    fn frames() -> Vec<FrameDetections> {
        let b = |x0, y0, x1, y1| PixelBox { x0, y0, x1, y1 };
        vec![
            FrameDetections {
                image_id: 7,
                boxes: vec![
                    Detection {
                        bbox: b(10, 20, 110, 70),
                        score: 0.9,
                    },
                    Detection {
                        bbox: b(0, 0, 5, 5),
                        score: 0.25,
                    },
                ],
            },
            FrameDetections {
                image_id: 8,
                boxes: vec![],
            },
        ]
    }

    #[test]
    fn results_are_cocos_format_with_width_and_height() {
        let json = serde_json::to_value(results(&frames())).unwrap();
        assert_eq!(
            json,
            serde_json::json!([
                {"image_id": 7, "category_id": 1, "bbox": [10, 20, 100, 50], "score": 0.9},
                {"image_id": 7, "category_id": 1, "bbox": [0, 0, 5, 5], "score": 0.25},
            ])
        );
    }

    #[test]
    fn a_failed_write_leaves_nothing_behind() {
        let dir = std::env::temp_dir().join(format!("trepan-coco-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("dets.json");
        write_results(&path, &results(&frames())).unwrap();
        let back: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(back.as_array().unwrap().len(), 2);
        // Into a directory that does not exist: an error naming the file, and no partial file.
        let missing = dir.join("no-such-dir").join("dets.json");
        let err = write_results(&missing, &[]).unwrap_err();
        assert_eq!(err.path, missing);
        assert!(!dir.join("no-such-dir").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
