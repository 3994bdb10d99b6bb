//! Datasets written by `trepan dataset` (docs/dataset.md) in memory at the network's input
//! size, augmentation, and batches as tensors.
//!
//! Augmentation here acts on the image, its box and the 128×128 targets together, with the
//! transforms that map a crop of the labels to the crop of the transformed labels exactly: the
//! eight flips and quarter turns, a random crop that keeps the drilling area, brightness and
//! contrast. (`trepan_core::perception::Augmentation` does arbitrary rotations on full-size
//! label maps, for data that has them.)

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, RngExt};

use crate::boxes::NormBox;
use crate::loss::signed_distance;

/// Why a dataset could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// A file could not be read.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// `annotations.json` is not what `trepan dataset` writes.
    #[error("{path}: {why}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// An image or target could not be decoded.
    #[error("{path}")]
    Image {
        /// The file.
        path: PathBuf,
        /// Why.
        source: image::ImageError,
    },
}

/// One frame, resized to the network input.
#[derive(Debug, Clone)]
pub struct Example {
    /// The frame's `id` in `annotations.json`.
    pub image_id: u64,
    /// RGB, `input_px`² × 3, rows from the top.
    pub rgb: Vec<u8>,
    /// The drilling area, if anything is cut.
    pub bbox: Option<NormBox>,
    /// Drill mask, `target_px`² (zeros without a box).
    pub drill: Vec<f32>,
    /// Completion, `target_px`².
    pub completion: Vec<f32>,
    /// Signed distance map of the drill mask (boundary loss).
    pub drill_distance: Vec<f32>,
    /// Size of the original frame, pixels.
    pub original_size: [u32; 2],
    /// The exact completion at the planner's points when the frame was taken.
    pub point_completion: Vec<f64>,
    /// The frame under the box (the whole frame without one), RGB, `detail_px`² × 3
    /// ([`detail_crop`]); empty when loaded without a detail side.
    pub detail: Vec<u8>,
}

/// A dataset in memory.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The frames.
    pub examples: Vec<Example>,
    /// Side of the images.
    pub input_px: usize,
    /// Side of the targets.
    pub target_px: usize,
}

fn format_error(path: &Path, why: impl Into<String>) -> DataError {
    DataError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// Bilinear resize of an RGB image to `side`², pixel-centre sampling: the crop of the whole
/// image ([`detail_crop`]).
pub fn resize_rgb(rgb: &[u8], width: u32, height: u32, side: usize) -> Vec<u8> {
    detail_crop(rgb, width, height, &NormBox::WHOLE, side)
}

/// The frame under `bbox` (normalised), sampled bilinearly at `side`² pixel centres: RGB,
/// rows from the top. What a model with `refine_detail` reads beside the fused maps.
pub fn detail_crop(rgb: &[u8], width: u32, height: u32, bbox: &NormBox, side: usize) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    assert_eq!(rgb.len(), w * h * 3, "an RGB frame of {w}×{h}");
    // Source pixel coordinate (centres at k + 0.5 ↔ k) of output sample `i` over [a, b].
    let source = |a: f32, b: f32, n: usize, i: usize| {
        let u = a + (i as f32 + 0.5) / side as f32 * (b - a);
        let s = (u * n as f32 - 0.5).clamp(0.0, n as f32 - 1.0);
        let k = s.floor() as usize;
        (k, (k + 1).min(n - 1), s - k as f32)
    };
    // Per output column: the two source bytes' offsets in a row, and the weights.
    let xs: Vec<_> = (0..side)
        .map(|i| {
            let (x0, x1, fx) = source(bbox.x0, bbox.x1, w, i);
            (3 * x0, 3 * x1, 1.0 - fx, fx)
        })
        .collect();
    let mut out = vec![0u8; side * side * 3];
    for (j, out_row) in out.chunks_exact_mut(side * 3).enumerate() {
        let (y0, y1, fy) = source(bbox.y0, bbox.y1, h, j);
        let (row0, row1) = (&rgb[y0 * w * 3..][..w * 3], &rgb[y1 * w * 3..][..w * 3]);
        for (&(x0, x1, gx, fx), px) in xs.iter().zip(out_row.chunks_exact_mut(3)) {
            for (c, value) in px.iter_mut().enumerate() {
                let p = |row: &[u8], x: usize| f32::from(row[x + c]);
                let v = (p(row0, x0) * gx + p(row0, x1) * fx) * (1.0 - fy)
                    + (p(row1, x0) * gx + p(row1, x1) * fx) * fy;
                *value = round_byte(v);
            }
        }
    }
    out
}

/// `v.round().clamp(0.0, 255.0) as u8` for a sample `v ≥ 0`, without the library call `round`
/// is on x86-64: the truncation and the fraction (`v − ⌊v⌋` is exact in floating point) round
/// half away from zero as `round` does.
fn round_byte(v: f32) -> u8 {
    let whole = v as u32;
    let up = u32::from(v - whole as f32 >= 0.5);
    (whole + up).min(255) as u8
}

/// Detail crops (`(k·size)`² RGB each) as the refinement reads them: `[b, 3k², size, size]`,
/// normalised, channel `c·k² + dy·k + dx` holding sub-pixel `(dx, dy)` of colour `c`.
pub fn detail_tensor(details: &[&[u8]], k: usize, size: usize, device: &Device) -> Tensor<4> {
    let side = k * size;
    let mut data = Vec::with_capacity(details.len() * 3 * side * side);
    for d in details {
        assert_eq!(d.len(), side * side * 3, "detail crop of {side}² RGB");
        for c in 0..3 {
            for dy in 0..k {
                for dx in 0..k {
                    for y in 0..size {
                        let row = (y * k + dy) * side;
                        data.extend((0..size).map(|x| normalise(d[(row + x * k + dx) * 3 + c])));
                    }
                }
            }
        }
    }
    Tensor::from_data(
        TensorData::new(data, [details.len(), 3 * k * k, size, size]),
        device,
    )
}

fn grey16(path: &Path, side: usize) -> Result<Vec<f32>, DataError> {
    let img = image::open(path)
        .map_err(|source| DataError::Image {
            path: path.to_path_buf(),
            source,
        })?
        .into_luma16();
    if img.width() as usize != side || img.height() as usize != side {
        return Err(format_error(
            path,
            format!(
                "target is {}×{}, expected {side}×{side}",
                img.width(),
                img.height()
            ),
        ));
    }
    Ok(img.pixels().map(|p| p.0[0] as f32 / 65535.0).collect())
}

impl Dataset {
    /// Reads `dir` (annotations.json, images/, targets/), resizing images to `input_px`, with
    /// each frame's [`detail_crop`] under its box at `detail_px` when given (the model's
    /// [`CompletionNetConfig::detail_px`](crate::model::CompletionNetConfig::detail_px)).
    /// `limit` keeps the first frames only.
    pub fn load(
        dir: &Path,
        input_px: usize,
        target_px: usize,
        detail_px: Option<usize>,
        limit: Option<usize>,
    ) -> Result<Self, DataError> {
        let path = dir.join("annotations.json");
        let text = std::fs::read_to_string(&path).map_err(|source| DataError::Io {
            path: path.clone(),
            source,
        })?;
        let json: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format_error(&path, e.to_string()))?;
        let images = json["images"]
            .as_array()
            .ok_or_else(|| format_error(&path, "no `images` array"))?;
        let annotations = json["annotations"]
            .as_array()
            .ok_or_else(|| format_error(&path, "no `annotations` array"))?;
        let mut boxes = std::collections::HashMap::new();
        for a in annotations {
            let id = a["image_id"]
                .as_u64()
                .ok_or_else(|| format_error(&path, "annotation without `image_id`"))?;
            let b: Vec<f64> = a["bbox"]
                .as_array()
                .filter(|b| b.len() == 4)
                .ok_or_else(|| {
                    format_error(&path, format!("annotation of image {id}: bad `bbox`"))
                })?
                .iter()
                .map(|v| v.as_f64().unwrap_or(f64::NAN))
                .collect();
            if b.iter().any(|v| !v.is_finite()) {
                return Err(format_error(
                    &path,
                    format!("annotation of image {id}: bad `bbox`"),
                ));
            }
            boxes.insert(id, b);
        }
        let mut examples = Vec::new();
        for im in images.iter().take(limit.unwrap_or(usize::MAX)) {
            let id = im["id"]
                .as_u64()
                .ok_or_else(|| format_error(&path, "image without `id`"))?;
            let file = im["file_name"]
                .as_str()
                .ok_or_else(|| format_error(&path, format!("image {id}: no `file_name`")))?;
            let image_path = dir.join(file);
            let rgb = image::open(&image_path)
                .map_err(|source| DataError::Image {
                    path: image_path.clone(),
                    source,
                })?
                .into_rgb8();
            let (w, h) = rgb.dimensions();
            let point_completion = im["trepan"]["point_completion"]
                .as_array()
                .map(|a| a.iter().filter_map(|v| v.as_f64()).collect())
                .unwrap_or_default();
            let n = target_px * target_px;
            let (bbox, drill, completion) = match boxes.get(&id) {
                Some(b) => {
                    let t = &im["trepan"]["target"];
                    let file = |key: &str| {
                        t[key].as_str().map(|f| dir.join(f)).ok_or_else(|| {
                            format_error(&path, format!("image {id}: box but no `{key}` target"))
                        })
                    };
                    let bbox = NormBox {
                        x0: (b[0] / w as f64) as f32,
                        y0: (b[1] / h as f64) as f32,
                        x1: ((b[0] + b[2]) / w as f64) as f32,
                        y1: ((b[1] + b[3]) / h as f64) as f32,
                    };
                    (
                        Some(bbox),
                        grey16(&file("drill")?, target_px)?,
                        grey16(&file("completion")?, target_px)?,
                    )
                }
                None => (None, vec![0.0; n], vec![0.0; n]),
            };
            let detail = detail_px.map_or_else(Vec::new, |side| {
                detail_crop(rgb.as_raw(), w, h, &bbox.unwrap_or(NormBox::WHOLE), side)
            });
            examples.push(Example {
                image_id: id,
                detail,
                rgb: resize_rgb(rgb.as_raw(), w, h, input_px),
                drill_distance: signed_distance(&drill, target_px),
                bbox,
                drill,
                completion,
                original_size: [w, h],
                point_completion,
            });
        }
        if examples.is_empty() {
            return Err(format_error(&path, "no images"));
        }
        Ok(Self {
            examples,
            input_px,
            target_px,
        })
    }
}

/// Maps RGB bytes to the network's input scale: (v/255 − 0.5)/0.25.
pub fn normalise(v: u8) -> f32 {
    (v as f32 / 255.0 - 0.5) * 4.0
}

/// One draw of the training augmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Augment {
    /// Transpose (swap x and y) first.
    pub transpose: bool,
    /// Then mirror left–right.
    pub flip_x: bool,
    /// Then mirror top–bottom.
    pub flip_y: bool,
    /// Then keep this window of the image (normalised x0, y0, side), scaled back to full size.
    pub crop: [f32; 3],
    /// Added to every channel, fraction of full scale.
    pub brightness: f32,
    /// Contrast factor around mid-grey.
    pub contrast: f32,
}

impl Augment {
    /// No change.
    pub fn identity() -> Self {
        Self {
            transpose: false,
            flip_x: false,
            flip_y: false,
            crop: [0.0, 0.0, 1.0],
            brightness: 0.0,
            contrast: 1.0,
        }
    }

    /// A random draw: any of the 8 flips and quarter turns, a crop keeping 80–100 % of the side
    /// and the whole drilling area, brightness ± 0.1, contrast 0.8–1.2.
    pub fn draw(rng: &mut impl Rng, bbox: Option<&NormBox>) -> Self {
        let side = rng.random_range(0.8f32..=1.0);
        let (mut lo, mut hi) = ([0.0f32; 2], [1.0 - side; 2]);
        if let Some(b) = bbox {
            // The window [o, o + side] must contain [b0, b1] on both axes.
            for (k, (b0, b1)) in [(b.x0, b.x1), (b.y0, b.y1)].into_iter().enumerate() {
                lo[k] = lo[k].max(b1 - side);
                hi[k] = hi[k].min(b0);
            }
        }
        let mut pick = |k: usize| {
            if lo[k] < hi[k] {
                rng.random_range(lo[k]..hi[k])
            } else {
                0.0
            }
        };
        let at = [pick(0), pick(1)];
        let fits = lo[0] <= hi[0] && lo[1] <= hi[1];
        Self {
            transpose: rng.random_bool(0.5),
            flip_x: rng.random_bool(0.5),
            flip_y: rng.random_bool(0.5),
            crop: if fits {
                [at[0], at[1], side]
            } else {
                [0.0, 0.0, 1.0]
            },
            brightness: rng.random_range(-0.1f32..=0.1),
            contrast: rng.random_range(0.8f32..=1.2),
        }
    }

    /// The augmented copy of an example.
    pub fn apply(&self, e: &Example, input_px: usize, target_px: usize) -> Example {
        let dihedral = |x: f32, y: f32| -> (f32, f32) {
            // Source coordinate of an output coordinate (normalised): undo flips, then transpose.
            let x = if self.flip_x { 1.0 - x } else { x };
            let y = if self.flip_y { 1.0 - y } else { y };
            if self.transpose { (y, x) } else { (x, y) }
        };
        let [ox, oy, side] = self.crop;
        let mut rgb = vec![0u8; input_px * input_px * 3];
        for j in 0..input_px {
            for i in 0..input_px {
                let (u, v) = (
                    ox + (i as f32 + 0.5) / input_px as f32 * side,
                    oy + (j as f32 + 0.5) / input_px as f32 * side,
                );
                let (u, v) = dihedral(u, v);
                let sx = ((u * input_px as f32) as usize).min(input_px - 1);
                let sy = ((v * input_px as f32) as usize).min(input_px - 1);
                for c in 0..3 {
                    let s = e.rgb[(sy * input_px + sx) * 3 + c] as f32 / 255.0;
                    let s = (s - 0.5) * self.contrast + 0.5 + self.brightness;
                    rgb[(j * input_px + i) * 3 + c] = (s.clamp(0.0, 1.0) * 255.0).round() as u8;
                }
            }
        }
        // The box: transformed corners, then into the crop window.
        let bbox = e.bbox.map(|b| {
            let (ax, ay) = forward_dihedral(self, b.x0, b.y0);
            let (bx, by) = forward_dihedral(self, b.x1, b.y1);
            NormBox {
                x0: (ax.min(bx) - ox) / side,
                y0: (ay.min(by) - oy) / side,
                x1: (ax.max(bx) - ox) / side,
                y1: (ay.max(by) - oy) / side,
            }
        });
        // Targets and the detail are crops by the box, so only the flips and the transpose act
        // on them (the crop window moves the box, not what lies under it).
        let map = |m: &[f32]| dihedral_square(self, m, target_px, 1);
        let detail_side = (e.detail.len() / 3).isqrt();
        let detail = dihedral_square(self, &e.detail, detail_side, 3)
            .into_iter()
            .map(|v| {
                let s = (v as f32 / 255.0 - 0.5) * self.contrast + 0.5 + self.brightness;
                (s.clamp(0.0, 1.0) * 255.0).round() as u8
            })
            .collect();
        Example {
            image_id: e.image_id,
            detail,
            rgb,
            bbox,
            drill: map(&e.drill),
            completion: map(&e.completion),
            drill_distance: map(&e.drill_distance),
            original_size: e.original_size,
            point_completion: e.point_completion.clone(),
        }
    }
}

/// A square `side`² map of `channels` values per pixel under the flips and the transpose.
fn dihedral_square<T: Copy + Default>(
    a: &Augment,
    m: &[T],
    side: usize,
    channels: usize,
) -> Vec<T> {
    let mut out = vec![T::default(); side * side * channels];
    for j in 0..side {
        for i in 0..side {
            let (mut x, mut y) = (i, j);
            if a.flip_x {
                x = side - 1 - x;
            }
            if a.flip_y {
                y = side - 1 - y;
            }
            if a.transpose {
                std::mem::swap(&mut x, &mut y);
            }
            let (to, from) = ((j * side + i) * channels, (y * side + x) * channels);
            out[to..to + channels].copy_from_slice(&m[from..from + channels]);
        }
    }
    out
}

/// Where a source point (normalised) goes under the flips and the transpose.
fn forward_dihedral(a: &Augment, x: f32, y: f32) -> (f32, f32) {
    let (x, y) = if a.transpose { (y, x) } else { (x, y) };
    (
        if a.flip_x { 1.0 - x } else { x },
        if a.flip_y { 1.0 - y } else { y },
    )
}

/// A batch as tensors.
#[derive(Debug, Clone)]
pub struct Batch {
    /// Images `[b, 3, input, input]`, normalised.
    pub images: Tensor<4>,
    /// Boxes, `None` where nothing is cut.
    pub boxes: Vec<Option<NormBox>>,
    /// Drill mask targets `[b, target, target]`.
    pub drill: Tensor<3>,
    /// Completion targets `[b, target, target]`.
    pub completion: Tensor<3>,
    /// Signed distance maps of the drill mask `[b, target, target]`.
    pub drill_distance: Tensor<3>,
    /// 1 for frames with a box, 0 without `[b]`.
    pub has_box: Tensor<1>,
    /// The frames' detail under their boxes ([`detail_tensor`]), for a model that reads it.
    pub detail: Option<Tensor<4>>,
}

/// Image tensor `[b, 3, side, side]` of RGB images.
pub fn images_tensor(rgbs: &[&[u8]], side: usize, device: &Device) -> Tensor<4> {
    let mut data = Vec::with_capacity(rgbs.len() * 3 * side * side);
    for rgb in rgbs {
        for c in 0..3 {
            data.extend(rgb.chunks_exact(3).map(|p| normalise(p[c])));
        }
    }
    Tensor::from_data(TensorData::new(data, [rgbs.len(), 3, side, side]), device)
}

impl Batch {
    /// Stacks examples (already augmented) into tensors; `detail` is the model's
    /// `refine_detail`, when it reads the frame (the examples then carry their detail crops).
    pub fn new(
        examples: &[Example],
        input_px: usize,
        target_px: usize,
        detail: Option<usize>,
        device: &Device,
    ) -> Self {
        let b = examples.len();
        let maps = |f: &dyn Fn(&Example) -> &[f32]| {
            let data: Vec<f32> = examples.iter().flat_map(|e| f(e).iter().copied()).collect();
            Tensor::<3>::from_data(TensorData::new(data, [b, target_px, target_px]), device)
        };
        let rgbs: Vec<&[u8]> = examples.iter().map(|e| e.rgb.as_slice()).collect();
        let details: Vec<&[u8]> = examples.iter().map(|e| e.detail.as_slice()).collect();
        Self {
            detail: detail.map(|k| detail_tensor(&details, k, target_px, device)),
            images: images_tensor(&rgbs, input_px, device),
            boxes: examples.iter().map(|e| e.bbox).collect(),
            drill: maps(&|e| &e.drill),
            completion: maps(&|e| &e.completion),
            drill_distance: maps(&|e| &e.drill_distance),
            has_box: Tensor::from_data(
                TensorData::new(
                    examples
                        .iter()
                        .map(|e| if e.bbox.is_some() { 1.0f32 } else { 0.0 })
                        .collect(),
                    [b],
                ),
                device,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use trepan_core::perception::{PixelBox, crop_resize};

    /// The crop as first written, sample by sample: what [`detail_crop`] must equal.
    fn detail_crop_by_sample(
        rgb: &[u8],
        width: u32,
        height: u32,
        bbox: &NormBox,
        side: usize,
    ) -> Vec<u8> {
        let (w, h) = (width as usize, height as usize);
        let source = |a: f32, b: f32, n: usize, i: usize| {
            let u = a + (i as f32 + 0.5) / side as f32 * (b - a);
            let s = (u * n as f32 - 0.5).clamp(0.0, n as f32 - 1.0);
            let k = s.floor() as usize;
            (k, (k + 1).min(n - 1), s - k as f32)
        };
        let mut out = vec![0u8; side * side * 3];
        for j in 0..side {
            let (y0, y1, fy) = source(bbox.y0, bbox.y1, h, j);
            for i in 0..side {
                let (x0, x1, fx) = source(bbox.x0, bbox.x1, w, i);
                for c in 0..3 {
                    let p = |x: usize, y: usize| rgb[(y * w + x) * 3 + c] as f32;
                    let v = (p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy)
                        + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy;
                    out[(j * side + i) * 3 + c] = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        out
    }

    #[test]
    fn the_crop_equals_the_sample_by_sample_one_bit_for_bit() {
        let (w, h) = (300u32, 280u32);
        let rgb: Vec<u8> = (0..w * h * 3)
            .map(|k| ((k * 7919 + k / 977) % 256) as u8)
            .collect();
        let boxes = [
            NormBox::WHOLE,
            NormBox {
                x0: 0.21,
                y0: 0.173,
                x1: 0.79,
                y1: 0.861,
            },
            NormBox {
                x0: -0.05,
                y0: 0.9,
                x1: 0.4,
                y1: 1.2,
            },
        ];
        for bbox in &boxes {
            for side in [1, 7, 192, 256] {
                assert_eq!(
                    detail_crop(&rgb, w, h, bbox, side),
                    detail_crop_by_sample(&rgb, w, h, bbox, side),
                    "{bbox:?} at {side}"
                );
            }
        }
        for v in [
            0.0, 0.49999997, 0.5, 1.5, 2.4999998, 254.5, 254.49998, 255.0, 255.4,
        ] {
            assert_eq!(round_byte(v), v.round().clamp(0.0, 255.0) as u8, "{v}");
        }
    }

    /// A 16 px example whose targets are the crops of full maps by the box.
    fn example(full: &[f32], bbox: PixelBox, side: usize, t: usize) -> Example {
        let crop = crop_resize(full, side as u32, &bbox, t as u32);
        let rgb: Vec<u8> = full.iter().flat_map(|&v| [(v * 255.0) as u8; 3]).collect();
        let nbox = NormBox {
            x0: bbox.x0 as f32 / side as f32,
            y0: bbox.y0 as f32 / side as f32,
            x1: bbox.x1 as f32 / side as f32,
            y1: bbox.y1 as f32 / side as f32,
        };
        Example {
            image_id: 0,
            detail: detail_crop(&rgb, side as u32, side as u32, &nbox, 2 * t),
            rgb,
            bbox: Some(nbox),
            drill_distance: signed_distance(&crop, t),
            drill: crop.clone(),
            completion: crop,
            original_size: [side as u32; 2],
            point_completion: vec![],
        }
    }

    #[test]
    fn the_detail_is_the_frame_under_the_box_folded_to_sub_pixel_channels() {
        let (w, h) = (20u32, 10u32);
        let rgb: Vec<u8> = (0..w * h * 3).map(|k| ((k * 37) % 251) as u8).collect();
        // Over the whole of a square frame at its own size the crop is the frame.
        let square = &rgb[..10 * 10 * 3];
        assert_eq!(detail_crop(square, 10, 10, &NormBox::WHOLE, 10), square);
        // A box on pixel edges, sampled once per pixel, is those pixels.
        let bbox = NormBox {
            x0: 0.25,
            y0: 0.2,
            x1: 0.65,
            y1: 1.0,
        };
        let crop = detail_crop(&rgb, w, h, &bbox, 8);
        for j in 0..8 {
            for i in 0..8 {
                let src = ((2 + j) * w as usize + 5 + i) * 3;
                assert_eq!(
                    crop[(j * 8 + i) * 3..(j * 8 + i + 1) * 3],
                    rgb[src..src + 3]
                );
            }
        }
        // Folded at k = 2 into a 4² crop: channel c·4 + dy·2 + dx of pixel (x, y) is
        // sub-pixel (2x + dx, 2y + dy) of colour c.
        let t = detail_tensor(&[&crop], 2, 4, &Device::flex());
        assert_eq!(t.dims(), [1, 12, 4, 4]);
        let v = t.into_data().try_to_vec::<f32>().unwrap();
        for (c, dy, dx, y, x) in [(0, 0, 0, 0, 0), (1, 1, 0, 2, 3), (2, 1, 1, 3, 1)] {
            let got = v[((c * 4 + dy * 2 + dx) * 4 + y) * 4 + x];
            let want = normalise(crop[((2 * y + dy) * 8 + 2 * x + dx) * 3 + c]);
            assert_eq!(got, want, "c {c} dy {dy} dx {dx} y {y} x {x}");
        }
    }

    #[test]
    fn flips_and_turns_move_image_box_and_targets_together() {
        let side = 16;
        // An asymmetric ramp inside the box (2..12, 4..10), zero outside.
        let mut full = vec![0.0f32; side * side];
        for y in 4..10 {
            for x in 2..12 {
                full[y * side + x] = (1 + x + 3 * y) as f32 / 64.0;
            }
        }
        let bbox = PixelBox {
            x0: 2,
            y0: 4,
            x1: 12,
            y1: 10,
        };
        let e = example(&full, bbox, side, 8);
        for code in 0..8 {
            let a = Augment {
                transpose: code & 1 != 0,
                flip_x: code & 2 != 0,
                flip_y: code & 4 != 0,
                ..Augment::identity()
            };
            let out = a.apply(&e, side, 8);
            // The reference: transform the full map, then crop by the transformed box.
            let mut moved = vec![0.0f32; side * side];
            for j in 0..side {
                for i in 0..side {
                    let (u, v) = (
                        (i as f32 + 0.5) / side as f32,
                        (j as f32 + 0.5) / side as f32,
                    );
                    let (x, y) = {
                        let x = if a.flip_x { 1.0 - u } else { u };
                        let y = if a.flip_y { 1.0 - v } else { v };
                        if a.transpose { (y, x) } else { (x, y) }
                    };
                    moved[j * side + i] =
                        full[(y * side as f32) as usize * side + (x * side as f32) as usize];
                }
            }
            let b = out.bbox.unwrap();
            let px = |v: f32| (v * side as f32).round() as u32;
            let moved_box = PixelBox {
                x0: px(b.x0),
                y0: px(b.y0),
                x1: px(b.x1),
                y1: px(b.y1),
            };
            assert_eq!(
                trepan_core::perception::bbox_of_nonzero(&moved, side as u32),
                Some(moved_box),
                "box, transform {code}"
            );
            let expected = crop_resize(&moved, side as u32, &moved_box, 8);
            for (g, x) in out.completion.iter().zip(&expected) {
                assert!((g - x).abs() < 1e-6, "target, transform {code}: {g} vs {x}");
            }
            // Image pixels moved the same way (grey value of the map).
            for (k, m) in moved.iter().enumerate() {
                assert_eq!(out.rgb[3 * k], (m * 255.0) as u8, "image, transform {code}");
            }
            // The detail is the moved image under the moved box.
            let expected = detail_crop(&out.rgb, side as u32, side as u32, &b, 16);
            assert_eq!(out.detail.len(), expected.len());
            for (g, x) in out.detail.iter().zip(&expected) {
                assert!(g.abs_diff(*x) <= 1, "detail, transform {code}: {g} vs {x}");
            }
        }
    }

    #[test]
    fn random_crops_keep_the_drilling_area() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let b = NormBox {
            x0: 0.15,
            y0: 0.2,
            x1: 0.85,
            y1: 0.8,
        };
        for _ in 0..200 {
            let a = Augment::draw(&mut rng, Some(&b));
            let [ox, oy, s] = a.crop;
            assert!(ox <= b.x0 && oy <= b.y0 && ox + s >= b.x1 - 1e-6 && oy + s >= b.y1 - 1e-6);
            assert!((0.8..=1.2).contains(&a.contrast));
        }
    }

    #[test]
    fn missing_and_corrupt_datasets_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let e = Dataset::load(dir.path(), 64, 16, None, None).unwrap_err();
        assert!(e.to_string().contains("annotations.json"), "{e}");
        std::fs::write(dir.path().join("annotations.json"), "{\"images\": 3}").unwrap();
        let e = Dataset::load(dir.path(), 64, 16, None, None).unwrap_err();
        assert!(e.to_string().contains("no `images` array"), "{e}");
        std::fs::write(
            dir.path().join("annotations.json"),
            r#"{"images":[{"id":0,"file_name":"images/0.png"}],"annotations":[]}"#,
        )
        .unwrap();
        let e = Dataset::load(dir.path(), 64, 16, None, None).unwrap_err();
        assert!(e.to_string().contains("images/0.png"), "{e}");
    }
}
