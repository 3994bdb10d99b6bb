//! The camera's sensor and lens: pixel noise and defocus blur, applied to a rendered image.

use rand::Rng;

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

/// Zero-mean pixel noise of one standard deviation (a fraction of full scale), for RGB images.
///
/// The noise is the sum of four uniform bytes of one random word per value (Irwin–Hall, close
/// to Gaussian and far cheaper than a normal draw, which counts at 60 frames a second). A
/// value's noisy result depends only on the value and the four bytes' sum, so it is read from
/// a table made once per camera: the same bytes as computing it per value, without the
/// floating-point rounding in the loop.
#[derive(Debug, Clone)]
pub struct PixelNoise {
    /// `[value][sum of the four bytes]`: the noisy value.
    table: Vec<u8>,
    /// One random word per value of the last image, reused.
    words: Vec<u8>,
}

/// Sums of four bytes: 0..=1020.
const SUMS: usize = 4 * 255 + 1;

impl PixelNoise {
    /// Noise of standard deviation `std` (fraction of full scale); `None` for none (`std` ≤ 0).
    pub fn new(std: f64) -> Option<Self> {
        if std <= 0.0 {
            return None;
        }
        // Four uniforms on 0..=255 sum to mean 510 with variance 4 · (256² − 1) / 12.
        let scale = std * 255.0 / (4.0 * (256.0f64 * 256.0 - 1.0) / 12.0).sqrt();
        let mut table = Vec::with_capacity(256 * SUMS);
        for v in 0..256u32 {
            for sum in 0..SUMS as u32 {
                table.push(noisy(v as u8, sum, scale));
            }
        }
        Some(Self {
            table,
            words: Vec::new(),
        })
    }

    /// Adds the noise to every value of `rgb`, one 32-bit word of `rng` per value in order.
    pub fn apply(&mut self, rgb: &mut [u8], rng: &mut impl Rng) {
        // A block generator fills bytes word by word, little-endian: the words `random::<u32>()`
        // would give one at a time.
        self.words.resize(4 * rgb.len(), 0);
        rng.fill_bytes(&mut self.words);
        for (v, w) in rgb.iter_mut().zip(self.words.chunks_exact(4)) {
            let sum = u32::from(w[0]) + u32::from(w[1]) + u32::from(w[2]) + u32::from(w[3]);
            *v = self.table[usize::from(*v) * SUMS + sum as usize];
        }
    }
}

/// `v` moved by `(sum − 510) · scale`, rounded and clamped to a byte.
fn noisy(v: u8, sum: u32, scale: f64) -> u8 {
    (v as f64 + (sum as f64 - 510.0) * scale)
        .round()
        .clamp(0.0, 255.0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    use rand_chacha::ChaCha8Rng;

    #[test]
    fn noise_has_the_asked_spread_and_no_bias() {
        let mut img = vec![128u8; 300_000];
        PixelNoise::new(0.02)
            .unwrap()
            .apply(&mut img, &mut ChaCha8Rng::seed_from_u64(1));
        let n = img.len() as f64;
        let mean = img.iter().map(|&v| v as f64).sum::<f64>() / n;
        let sd = (img.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!((mean - 128.0).abs() < 0.05, "{mean}");
        assert!((sd - 0.02 * 255.0).abs() < 0.15, "{sd}");
    }

    /// The table gives the bytes of computing each value on its own from one word of the
    /// generator each, image after image (the stream stays in step).
    #[test]
    fn the_table_gives_what_each_value_computed_alone_gives() {
        for (std, seed) in [(0.01, 1), (0.02, 7), (0.2, 3)] {
            let scale = std * 255.0 / (4.0 * (256.0f64 * 256.0 - 1.0) / 12.0).sqrt();
            let mut noise = PixelNoise::new(std).unwrap();
            let (mut a, mut b) = (
                ChaCha8Rng::seed_from_u64(seed),
                ChaCha8Rng::seed_from_u64(seed),
            );
            for len in [300 * 300 * 3, 7, 0, 1234] {
                let img: Vec<u8> = (0..len).map(|k| (k * 37 % 256) as u8).collect();
                let mut by_table = img.clone();
                noise.apply(&mut by_table, &mut a);
                let alone: Vec<u8> = img
                    .iter()
                    .map(|&v| {
                        let word: u32 = b.random();
                        let sum = (word & 0xff)
                            + ((word >> 8) & 0xff)
                            + ((word >> 16) & 0xff)
                            + (word >> 24);
                        noisy(v, sum, scale)
                    })
                    .collect();
                assert_eq!(by_table, alone, "std {std}, {len} values");
            }
        }
        assert!(PixelNoise::new(0.0).is_none());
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
