//! Bilinear upsampling by an integer factor in one pass, as the branch's tensor ops compute it.
//!
//! The branch builds the upsampling from shifts, scalar products, sums, a stack and a reshape
//! (`model::branch::upsample_bilinear`): half a dozen passes over the map and as many buffers.
//! This computes each output from the same products and sum, in the same order, in one pass
//! per axis, so it gives the same bits.

/// Upsamples `[planes, h, w]` (row-major) by `factor` along both axes, columns first, pixel-
/// centre sampling with clamped edges: `[planes, factor·h, factor·w]`.
///
/// # Panics
/// If `input` is not `planes · h · w` long or `factor` is 0.
pub fn upsample_bilinear(
    input: &[f32],
    planes: usize,
    h: usize,
    w: usize,
    factor: usize,
) -> Vec<f32> {
    assert_eq!(input.len(), planes * h * w, "input [planes, h, w]");
    assert!(factor > 0, "an upsampling factor of at least 1");
    let wide = along(input, planes * h, w, 1, factor);
    along(&wide, planes, h, w * factor, factor)
}

/// Upsamples `[outer, n, inner]` along its middle axis: `[outer, factor·n, inner]`. Output
/// `factor·i + k` is `before·(−o) + here·(1 + o)` for offsets `o = (k + ½)/factor − ½ < 0`,
/// else `here·(1 − o) + after·o`, with the neighbours `before` and `after` clamped at the ends.
fn along(input: &[f32], outer: usize, n: usize, inner: usize, factor: usize) -> Vec<f32> {
    let offsets: Vec<f32> = (0..factor)
        .map(|k| (k as f32 + 0.5) / factor as f32 - 0.5)
        .collect();
    let mut out = vec![0.0f32; outer * n * factor * inner];
    for (src, dst) in input
        .chunks_exact(n * inner)
        .zip(out.chunks_exact_mut(n * factor * inner))
    {
        for i in 0..n {
            let here = &src[i * inner..][..inner];
            if n == 1 {
                for k in 0..factor {
                    dst[k * inner..][..inner].copy_from_slice(here);
                }
                continue;
            }
            let before = &src[i.saturating_sub(1) * inner..][..inner];
            let after = &src[(i + 1).min(n - 1) * inner..][..inner];
            for (k, &o) in offsets.iter().enumerate() {
                let row = &mut dst[(i * factor + k) * inner..][..inner];
                if o < 0.0 {
                    let (a, b) = (-o, 1.0 + o);
                    for ((v, &p), &q) in row.iter_mut().zip(before).zip(here) {
                        *v = p * a + q * b;
                    }
                } else {
                    let (a, b) = (1.0 - o, o);
                    for ((v, &p), &q) in row.iter_mut().zip(here).zip(after) {
                        *v = p * a + q * b;
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_stays_a_ramp_and_the_edges_clamp() {
        // Columns 0, 1, 2 upsampled by 2: centres at −¼, ¼, ¾, … of a pixel, the ends
        // clamped; the one row repeated.
        let row = [0.0, 0.25, 0.75, 1.25, 1.75, 2.0];
        let out = upsample_bilinear(&[0.0, 1.0, 2.0], 1, 1, 3, 2);
        assert_eq!(out, [row, row].concat());
        // Rows 0 and 4 of one column by 4: offsets −⅜, −⅛, ⅛, ⅜; the column repeated.
        let out = upsample_bilinear(&[0.0, 4.0], 1, 2, 1, 4);
        let column: Vec<f32> = out.chunks_exact(4).map(|row| row[0]).collect();
        assert_eq!(column, vec![0.0, 0.0, 0.5, 1.5, 2.5, 3.5, 4.0, 4.0]);
        assert!(
            out.chunks_exact(4)
                .all(|row| row.iter().all(|&v| v == row[0]))
        );
    }
}
