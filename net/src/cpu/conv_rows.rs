//! A direct convolution of any square kernel, stride and padding, with its batch norm folded
//! in, for the layer the 3×3 kernel does not run and burn `flex` runs slowest: the stem's 7×7
//! at stride 2 on the three colour channels, which `flex` computes one output plane and one
//! tap at a time.
//!
//! Per output row, the taps' inputs are gathered into a row of their own (`[taps][width]`,
//! zeros where a tap falls in the padding), and a register tile of 4 channels × 16 pixels
//! sums over the taps as the 3×3 kernel does. It computes the same sums as burn in another
//! order.

#[cfg(target_arch = "x86_64")]
use pulp::x86::V3;
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use super::lanes::Avx2;
use super::lanes::{Lanes, Portable, TILE_CHANNELS, TILE_PIXELS, add_tap, store_tile};

/// A convolution (one group, no dilation) with a per-channel bias, prepared for
/// [`ConvRows::forward`]: the weights repacked by tile.
#[derive(Debug, Clone)]
pub struct ConvRows {
    c_in: usize,
    c_out: usize,
    kernel: usize,
    stride: usize,
    padding: usize,
    /// `[c_out / TILE_CHANNELS (rounded up)][c_in · kernel²][TILE_CHANNELS]`, missing channels 0.
    packed: Vec<f32>,
    bias: Vec<f32>,
}

impl ConvRows {
    /// From weights `[c_out, c_in, kernel, kernel]` (row-major), a bias per output channel,
    /// the stride and the zero padding on every side.
    ///
    /// # Panics
    /// If the lengths do not match, or the kernel or the stride is 0.
    pub fn new(
        weight: &[f32],
        bias: Vec<f32>,
        (c_in, c_out): (usize, usize),
        kernel: usize,
        stride: usize,
        padding: usize,
    ) -> Self {
        assert!(
            kernel > 0 && stride > 0,
            "a kernel and a stride of at least 1"
        );
        let taps = c_in * kernel * kernel;
        assert_eq!(weight.len(), c_out * taps, "weights [c_out, c_in, k, k]");
        assert_eq!(bias.len(), c_out, "one bias per output channel");
        let tiles = c_out.div_ceil(TILE_CHANNELS);
        let mut packed = vec![0.0; tiles * taps * TILE_CHANNELS];
        for co in 0..c_out {
            let (tile, lane) = (co / TILE_CHANNELS, co % TILE_CHANNELS);
            for tap in 0..taps {
                packed[(tile * taps + tap) * TILE_CHANNELS + lane] = weight[co * taps + tap];
            }
        }
        Self {
            c_in,
            c_out,
            kernel,
            stride,
            padding,
            packed,
            bias,
        }
    }

    /// Output channels.
    pub fn c_out(&self) -> usize {
        self.c_out
    }

    /// The output's rows and columns for an input of `h` × `w`.
    ///
    /// # Panics
    /// If the padded input is smaller than the kernel.
    pub fn output_size(&self, h: usize, w: usize) -> (usize, usize) {
        let out = |n: usize| {
            let padded = n + 2 * self.padding;
            assert!(
                padded >= self.kernel,
                "an input of {n} padded by {} under a {}-kernel",
                self.padding,
                self.kernel
            );
            (padded - self.kernel) / self.stride + 1
        };
        (out(h), out(w))
    }

    /// Convolves one image `[c_in, h, w]` (row-major), adds the bias and, if `relu`, clamps at
    /// 0: `[c_out, oh, ow]` with `(oh, ow)` = [`output_size`](Self::output_size).
    ///
    /// # Panics
    /// If `input` does not have the length its shape asks for.
    pub fn forward(&self, input: &[f32], h: usize, w: usize, relu: bool) -> Vec<f32> {
        self.forward_on(true, input, h, w, relu)
    }

    /// [`forward`](Self::forward) with AVX2 and FMA where `vector` and the CPU allow, else the
    /// portable path.
    fn forward_on(&self, vector: bool, input: &[f32], h: usize, w: usize, relu: bool) -> Vec<f32> {
        assert_eq!(input.len(), self.c_in * h * w, "input [c_in, h, w]");
        let (oh, ow) = self.output_size(h, w);
        let w_tiles = ow.div_ceil(TILE_PIXELS) * TILE_PIXELS;
        let tiles = self.c_out.div_ceil(TILE_CHANNELS);
        let row_len = tiles * TILE_CHANNELS * w_tiles;
        // Sums by row: `[oh][tiles · TILE_CHANNELS][w_tiles]`, one task per row.
        let mut sums = vec![0.0f32; oh * row_len];
        #[cfg(target_arch = "x86_64")]
        let simd = V3::try_new().filter(|_| vector);
        #[cfg(not(target_arch = "x86_64"))]
        let _ = vector;
        sums.par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(y, row)| {
                let gathered = self.gather_row(input, (h, w), y, (ow, w_tiles));
                #[cfg(target_arch = "x86_64")]
                if let Some(simd) = simd {
                    return simd.vectorize(|| self.sum_row(Avx2(simd), &gathered, w_tiles, row));
                }
                self.sum_row(Portable, &gathered, w_tiles, row)
            });
        let mut out = vec![0.0f32; self.c_out * oh * ow];
        out.par_chunks_mut(oh * ow)
            .enumerate()
            .for_each(|(co, plane)| {
                let b = self.bias[co];
                for (y, dst) in plane.chunks_mut(ow).enumerate() {
                    let src = &sums[y * row_len + co * w_tiles..][..ow];
                    for (d, s) in dst.iter_mut().zip(src) {
                        let v = s + b;
                        *d = if relu { v.max(0.0) } else { v };
                    }
                }
            });
        out
    }

    /// The inputs of output row `y`'s taps: `[c_in · kernel²][w_tiles]`, 0 in the padding and
    /// past the row's end.
    fn gather_row(
        &self,
        input: &[f32],
        (h, w): (usize, usize),
        y: usize,
        (ow, w_tiles): (usize, usize),
    ) -> Vec<f32> {
        let (k, s, p) = (self.kernel, self.stride, self.padding);
        let mut gathered = vec![0.0f32; self.c_in * k * k * w_tiles];
        for ci in 0..self.c_in {
            for ky in 0..k {
                let Some(iy) = (y * s + ky).checked_sub(p).filter(|&iy| iy < h) else {
                    continue;
                };
                let src = &input[(ci * h + iy) * w..][..w];
                for kx in 0..k {
                    let dst = &mut gathered[((ci * k + ky) * k + kx) * w_tiles..][..ow];
                    for (x, d) in dst.iter_mut().enumerate() {
                        if let Some(&v) = (x * s + kx).checked_sub(p).and_then(|ix| src.get(ix)) {
                            *d = v;
                        }
                    }
                }
            }
        }
        gathered
    }

    /// One output row's sums for every channel tile into `row` (`[tiles · 4][w_tiles]`).
    #[inline(always)]
    fn sum_row<L: Lanes>(&self, lanes: L, gathered: &[f32], w_tiles: usize, row: &mut [f32]) {
        let taps = self.c_in * self.kernel * self.kernel;
        for x0 in (0..w_tiles).step_by(TILE_PIXELS) {
            for tile in 0..self.c_out.div_ceil(TILE_CHANNELS) {
                let weights = &self.packed[tile * taps * TILE_CHANNELS..][..taps * TILE_CHANNELS];
                let mut acc = [[lanes.zero(); 2]; TILE_CHANNELS];
                for (tap, tap_weights) in weights.chunks_exact(TILE_CHANNELS).enumerate() {
                    let src = &gathered[tap * w_tiles + x0..][..TILE_PIXELS];
                    let (lo, hi) = (lanes.load(src), lanes.load(&src[8..]));
                    add_tap(lanes, &mut acc, lo, hi, tap_weights);
                }
                store_tile(lanes, &acc, row, (tile, w_tiles, x0));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::lanes::reference_conv;
    use super::*;

    #[test]
    fn both_paths_compute_the_definition() {
        // The stem's shape, shapes whose rows and channels end mid-tile, a 1×1 at stride 2.
        for (c_in, c_out, h, w, k, s, p) in [
            (3, 8, 40, 37, 7, 2, 3),
            (2, 5, 9, 21, 3, 2, 1),
            (4, 3, 6, 6, 1, 2, 0),
            (1, 9, 5, 5, 5, 1, 2),
        ] {
            let input: Vec<f32> = (0..c_in * h * w)
                .map(|i| ((i * 37) % 19) as f32 / 7.0 - 1.0)
                .collect();
            let weight: Vec<f32> = (0..c_out * c_in * k * k)
                .map(|i| ((i * 13) % 11) as f32 / 5.0 - 1.0)
                .collect();
            let bias: Vec<f32> = (0..c_out).map(|c| c as f32 * 0.25 - 0.5).collect();
            let conv = ConvRows::new(&weight, bias.clone(), (c_in, c_out), k, s, p);
            let expected = reference_conv(&input, &weight, &bias, (c_in, c_out, h, w), (k, s, p));
            for vector in [true, false] {
                let got = conv.forward_on(vector, &input, h, w, false);
                assert_eq!(got.len(), expected.len());
                let worst = got
                    .iter()
                    .zip(&expected)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f32::max);
                assert!(
                    worst < 1e-4,
                    "{c_in}→{c_out} {h}×{w} k{k} s{s} p{p}, vector {vector}: off by {worst}"
                );
            }
            let clamped = conv.forward(&input, h, w, true);
            assert!(
                clamped
                    .iter()
                    .zip(&expected)
                    .all(|(a, b)| (a - b.max(0.0)).abs() < 1e-4)
            );
        }
    }
}
