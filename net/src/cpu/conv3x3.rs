//! A direct 3×3 convolution for inference, with the batch norm folded in.
//!
//! burn `flex` runs a 3×3 convolution as im2col and a matrix product: at the completion
//! branch's sizes (a few to 20 channels at 128² or so) that writes and reads a
//! nine-times-larger copy of the input and runs on one core (see
//! docs/experiments/2026-12-17-perception-speed.md). This kernel reads the padded input in
//! place, keeps a 4-channel × 16-pixel tile of outputs in registers, uses AVX2 and FMA where
//! the CPU has them (detected at run time, through `pulp`'s safe target-feature dispatch), and
//! splits the rows over the cores. It computes the same sums in another order.

#[cfg(target_arch = "x86_64")]
use pulp::x86::V3;
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use super::lanes::Avx2;
use super::lanes::{Lanes, Portable, TILE_CHANNELS, TILE_PIXELS, add_tap, store_tile};

/// A 3×3 convolution (stride 1, padding 1, no dilation, one group) with a per-channel bias,
/// prepared for [`Conv3x3::forward`]: the weights repacked by tile.
#[derive(Debug, Clone)]
pub struct Conv3x3 {
    c_in: usize,
    c_out: usize,
    /// `[c_out / TILE_CHANNELS (rounded up)][c_in][3][3][TILE_CHANNELS]`, missing channels 0.
    packed: Vec<f32>,
    bias: Vec<f32>,
}

/// What runs after the sum, per output: `relu(sum + bias + add)`, the parts asked for.
#[derive(Debug, Clone, Copy, Default)]
pub struct Epilogue<'a> {
    /// Added to the output, `[c_out, h, w]`.
    pub add: Option<&'a [f32]>,
    /// Clamps the output at 0 after everything else.
    pub relu: bool,
}

impl Conv3x3 {
    /// From weights `[c_out, c_in, 3, 3]` (row-major) and a bias per output channel.
    ///
    /// # Panics
    /// If the lengths do not match `c_in` and `c_out`.
    pub fn new(weight: &[f32], bias: Vec<f32>, c_in: usize, c_out: usize) -> Self {
        assert_eq!(
            weight.len(),
            c_out * c_in * 9,
            "weights [c_out, c_in, 3, 3]"
        );
        assert_eq!(bias.len(), c_out, "one bias per output channel");
        let tiles = c_out.div_ceil(TILE_CHANNELS);
        let mut packed = vec![0.0; tiles * c_in * 9 * TILE_CHANNELS];
        for co in 0..c_out {
            let (tile, lane) = (co / TILE_CHANNELS, co % TILE_CHANNELS);
            for ci in 0..c_in {
                for tap in 0..9 {
                    packed[((tile * c_in + ci) * 9 + tap) * TILE_CHANNELS + lane] =
                        weight[(co * c_in + ci) * 9 + tap];
                }
            }
        }
        Self {
            c_in,
            c_out,
            packed,
            bias,
        }
    }

    /// Output channels.
    pub fn c_out(&self) -> usize {
        self.c_out
    }

    /// Convolves one image `[c_in, h, w]` (row-major) and applies `epilogue`: `[c_out, h, w]`.
    ///
    /// # Panics
    /// If `input` (or `epilogue.add`) does not have the length its shape asks for.
    pub fn forward(&self, input: &[f32], h: usize, w: usize, epilogue: Epilogue) -> Vec<f32> {
        self.forward_on(true, input, h, w, epilogue)
    }

    /// [`forward`](Self::forward) with AVX2 and FMA where `vector` and the CPU allow, else the
    /// portable path.
    fn forward_on(
        &self,
        vector: bool,
        input: &[f32],
        h: usize,
        w: usize,
        epilogue: Epilogue,
    ) -> Vec<f32> {
        assert_eq!(input.len(), self.c_in * h * w, "input [c_in, h, w]");
        if let Some(add) = epilogue.add {
            assert_eq!(add.len(), self.c_out * h * w, "addend [c_out, h, w]");
        }
        // Zero border of one pixel, and rows long enough for whole tiles.
        let w_tiles = w.div_ceil(TILE_PIXELS) * TILE_PIXELS;
        let pw = w_tiles + 2;
        let ph = h + 2;
        let mut padded = vec![0.0f32; self.c_in * ph * pw];
        for ci in 0..self.c_in {
            for y in 0..h {
                let src = &input[(ci * h + y) * w..][..w];
                padded[(ci * ph + y + 1) * pw + 1..][..w].copy_from_slice(src);
            }
        }
        let tiles = self.c_out.div_ceil(TILE_CHANNELS);
        let row_len = tiles * TILE_CHANNELS * w_tiles;
        // Sums by row: `[h][tiles · TILE_CHANNELS][w_tiles]`, one task per row.
        let mut sums = vec![0.0f32; h * row_len];
        let layout = Layout {
            c_in: self.c_in,
            tiles,
            ph,
            pw,
            w_tiles,
        };
        #[cfg(target_arch = "x86_64")]
        let simd = V3::try_new().filter(|_| vector);
        #[cfg(not(target_arch = "x86_64"))]
        let _ = vector;
        sums.par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(y, row)| {
                #[cfg(target_arch = "x86_64")]
                if let Some(simd) = simd {
                    return simd
                        .vectorize(|| sum_row(Avx2(simd), &layout, &padded, &self.packed, y, row));
                }
                sum_row(Portable, &layout, &padded, &self.packed, y, row)
            });
        let mut out = vec![0.0f32; self.c_out * h * w];
        let relu = |v: f32| if epilogue.relu { v.max(0.0) } else { v };
        out.par_chunks_mut(h * w)
            .enumerate()
            .for_each(|(co, plane)| {
                let b = self.bias[co];
                for (y, dst) in plane.chunks_mut(w).enumerate() {
                    let src = &sums[y * row_len + co * w_tiles..][..w];
                    match epilogue.add {
                        Some(add) => {
                            let add = &add[(co * h + y) * w..][..w];
                            for ((d, s), a) in dst.iter_mut().zip(src).zip(add) {
                                *d = relu(s + b + a);
                            }
                        }
                        None => {
                            for (d, s) in dst.iter_mut().zip(src) {
                                *d = relu(s + b);
                            }
                        }
                    }
                }
            });
        out
    }
}

/// The shapes [`sum_row`] works in.
struct Layout {
    c_in: usize,
    tiles: usize,
    ph: usize,
    pw: usize,
    w_tiles: usize,
}

/// Output row `y`'s sums for every channel tile into `row` (`[tiles · 4][w_tiles]`).
#[inline(always)]
fn sum_row<L: Lanes>(
    lanes: L,
    layout: &Layout,
    padded: &[f32],
    packed: &[f32],
    y: usize,
    row: &mut [f32],
) {
    let Layout {
        c_in,
        tiles,
        ph,
        pw,
        w_tiles,
    } = *layout;
    // Tiles inner: a column of tiles reads the same few input pixels.
    for x0 in (0..w_tiles).step_by(TILE_PIXELS) {
        for tile in 0..tiles {
            let weights = &packed[tile * c_in * 9 * TILE_CHANNELS..][..c_in * 9 * TILE_CHANNELS];
            let mut acc = [[lanes.zero(); 2]; TILE_CHANNELS];
            for ci in 0..c_in {
                let taps = &weights[ci * 9 * TILE_CHANNELS..][..9 * TILE_CHANNELS];
                for ky in 0..3 {
                    let src = &padded[(ci * ph + y + ky) * pw + x0..][..TILE_PIXELS + 2];
                    for kx in 0..3 {
                        let lo = lanes.load(&src[kx..]);
                        let hi = lanes.load(&src[kx + 8..]);
                        let tap = &taps[(ky * 3 + kx) * TILE_CHANNELS..][..TILE_CHANNELS];
                        add_tap(lanes, &mut acc, lo, hi, tap);
                    }
                }
            }
            store_tile(lanes, &acc, row, (tile, w_tiles, x0));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::lanes::reference_conv;
    use super::*;

    /// The definition at stride 1, padding 1.
    fn reference(
        input: &[f32],
        weight: &[f32],
        bias: &[f32],
        shape: (usize, usize, usize, usize),
    ) -> Vec<f32> {
        reference_conv(input, weight, bias, shape, (3, 1, 1))
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn matches_the_definition_on_odd_shapes() {
        // Channels that do not fill a tile, widths that do not fill a row of tiles.
        for (c_in, c_out, h, w) in [(3, 4, 5, 7), (20, 16, 9, 33), (5, 2, 1, 1), (4, 9, 17, 16)] {
            let input = values(c_in * h * w, 1);
            let weight = values(c_out * c_in * 9, 2);
            let bias = values(c_out, 3);
            let conv = Conv3x3::new(&weight, bias.clone(), c_in, c_out);
            let want = reference(&input, &weight, &bias, (c_in, c_out, h, w));
            // With AVX2 where this CPU has it, and the portable path in any case.
            for vector in [true, false] {
                let got = conv.forward_on(vector, &input, h, w, Epilogue::default());
                for (g, e) in got.iter().zip(&want) {
                    assert!(
                        (g - e).abs() < 1e-4,
                        "{c_in}→{c_out} at {h}×{w}: {g} against {e}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_epilogue_adds_then_clamps() {
        let (c_in, c_out, h, w) = (2, 3, 4, 5);
        let input = values(c_in * h * w, 4);
        let weight = values(c_out * c_in * 9, 5);
        let bias = values(c_out, 6);
        let add = values(c_out * h * w, 7);
        let conv = Conv3x3::new(&weight, bias.clone(), c_in, c_out);
        let got = conv.forward(
            &input,
            h,
            w,
            Epilogue {
                add: Some(&add),
                relu: true,
            },
        );
        let want = reference(&input, &weight, &bias, (c_in, c_out, h, w));
        assert!(got.contains(&0.0) && got.iter().any(|&v| v > 0.0));
        for ((g, e), a) in got.iter().zip(&want).zip(&add) {
            assert!((g - (e + a).max(0.0)).abs() < 1e-5);
        }
    }
}
