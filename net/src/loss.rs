//! The training loss (paper §IV-B; docs/network.md): L = L_bb + L_drill + L_com.
//!
//! - L_bb = (L_loc + L_conf) / N: smooth-L1 localisation over the N default boxes matched to a
//!   truth (N = 1 when none is), cross-entropy confidence over the matched boxes and the
//!   hardest negatives (3 per positive, at least 3 per image so frames without a drilling area
//!   still teach "nothing here").
//! - L_drill = α·dice + (1 − α)·boundary on the drill channel, α = max(0.01, 1 − 0.01·epoch);
//!   the boundary term is the mean of the predicted mask times the truth's signed distance
//!   map (Kervadec et al. 2019), distances in units of the crop side.
//! - L_com = the mean squared error of the completion channel over the crop, times a weight,
//!   plus (optionally, weight 0 by default) the mean relative error |p − g| / g over the
//!   pixels the MAPE counts (g ≥ 5 %): the squared error alone barely sees a 0.05 error on a
//!   0.08-deep groove edge, which is 60 % to the MAPE.
//!
//! L_drill and L_com are averaged over the frames that have a drilling area.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Tensor, TensorData};

use crate::boxes::{NormBox, encode, match_priors};

/// The multi-box loss's knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultiboxParams {
    /// IoU at which a default box matches the truth.
    pub match_iou: f32,
    /// Hard negatives per positive.
    pub negatives_per_positive: usize,
}

impl Default for MultiboxParams {
    fn default() -> Self {
        Self {
            match_iou: 0.5,
            negatives_per_positive: 3,
        }
    }
}

/// Smooth-L1 elementwise: x²/2 for |x| < 1, |x| − 1/2 beyond.
pub fn smooth_l1<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let a = x.abs();
    let q = a.clone().clamp_max(1.0);
    q.clone() * q.clone() * 0.5 + (a - q)
}

/// L_bb for a batch: `loc` `[b, p, 4]`, `conf` `[b, p, 2]` against one optional truth per
/// image. Returns a scalar `[1]`.
pub fn multibox_loss(
    loc: Tensor<3>,
    conf: Tensor<3>,
    truths: &[Option<NormBox>],
    priors: &[NormBox],
    params: MultiboxParams,
) -> Tensor<1> {
    let [b, p, _] = loc.dims();
    assert_eq!(b, truths.len(), "one truth per image");
    assert_eq!(p, priors.len(), "one output per default box");
    let device = loc.device();
    let mut labels = vec![0.0f32; b * p];
    let mut targets = vec![0.0f32; b * p * 4];
    for (i, truth) in truths.iter().enumerate() {
        if let Some(t) = truth {
            for (k, positive) in match_priors(t, priors, params.match_iou)
                .into_iter()
                .enumerate()
            {
                if positive {
                    labels[i * p + k] = 1.0;
                    targets[(i * p + k) * 4..(i * p + k + 1) * 4]
                        .copy_from_slice(&encode(t, &priors[k]));
                }
            }
        }
    }
    let positives: usize = labels.iter().filter(|&&l| l > 0.0).count();
    let label_t = Tensor::<2>::from_data(TensorData::new(labels.clone(), [b, p]), &device);
    let one_hot = Tensor::stack::<3>(vec![label_t.clone().neg() + 1.0, label_t.clone()], 2);
    let ce = (log_softmax(conf, 2) * one_hot)
        .sum_dim(2)
        .neg()
        .reshape([b, p]);

    // Hard negatives: the background boxes the network is most wrong about.
    let values = ce
        .clone()
        .detach()
        .into_data()
        .try_to_vec::<f32>()
        .expect("f32 losses");
    let mut chosen = labels.clone();
    for i in 0..b {
        let row = i * p..(i + 1) * p;
        let pos = labels[row.clone()].iter().filter(|&&l| l > 0.0).count();
        let mut negatives: Vec<usize> = row.clone().filter(|&k| labels[k] == 0.0).collect();
        let take = (params.negatives_per_positive * pos.max(1)).min(negatives.len());
        negatives.sort_by(|&x, &y| values[y].total_cmp(&values[x]).then(x.cmp(&y)));
        for &k in &negatives[..take] {
            chosen[k] = 1.0;
        }
    }
    let chosen = Tensor::<2>::from_data(TensorData::new(chosen, [b, p]), &device);
    let target_t = Tensor::<3>::from_data(TensorData::new(targets, [b, p, 4]), &device);
    let l_conf = (ce * chosen).sum();
    let l_loc = (smooth_l1(loc - target_t) * label_t.unsqueeze_dim::<3>(2)).sum();
    (l_loc + l_conf) / positives.max(1) as f32
}

/// Dice loss per image, 1 − (2Σpg + 1)/(Σp + Σg + 1), of `pred` and `truth` `[b, h, w]`: `[b]`.
pub fn dice_loss(pred: Tensor<3>, truth: Tensor<3>) -> Tensor<1> {
    let [b, h, w] = pred.dims();
    let p = pred.reshape([b, h * w]);
    let g = truth.reshape([b, h * w]);
    let inter = (p.clone() * g.clone()).sum_dim(1);
    let total = p.sum_dim(1) + g.sum_dim(1);
    (inter * 2.0 + 1.0)
        .div(total + 1.0)
        .neg()
        .add_scalar(1.0)
        .reshape([b])
}

/// Boundary loss per image: mean(pred · φ) with φ the truth's signed distance map `[b, h, w]`
/// (from [`signed_distance`]): `[b]`.
pub fn boundary_loss(pred: Tensor<3>, distance: Tensor<3>) -> Tensor<1> {
    let [b, h, w] = pred.dims();
    (pred * distance)
        .reshape([b, h * w])
        .mean_dim(1)
        .reshape([b])
}

/// Per-image mean squared error of `[b, h, w]` maps: `[b]`.
pub fn l2_loss(pred: Tensor<3>, truth: Tensor<3>) -> Tensor<1> {
    let [b, h, w] = pred.dims();
    let e = pred - truth;
    (e.clone() * e).reshape([b, h * w]).mean_dim(1).reshape([b])
}

/// Per-image mean relative error |pred − truth| / truth of `[b, h, w]` maps over the pixels
/// whose truth is at least `floor` (0 for an image with none): `[b]`.
pub fn relative_error_loss(pred: Tensor<3>, truth: Tensor<3>, floor: f32) -> Tensor<1> {
    let [b, h, w] = pred.dims();
    let counted = truth.clone().greater_equal_elem(floor).float();
    let relative = (pred - truth.clone()).abs() / truth.clamp_min(floor) * counted.clone();
    let sum = relative.reshape([b, h * w]).sum_dim(1).reshape([b]);
    let count = counted.reshape([b, h * w]).sum_dim(1).reshape([b]);
    sum / count.clamp_min(1.0)
}

/// The dice weight of L_drill at an epoch: max(0.01, 1 − 0.01·epoch).
pub fn dice_weight(epoch: usize) -> f32 {
    (1.0 - 0.01 * epoch as f32).max(0.01)
}

/// Signed distance map of the mask `mask ≥ 0.5` (`side`×`side`), in units of the side:
/// distance to the nearest mask pixel outside it, minus the distance to the nearest non-mask
/// pixel inside it (0 everywhere when the mask is empty or full). Two-pass chamfer with 1 and
/// √2 steps.
pub fn signed_distance(mask: &[f32], side: usize) -> Vec<f32> {
    let inside: Vec<bool> = mask.iter().map(|&v| v >= 0.5).collect();
    let count = inside.iter().filter(|&&v| v).count();
    if count == 0 || count == inside.len() {
        return vec![0.0; mask.len()];
    }
    let to_inside = chamfer(&inside, side);
    let outside: Vec<bool> = inside.iter().map(|v| !v).collect();
    let to_outside = chamfer(&outside, side);
    inside
        .iter()
        .enumerate()
        .map(|(k, &is_in)| {
            if is_in {
                -to_outside[k] / side as f32
            } else {
                to_inside[k] / side as f32
            }
        })
        .collect()
}

/// Distance of every pixel to the nearest `true` pixel (0 on them).
fn chamfer(seed: &[bool], side: usize) -> Vec<f32> {
    const DIAGONAL: f32 = std::f32::consts::SQRT_2;
    let mut d: Vec<f32> = seed
        .iter()
        .map(|&s| if s { 0.0 } else { f32::INFINITY })
        .collect();
    let at = |d: &[f32], x: isize, y: isize| -> f32 {
        if x < 0 || y < 0 || x >= side as isize || y >= side as isize {
            f32::INFINITY
        } else {
            d[y as usize * side + x as usize]
        }
    };
    for y in 0..side as isize {
        for x in 0..side as isize {
            let k = y as usize * side + x as usize;
            let best = (at(&d, x - 1, y) + 1.0)
                .min(at(&d, x, y - 1) + 1.0)
                .min(at(&d, x - 1, y - 1) + DIAGONAL)
                .min(at(&d, x + 1, y - 1) + DIAGONAL);
            d[k] = d[k].min(best);
        }
    }
    for y in (0..side as isize).rev() {
        for x in (0..side as isize).rev() {
            let k = y as usize * side + x as usize;
            let best = (at(&d, x + 1, y) + 1.0)
                .min(at(&d, x, y + 1) + 1.0)
                .min(at(&d, x + 1, y + 1) + DIAGONAL)
                .min(at(&d, x - 1, y + 1) + DIAGONAL);
            d[k] = d[k].min(best);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    fn scalar(t: Tensor<1>) -> f32 {
        t.into_data().try_to_vec::<f32>().unwrap()[0]
    }

    fn t3(v: Vec<f32>, shape: [usize; 3]) -> Tensor<3> {
        Tensor::from_data(TensorData::new(v, shape), &Device::flex())
    }

    #[test]
    fn smooth_l1_by_hand() {
        let x = Tensor::<1>::from_data(
            TensorData::new(vec![-2.0f32, -0.5, 0.0, 0.4, 3.0], [5]),
            &Device::flex(),
        );
        let got = smooth_l1(x).into_data().try_to_vec::<f32>().unwrap();
        for (g, e) in got.iter().zip([1.5, 0.125, 0.0, 0.08, 2.5]) {
            assert!((g - e).abs() < 1e-6, "{g} vs {e}");
        }
    }

    #[test]
    fn multibox_by_hand() {
        // Two default boxes, one image; the truth is exactly box 0 (a positive), box 1 is far
        // (a negative, mined since 3 × 1 ≥ 1 negative exists).
        let priors = [
            NormBox::from_centre(0.5, 0.5, 0.4, 0.4),
            NormBox::from_centre(0.1, 0.1, 0.1, 0.1),
        ];
        let truth = NormBox::from_centre(0.5, 0.5, 0.4, 0.4);
        // Box 0 regresses (1, 0, 0, -2): smooth-L1 0.5 + 0 + 0 + 1.5 = 2.
        let loc = t3(vec![1.0, 0.0, 0.0, -2.0, 0.3, 0.3, 0.3, 0.3], [1, 2, 4]);
        // Logits: box 0 (0, ln 3) → p(area) = 3/4, CE = ln(4/3); box 1 (0, 0) → CE = ln 2.
        let conf = t3(vec![0.0, 3f32.ln(), 0.0, 0.0], [1, 2, 2]);
        let got = scalar(multibox_loss(
            loc,
            conf,
            &[Some(truth)],
            &priors,
            MultiboxParams::default(),
        ));
        let expected = 2.0 + (4.0f32 / 3.0).ln() + 2f32.ln();
        assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
    }

    #[test]
    fn multibox_without_truth_divides_by_one_and_mines_the_worst() {
        let priors: Vec<NormBox> = (0..5)
            .map(|k| NormBox::from_centre(0.1 + 0.2 * k as f32, 0.5, 0.1, 0.1))
            .collect();
        let loc = t3(vec![5.0; 20], [1, 5, 4]);
        // Background logit 0, area logits 0..4: CE = ln(1 + e^a); the three worst are a = 4, 3, 2.
        let conf = t3((0..5).flat_map(|a| [0.0, a as f32]).collect(), [1, 5, 2]);
        let got = scalar(multibox_loss(
            loc,
            conf,
            &[None],
            &priors,
            MultiboxParams::default(),
        ));
        let expected: f32 = [4.0f32, 3.0, 2.0]
            .iter()
            .map(|a| (1.0 + a.exp()).ln())
            .sum();
        assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
    }

    #[test]
    fn dice_boundary_and_l2_by_hand() {
        // 2×2 maps: pred (1, 0.5, 0, 0), truth (1, 1, 0, 0).
        let pred = t3(vec![1.0, 0.5, 0.0, 0.0], [1, 2, 2]);
        let truth = t3(vec![1.0, 1.0, 0.0, 0.0], [1, 2, 2]);
        // Dice: 1 − (2·1.5 + 1)/(1.5 + 2 + 1) = 1 − 4/4.5.
        let d = scalar(dice_loss(pred.clone(), truth.clone()));
        assert!((d - (1.0 - 4.0 / 4.5)).abs() < 1e-6);
        // L2: (0 + 0.25 + 0 + 0)/4.
        assert!((scalar(l2_loss(pred.clone(), truth)) - 0.0625).abs() < 1e-7);
        // Boundary with φ = (−1, −1, 1, 1): (−1 − 0.5 + 0 + 0)/4.
        let phi = t3(vec![-1.0, -1.0, 1.0, 1.0], [1, 2, 2]);
        assert!((scalar(boundary_loss(pred, phi)) + 0.375).abs() < 1e-7);
        assert_eq!(dice_weight(0), 1.0);
        assert!((dice_weight(30) - 0.7).abs() < 1e-6);
        assert_eq!(dice_weight(500), 0.01);
    }

    #[test]
    fn relative_error_by_hand() {
        // Two 2×2 images. First: truth (0.5, 0.1, 0.02, 0), pred (0.4, 0.15, 0.5, 0.3): the
        // pixels ≥ 0.05 are 0.5 and 0.1, errors 0.1/0.5 and 0.05/0.1 → (0.2 + 0.5)/2.
        // Second: nothing ≥ 0.05 → 0, whatever the prediction.
        let pred = t3(vec![0.4, 0.15, 0.5, 0.3, 0.9, 0.9, 0.9, 0.9], [2, 2, 2]);
        let truth = t3(vec![0.5, 0.1, 0.02, 0.0, 0.0, 0.01, 0.04, 0.0], [2, 2, 2]);
        let got = relative_error_loss(pred, truth, 0.05)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!((got[0] - 0.35).abs() < 1e-6, "{got:?}");
        assert_eq!(got[1], 0.0);
    }

    #[test]
    fn signed_distance_by_hand() {
        // A 4×4 mask with its left column set.
        let mut mask = vec![0.0f32; 16];
        for y in 0..4 {
            mask[y * 4] = 1.0;
        }
        let phi = signed_distance(&mask, 4);
        // Inside: 1 px to the nearest outside pixel; outside: 1, 2, 3 px to the column.
        for y in 0..4 {
            assert_eq!(phi[y * 4], -0.25);
            assert_eq!(phi[y * 4 + 1], 0.25);
            assert_eq!(phi[y * 4 + 2], 0.5);
            assert_eq!(phi[y * 4 + 3], 0.75);
        }
        assert_eq!(signed_distance(&[0.0; 16], 4), vec![0.0; 16]);
        // Diagonal steps count √2.
        let mut dot = vec![0.0f32; 9];
        dot[4] = 1.0;
        let phi = signed_distance(&dot, 3);
        assert!((phi[0] - std::f32::consts::SQRT_2 / 3.0).abs() < 1e-6);
        assert_eq!(phi[4], -1.0 / 3.0);
    }
}
