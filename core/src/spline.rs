//! Closed splines of the drilling depth `z` as a function of the angle around the circle.
//!
//! The n trajectory points sit at the angles θ_i = 2πi/n. Between neighbours i and i+1 (with
//! n+1 ≡ 1, so the curve closes) each segment is a cubic Hermite polynomial in the segment
//! parameter u ∈ [0, 1], with the paper's coefficients (§III-A, `../shared/DESIGN.md` §3):
//!
//! ```text
//! s_i(u) = a + b·u + c·u² + d·u³,   a = z_i,  b = m_i,
//! c = 3(z_{i+1} − z_i) − (m_{i+1} + 2 m_i),   d = 2(z_i − z_{i+1}) + m_{i+1} + m_i
//! ```
//!
//! where m_i = dz/du at point i. The two kinds differ only in how the m_i are chosen:
//!
//! - [`SplineKind::Constrained`]: Kruger's constrained-spline rule (2003) wrapped around the
//!   circle. m_i is the harmonic mean of the two neighbouring secant slopes when they have the
//!   same sign, and 0 when they differ in sign or either is zero. Then |m_i| ≤ 2·min of the two
//!   secants, which keeps every segment monotone: z never leaves the range of its two end depths,
//!   so the drill never dips between two points deeper than both (no overshoot into the membrane).
//!   The curve is C¹ but not C².
//! - [`SplineKind::PeriodicCubic`]: the classic closed cubic spline (C²), kept only as the
//!   comparison that shows the overshoot (paper Fig. 4).
//!
//! The knots are uniformly spaced in angle, so slopes per unit u are the slopes per radian
//! times 2π/n; [`ClosedSpline::eval_with_slope`] returns dz/dθ.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

/// How the knot slopes of a [`ClosedSpline`] are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplineKind {
    /// Kruger's constrained cubic spline: C¹, never overshoots its knots.
    Constrained,
    /// The periodic C² cubic spline: smooth, but overshoots between knots.
    PeriodicCubic,
}

/// Why a spline could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SplineError {
    /// A closed spline needs at least three knots.
    #[error("a closed spline needs at least 3 knots, got {n}")]
    TooFewKnots {
        /// The number of knots given.
        n: usize,
    },
    /// A knot depth is NaN or infinite.
    #[error("knot {index} has a non-finite depth {value}")]
    NonFiniteKnot {
        /// Index of the offending knot.
        index: usize,
        /// Its value.
        value: f64,
    },
}

/// The coefficients of one Hermite segment, `z(u) = a + b u + c u² + d u³` for u ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Constant term: the depth at the segment's first knot.
    pub a: f64,
    /// Linear term: the slope dz/du at the first knot.
    pub b: f64,
    /// Quadratic term.
    pub c: f64,
    /// Cubic term.
    pub d: f64,
}

impl Segment {
    /// Hermite segment between depths `z0`, `z1` with end slopes `m0`, `m1` (per unit u).
    pub fn hermite(z0: f64, z1: f64, m0: f64, m1: f64) -> Self {
        Self {
            a: z0,
            b: m0,
            c: 3.0 * (z1 - z0) - (m1 + 2.0 * m0),
            d: 2.0 * (z0 - z1) + m1 + m0,
        }
    }

    /// Depth at parameter `u`.
    #[inline]
    pub fn value(&self, u: f64) -> f64 {
        self.a + u * (self.b + u * (self.c + u * self.d))
    }

    /// Slope dz/du at parameter `u`.
    #[inline]
    pub fn slope(&self, u: f64) -> f64 {
        self.b + u * (2.0 * self.c + u * 3.0 * self.d)
    }
}

/// A closed spline through n depths at uniformly spaced angles around the circle.
///
/// Build it once and [`rebuild`](Self::rebuild) it in place each control tick: no allocation
/// after the first build for the same n.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedSpline {
    kind: SplineKind,
    knots: Vec<f64>,
    /// dz/du at each knot.
    slopes: Vec<f64>,
    /// Scratch space of the periodic solve, kept to avoid allocating per rebuild.
    scratch: Vec<f64>,
}

impl ClosedSpline {
    /// Builds a spline of the given kind through `depths` (knot i at angle 2πi/n).
    pub fn new(kind: SplineKind, depths: &[f64]) -> Result<Self, SplineError> {
        let mut spline = Self {
            kind,
            knots: Vec::with_capacity(depths.len()),
            slopes: Vec::with_capacity(depths.len()),
            scratch: Vec::new(),
        };
        spline.rebuild(depths)?;
        Ok(spline)
    }

    /// Kruger's constrained spline through `depths`.
    pub fn constrained(depths: &[f64]) -> Result<Self, SplineError> {
        Self::new(SplineKind::Constrained, depths)
    }

    /// The periodic C² cubic spline through `depths`.
    pub fn periodic_cubic(depths: &[f64]) -> Result<Self, SplineError> {
        Self::new(SplineKind::PeriodicCubic, depths)
    }

    /// Replaces the knots by `depths` and recomputes the slopes. On error the spline is left
    /// as it was.
    pub fn rebuild(&mut self, depths: &[f64]) -> Result<(), SplineError> {
        let n = depths.len();
        if n < 3 {
            return Err(SplineError::TooFewKnots { n });
        }
        if let Some((index, &value)) = depths.iter().enumerate().find(|(_, z)| !z.is_finite()) {
            return Err(SplineError::NonFiniteKnot { index, value });
        }
        self.knots.clear();
        self.knots.extend_from_slice(depths);
        self.slopes.resize(n, 0.0);
        match self.kind {
            SplineKind::Constrained => constrained_slopes(&self.knots, &mut self.slopes),
            SplineKind::PeriodicCubic => {
                periodic_slopes(&self.knots, &mut self.slopes, &mut self.scratch)
            }
        }
        Ok(())
    }

    /// The kind of this spline.
    pub fn kind(&self) -> SplineKind {
        self.kind
    }

    /// Number of knots (and of segments: the curve is closed).
    pub fn len(&self) -> usize {
        self.knots.len()
    }

    /// Always false: a spline has at least three knots.
    pub fn is_empty(&self) -> bool {
        self.knots.is_empty()
    }

    /// The knot depths.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// The slope dz/du at each knot (per unit segment parameter).
    pub fn slopes(&self) -> &[f64] {
        &self.slopes
    }

    /// Segment `i`, from knot i to knot (i+1) mod n.
    pub fn segment(&self, i: usize) -> Segment {
        let n = self.len();
        let j = (i + 1) % n;
        Segment::hermite(self.knots[i], self.knots[j], self.slopes[i], self.slopes[j])
    }

    /// The segment index and parameter u ∈ [0, 1) of an angle (any real, wrapped to [0, 2π)).
    pub fn locate(&self, angle_rad: f64) -> (usize, f64) {
        let n = self.len();
        let t = angle_rad.rem_euclid(TAU) / TAU * n as f64;
        let floor = t.floor();
        // rem_euclid can return exactly TAU for tiny negative angles, so wrap the index too.
        ((floor as usize) % n, t - floor)
    }

    /// Depth at an angle.
    pub fn eval(&self, angle_rad: f64) -> f64 {
        let (i, u) = self.locate(angle_rad);
        self.segment(i).value(u)
    }

    /// Depth and dz/dθ (per radian) at an angle.
    pub fn eval_with_slope(&self, angle_rad: f64) -> (f64, f64) {
        let (i, u) = self.locate(angle_rad);
        let segment = self.segment(i);
        let per_radian = self.len() as f64 / TAU;
        (segment.value(u), segment.slope(u) * per_radian)
    }
}

/// Kruger's rule, wrapped: harmonic mean of same-signed neighbouring secants, else 0.
fn constrained_slopes(z: &[f64], m: &mut [f64]) {
    let n = z.len();
    for i in 0..n {
        let before = z[i] - z[(i + n - 1) % n];
        let after = z[(i + 1) % n] - z[i];
        m[i] = if before * after > 0.0 {
            2.0 * before * after / (before + after)
        } else {
            0.0
        };
    }
}

/// Slopes of the periodic C² spline: m_{i−1} + 4 m_i + m_{i+1} = 3 (z_{i+1} − z_{i−1}), a cyclic
/// tridiagonal system solved by the Thomas algorithm with a Sherman–Morrison correction for the
/// two corner entries.
fn periodic_slopes(z: &[f64], m: &mut [f64], scratch: &mut Vec<f64>) {
    let n = z.len();
    // Sherman–Morrison: A = T + w vᵀ with w = (γ, 0, …, 0, 1), v = (1, 0, …, 0, 1/γ), γ = −4,
    // T the tridiagonal (1, 4, 1) with its first and last diagonal entries adjusted.
    let gamma = -4.0;
    let diag = |i: usize| {
        if i == 0 {
            4.0 - gamma
        } else if i == n - 1 {
            4.0 - 1.0 / gamma
        } else {
            4.0
        }
    };
    // scratch holds: c' (modified super-diagonal), y (solution for rhs), q (solution for w).
    scratch.clear();
    scratch.resize(3 * n, 0.0);
    let (c_prime, rest) = scratch.split_at_mut(n);
    let (y, q) = rest.split_at_mut(n);
    for i in 0..n {
        y[i] = 3.0 * (z[(i + 1) % n] - z[(i + n - 1) % n]);
    }
    q[0] = gamma;
    q[n - 1] = 1.0;
    // Forward sweep, both right-hand sides at once.
    let mut denom = diag(0);
    c_prime[0] = 1.0 / denom;
    y[0] /= denom;
    q[0] /= denom;
    for i in 1..n {
        denom = diag(i) - c_prime[i - 1];
        c_prime[i] = 1.0 / denom;
        y[i] = (y[i] - y[i - 1]) / denom;
        q[i] = (q[i] - q[i - 1]) / denom;
    }
    for i in (0..n - 1).rev() {
        y[i] -= c_prime[i] * y[i + 1];
        q[i] -= c_prime[i] * q[i + 1];
    }
    let factor = (y[0] + y[n - 1] / gamma) / (1.0 + q[0] + q[n - 1] / gamma);
    for i in 0..n {
        m[i] = y[i] - factor * q[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wavy(n: usize) -> Vec<f64> {
        (0..n).map(|i| ((i * 7919) % 13) as f64 * 1e-5 - 6e-5).collect()
    }

    #[test]
    fn hermite_coefficients_are_the_papers() {
        let s = Segment::hermite(1.0, 3.0, 0.5, -1.0);
        assert_eq!((s.a, s.b), (1.0, 0.5));
        assert_eq!(s.c, 3.0 * 2.0 - (-1.0 + 1.0));
        assert_eq!(s.d, 2.0 * -2.0 + -1.0 + 0.5);
        assert_eq!(s.value(0.0), 1.0);
        assert!((s.value(1.0) - 3.0).abs() < 1e-15);
        assert!((s.slope(1.0) + 1.0).abs() < 1e-15);
    }

    #[test]
    fn constrained_slopes_follow_krugers_rule() {
        // Secants around knot 1: +1 then +3 -> harmonic mean 1.5; knot 2 is a peak -> 0.
        let z = [0.0, 1.0, 4.0, 2.0];
        let s = ClosedSpline::constrained(&z).unwrap();
        assert!((s.slopes()[1] - 1.5).abs() < 1e-15);
        assert_eq!(s.slopes()[2], 0.0);
        // Knot 0 wraps: before = 0 - 2 < 0, after = 1 > 0 -> 0.
        assert_eq!(s.slopes()[0], 0.0);
        // A zero secant zeroes the slope.
        let flat = ClosedSpline::constrained(&[1.0, 1.0, 2.0]).unwrap();
        assert_eq!(flat.slopes()[0], 0.0);
    }

    #[test]
    fn periodic_slopes_solve_the_c2_system() {
        for n in [3, 4, 5, 30, 200] {
            let z = wavy(n);
            let s = ClosedSpline::periodic_cubic(&z).unwrap();
            let m = s.slopes();
            for i in 0..n {
                let lhs = m[(i + n - 1) % n] + 4.0 * m[i] + m[(i + 1) % n];
                let rhs = 3.0 * (z[(i + 1) % n] - z[(i + n - 1) % n]);
                assert!((lhs - rhs).abs() < 1e-17, "n={n} i={i}: {lhs} vs {rhs}");
                // C²: second derivatives agree across the knot.
                let left = s.segment((i + n - 1) % n);
                let right = s.segment(i);
                let (l2, r2) = (2.0 * left.c + 6.0 * left.d, 2.0 * right.c);
                assert!((l2 - r2).abs() < 1e-15, "n={n} i={i}: {l2} vs {r2}");
            }
        }
    }

    #[test]
    fn constant_depths_give_a_flat_curve() {
        for kind in [SplineKind::Constrained, SplineKind::PeriodicCubic] {
            let s = ClosedSpline::new(kind, &[-2e-4; 12]).unwrap();
            for k in 0..100 {
                let (z, dz) = s.eval_with_slope(k as f64 * 0.1);
                assert!((z + 2e-4).abs() < 1e-18 && dz.abs() < 1e-15, "{kind:?}");
            }
        }
    }

    #[test]
    fn locate_wraps_angles() {
        let s = ClosedSpline::constrained(&wavy(8)).unwrap();
        assert_eq!(s.locate(0.0), (0, 0.0));
        assert_eq!(s.locate(TAU).0, 0);
        assert_eq!(s.locate(-1e-300).0, 0);
        let (i, u) = s.locate(-TAU / 16.0);
        assert_eq!(i, 7);
        assert!((u - 0.5).abs() < 1e-12);
        assert!((s.eval(3.0 * TAU + 1.0) - s.eval(1.0)).abs() < 1e-18);
    }

    #[test]
    fn bad_knots_are_rejected_and_leave_the_spline_as_it_was() {
        assert_eq!(
            ClosedSpline::constrained(&[0.0, 1.0]),
            Err(SplineError::TooFewKnots { n: 2 })
        );
        let mut s = ClosedSpline::constrained(&[0.0, 1.0, 2.0]).unwrap();
        let before = s.clone();
        let err = s.rebuild(&[0.0, f64::NAN, 1.0]).unwrap_err();
        assert!(matches!(err, SplineError::NonFiniteKnot { index: 1, .. }));
        assert_eq!(s, before);
    }
}
