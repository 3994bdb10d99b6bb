//! SSD's default boxes, the box encoding, matching and non-maximum suppression, in the image's
//! normalised coordinates (0..1 across the network input, x to the right, y down).

/// An axis-aligned box by its corners, normalised coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormBox {
    /// Left.
    pub x0: f32,
    /// Top.
    pub y0: f32,
    /// Right.
    pub x1: f32,
    /// Bottom.
    pub y1: f32,
}

impl NormBox {
    /// The whole image.
    pub const WHOLE: NormBox = NormBox {
        x0: 0.0,
        y0: 0.0,
        x1: 1.0,
        y1: 1.0,
    };

    /// From centre and size.
    pub fn from_centre(cx: f32, cy: f32, w: f32, h: f32) -> Self {
        Self {
            x0: cx - 0.5 * w,
            y0: cy - 0.5 * h,
            x1: cx + 0.5 * w,
            y1: cy + 0.5 * h,
        }
    }

    /// Centre and size.
    pub fn centre_size(&self) -> [f32; 4] {
        [
            0.5 * (self.x0 + self.x1),
            0.5 * (self.y0 + self.y1),
            self.x1 - self.x0,
            self.y1 - self.y0,
        ]
    }

    fn area(&self) -> f32 {
        (self.x1 - self.x0).max(0.0) * (self.y1 - self.y0).max(0.0)
    }

    /// Intersection over union.
    pub fn iou(&self, other: &NormBox) -> f32 {
        let w = (self.x1.min(other.x1) - self.x0.max(other.x0)).max(0.0);
        let h = (self.y1.min(other.y1) - self.y0.max(other.y0)).max(0.0);
        let inter = w * h;
        let union = self.area() + other.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }

    /// Clipped to the image.
    pub fn clipped(&self) -> Self {
        Self {
            x0: self.x0.clamp(0.0, 1.0),
            y0: self.y0.clamp(0.0, 1.0),
            x1: self.x1.clamp(0.0, 1.0),
            y1: self.y1.clamp(0.0, 1.0),
        }
    }
}

/// SSD's variances of the encoding: centre offsets are divided by 0.1, log sizes by 0.2.
pub const VARIANCES: [f32; 2] = [0.1, 0.2];

/// The default boxes of feature maps of the given sides, level k at scale `scales[k]` (of the
/// image side) with aspect ratios 1, 2 and 1/2 plus a square at √(s_k·s_{k+1}); cells in
/// row-major order, the four boxes of a cell together — the order the heads emit them in.
pub fn default_boxes(sides: &[usize], scales: &[f32]) -> Vec<NormBox> {
    let mut boxes = Vec::new();
    for (k, &side) in sides.iter().enumerate() {
        let s = scales[k];
        let next = scales.get(k + 1).copied().unwrap_or(1.0);
        let shapes = [
            (s, s),
            (s * 2f32.sqrt(), s / 2f32.sqrt()),
            (s / 2f32.sqrt(), s * 2f32.sqrt()),
            ((s * next).sqrt(), (s * next).sqrt()),
        ];
        for y in 0..side {
            for x in 0..side {
                let (cx, cy) = (
                    (x as f32 + 0.5) / side as f32,
                    (y as f32 + 0.5) / side as f32,
                );
                for &(w, h) in &shapes {
                    boxes.push(NormBox::from_centre(cx, cy, w, h));
                }
            }
        }
    }
    boxes
}

/// Boxes per feature-map cell of [`default_boxes`].
pub const BOXES_PER_CELL: usize = 4;

/// The regression target of `truth` against the default box `prior`.
pub fn encode(truth: &NormBox, prior: &NormBox) -> [f32; 4] {
    let [tx, ty, tw, th] = truth.centre_size();
    let [px, py, pw, ph] = prior.centre_size();
    [
        (tx - px) / pw / VARIANCES[0],
        (ty - py) / ph / VARIANCES[0],
        (tw / pw).ln() / VARIANCES[1],
        (th / ph).ln() / VARIANCES[1],
    ]
}

/// The box a regression output `offsets` describes against `prior` (inverse of [`encode`]).
pub fn decode(offsets: &[f32; 4], prior: &NormBox) -> NormBox {
    let [px, py, pw, ph] = prior.centre_size();
    NormBox::from_centre(
        px + offsets[0] * VARIANCES[0] * pw,
        py + offsets[1] * VARIANCES[0] * ph,
        pw * (offsets[2] * VARIANCES[1]).exp(),
        ph * (offsets[3] * VARIANCES[1]).exp(),
    )
}

/// Which default boxes are positives for the one true box: IoU ≥ `threshold`, and always the
/// best-overlapping one (so every truth is matched at least once).
pub fn match_priors(truth: &NormBox, priors: &[NormBox], threshold: f32) -> Vec<bool> {
    let ious: Vec<f32> = priors.iter().map(|p| p.iou(truth)).collect();
    let mut positive: Vec<bool> = ious.iter().map(|&v| v >= threshold).collect();
    if let Some((best, _)) = ious.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) {
        positive[best] = true;
    }
    positive
}

/// Greedy non-maximum suppression: candidates by descending score, dropping any that overlaps
/// a kept one by more than `iou`; at most `keep` results.
pub fn nms(mut candidates: Vec<(NormBox, f32)>, iou: f32, keep: usize) -> Vec<(NormBox, f32)> {
    candidates.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut kept: Vec<(NormBox, f32)> = Vec::new();
    for c in candidates {
        if kept.len() == keep {
            break;
        }
        if kept.iter().all(|k| k.0.iou(&c.0) <= iou) {
            kept.push(c);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_then_decode_is_the_identity() {
        let prior = NormBox::from_centre(0.5, 0.5, 0.4, 0.4);
        let truth = NormBox {
            x0: 0.2,
            y0: 0.25,
            x1: 0.8,
            y1: 0.7,
        };
        let e = encode(&truth, &prior);
        // By hand: centre (0.5, 0.475), size (0.6, 0.45).
        assert!((e[0] - 0.0).abs() < 1e-6);
        assert!((e[1] - (-0.025 / 0.4 / 0.1)).abs() < 1e-5);
        assert!((e[2] - (1.5f32.ln() / 0.2)).abs() < 1e-5);
        let d = decode(&e, &prior);
        for (a, b) in [(d.x0, 0.2), (d.y0, 0.25), (d.x1, 0.8), (d.y1, 0.7)] {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn default_boxes_cover_each_cell_in_head_order() {
        let boxes = default_boxes(&[2, 1], &[0.3, 0.6]);
        assert_eq!(boxes.len(), (4 + 1) * BOXES_PER_CELL);
        // Cell (x 1, y 0) of the first level: its square box is centred at (0.75, 0.25).
        let c = boxes[BOXES_PER_CELL].centre_size();
        assert!((c[0] - 0.75).abs() < 1e-6 && (c[1] - 0.25).abs() < 1e-6);
        assert!((c[2] - 0.3).abs() < 1e-6);
        // The extra square of the last level uses √(0.6·1).
        assert!((boxes[19].centre_size()[2] - 0.6f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn matching_always_takes_the_best_prior() {
        let priors = default_boxes(&[4], &[0.2]);
        let small = NormBox::from_centre(0.1, 0.1, 0.05, 0.05);
        let m = match_priors(&small, &priors, 0.5);
        assert_eq!(m.iter().filter(|&&p| p).count(), 1);
        let exact = priors[5];
        let m = match_priors(&exact, &priors, 0.5);
        assert!(m[5]);
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes() {
        let a = NormBox::from_centre(0.5, 0.5, 0.4, 0.4);
        let b = NormBox::from_centre(0.51, 0.5, 0.4, 0.4);
        let c = NormBox::from_centre(0.1, 0.1, 0.1, 0.1);
        let kept = nms(vec![(b, 0.8), (a, 0.9), (c, 0.3)], 0.45, 10);
        assert_eq!(kept, vec![(a, 0.9), (c, 0.3)]);
        assert_eq!(nms(vec![(a, 0.9), (c, 0.3)], 0.45, 1).len(), 1);
    }
}
