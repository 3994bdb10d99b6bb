//! Eight lanes of `f32` for the kernels: AVX2 and FMA registers where the CPU has them (the
//! kernels check at run time, through `pulp`), plain arrays elsewhere.

#[cfg(target_arch = "x86_64")]
use pulp::{bytemuck::cast, f32x8, x86::V3};

/// Output channels per register tile.
pub(super) const TILE_CHANNELS: usize = 4;
/// Output pixels per register tile: two 8-lane vectors.
pub(super) const TILE_PIXELS: usize = 16;

/// 8 lanes of `f32`: the operations the kernels need.
pub(super) trait Lanes: Copy {
    type V: Copy;
    fn zero(self) -> Self::V;
    /// The first 8 values of `s`.
    fn load(self, s: &[f32]) -> Self::V;
    fn splat(self, x: f32) -> Self::V;
    /// `a · b + c`.
    fn mul_add(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// Into the first 8 values of `out`.
    fn store(self, v: Self::V, out: &mut [f32]);
}

/// AVX2 and FMA registers.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(super) struct Avx2(pub(super) V3);

#[cfg(target_arch = "x86_64")]
impl Lanes for Avx2 {
    type V = f32x8;
    #[inline(always)]
    fn zero(self) -> f32x8 {
        self.0.splat_f32x8(0.0)
    }
    #[inline(always)]
    fn load(self, s: &[f32]) -> f32x8 {
        let s: [f32; 8] = s[..8].try_into().expect("8 values");
        cast(s)
    }
    #[inline(always)]
    fn splat(self, x: f32) -> f32x8 {
        self.0.splat_f32x8(x)
    }
    #[inline(always)]
    fn mul_add(self, a: f32x8, b: f32x8, c: f32x8) -> f32x8 {
        self.0.mul_add_f32x8(a, b, c)
    }
    #[inline(always)]
    fn store(self, v: f32x8, out: &mut [f32]) {
        out[..8].copy_from_slice(&cast::<f32x8, [f32; 8]>(v));
    }
}

/// Plain arrays, for CPUs without AVX2 (the compiler vectorises what the target allows).
#[derive(Clone, Copy)]
pub(super) struct Portable;

impl Lanes for Portable {
    type V = [f32; 8];
    #[inline(always)]
    fn zero(self) -> [f32; 8] {
        [0.0; 8]
    }
    #[inline(always)]
    fn load(self, s: &[f32]) -> [f32; 8] {
        s[..8].try_into().expect("8 values")
    }
    #[inline(always)]
    fn splat(self, x: f32) -> [f32; 8] {
        [x; 8]
    }
    #[inline(always)]
    fn mul_add(self, a: [f32; 8], b: [f32; 8], c: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| a[i] * b[i] + c[i])
    }
    #[inline(always)]
    fn store(self, v: [f32; 8], out: &mut [f32]) {
        out[..8].copy_from_slice(&v);
    }
}

/// One register tile's sums: 4 channels × 16 pixels as two vectors a channel.
pub(super) type Tile<V> = [[V; 2]; TILE_CHANNELS];

/// Adds one tap to `acc`: the 16 input pixels `lo`, `hi` times the tap's weight for each of the
/// tile's channels (`weights`, one per channel).
#[inline(always)]
pub(super) fn add_tap<L: Lanes>(
    lanes: L,
    acc: &mut Tile<L::V>,
    lo: L::V,
    hi: L::V,
    weights: &[f32],
) {
    for (acc, &wt) in acc.iter_mut().zip(weights) {
        let wt = lanes.splat(wt);
        acc[0] = lanes.mul_add(lo, wt, acc[0]);
        acc[1] = lanes.mul_add(hi, wt, acc[1]);
    }
}

/// Stores channel tile `tile`'s sums at pixel `x0` of a row of sums (`[tiles · 4][w_tiles]`).
#[inline(always)]
pub(super) fn store_tile<L: Lanes>(
    lanes: L,
    acc: &Tile<L::V>,
    row: &mut [f32],
    (tile, w_tiles, x0): (usize, usize, usize),
) {
    for (lane, acc) in acc.iter().enumerate() {
        let out = &mut row[(tile * TILE_CHANNELS + lane) * w_tiles + x0..];
        lanes.store(acc[0], out);
        lanes.store(acc[1], &mut out[8..]);
    }
}

/// The definition of a convolution, one output at a time in f64, for the kernels' tests:
/// `[c_out, oh, ow]` of `input` `[c_in, h, w]` under weights `[c_out, c_in, k, k]`, the bias,
/// stride `s` and zero padding `p`.
#[cfg(test)]
pub(super) fn reference_conv(
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    (c_in, c_out, h, w): (usize, usize, usize, usize),
    (k, s, p): (usize, usize, usize),
) -> Vec<f32> {
    let (oh, ow) = ((h + 2 * p - k) / s + 1, (w + 2 * p - k) / s + 1);
    let mut out = vec![0.0f32; c_out * oh * ow];
    for co in 0..c_out {
        for y in 0..oh {
            for x in 0..ow {
                let mut sum = f64::from(bias[co]);
                for ci in 0..c_in {
                    for ky in 0..k {
                        for kx in 0..k {
                            let (iy, ix) = (
                                (y * s + ky) as isize - p as isize,
                                (x * s + kx) as isize - p as isize,
                            );
                            if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                continue;
                            }
                            sum += f64::from(weight[((co * c_in + ci) * k + ky) * k + kx])
                                * f64::from(input[(ci * h + iy as usize) * w + ix as usize]);
                        }
                    }
                }
                out[(co * oh + y) * ow + x] = sum as f32;
            }
        }
    }
    out
}
