//! The camera's sensor and lens: pixel noise and defocus blur, applied to a rendered image.

use rand::{Rng, RngExt};

/// Blurs an RGB image with a box of radius `r` pixels (separable, edges clamped): defocus.
pub fn box_blur(rgb: &mut [u8], width: u32, height: u32, r: u32) {
    if r == 0 {
        return;
    }
    let (w, h, r) = (width as usize, height as usize, r as i64);
    let mut tmp = vec![0u8; rgb.len()];
    let pass = |src: &[u8], dst: &mut [u8], horizontal: bool| {
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let mut sum = 0u32;
                    for d in -r..=r {
                        let (sx, sy) = if horizontal {
                            ((x as i64 + d).clamp(0, w as i64 - 1) as usize, y)
                        } else {
                            (x, (y as i64 + d).clamp(0, h as i64 - 1) as usize)
                        };
                        sum += src[3 * (sy * w + sx) + c] as u32;
                    }
                    dst[3 * (y * w + x) + c] = (sum as f64 / (2 * r + 1) as f64).round() as u8;
                }
            }
        }
    };
    pass(rgb, &mut tmp, true);
    pass(&tmp, rgb, false);
}

/// Adds zero-mean noise of standard deviation `std` (fraction of full scale) to an RGB image.
///
/// The noise is the sum of four uniform bytes of one random word per value (Irwin–Hall, close
/// to Gaussian and far cheaper than a normal draw, which counts at 60 frames a second).
pub fn add_noise(rgb: &mut [u8], std: f64, rng: &mut impl Rng) {
    if std <= 0.0 {
        return;
    }
    // Four uniforms on 0..=255 sum to mean 510 with variance 4 · (256² − 1) / 12.
    let scale = std * 255.0 / (4.0 * (256.0f64 * 256.0 - 1.0) / 12.0).sqrt();
    for v in rgb {
        let word: u32 = rng.random();
        let sum = (word & 0xff) + ((word >> 8) & 0xff) + ((word >> 16) & 0xff) + (word >> 24);
        *v = (*v as f64 + (sum as f64 - 510.0) * scale)
            .round()
            .clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_has_the_asked_spread_and_no_bias() {
        let mut img = vec![128u8; 300_000];
        add_noise(
            &mut img,
            0.02,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        );
        let n = img.len() as f64;
        let mean = img.iter().map(|&v| v as f64).sum::<f64>() / n;
        let sd = (img.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!((mean - 128.0).abs() < 0.05, "{mean}");
        assert!((sd - 0.02 * 255.0).abs() < 0.15, "{sd}");
    }

    #[test]
    fn box_blur_spreads_a_point_and_keeps_flat_regions() {
        let (w, h) = (9u32, 9u32);
        let mut img = vec![0u8; (w * h * 3) as usize];
        let centre = 3 * (4 * w + 4) as usize;
        img[centre] = 255;
        box_blur(&mut img, w, h, 1);
        // 255 spread over a 3×3 box.
        assert_eq!(img[centre], 28);
        assert_eq!(img[3 * (3 * w + 3) as usize], 28);
        assert_eq!(img[3 * (2 * w + 2) as usize], 0);
        let mut flat = vec![77u8; (w * h * 3) as usize];
        box_blur(&mut flat, w, h, 2);
        assert!(flat.iter().all(|&v| v == 77));
    }
}
