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
