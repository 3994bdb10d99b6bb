//! Closed splines of the drilling depth `z` as a function of the angle around the circle.
//!
//! The n trajectory points sit at the angles θ_i = 2πi/n. Between neighbours i and i+1 (with
//! n+1 ≡ 1, so the curve closes) each segment is a cubic Hermite polynomial in the segment
//! parameter u ∈ [0, 1], with the paper's coefficients (§III-A; docs/design.md):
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
    /// Segment i's coefficients, computed once per rebuild so that evaluation is a few
    /// multiply-adds.
    segments: Vec<Segment>,
    /// Knots per radian, n / 2π.
    per_radian: f64,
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
            segments: Vec::with_capacity(depths.len()),
            per_radian: 0.0,
            scratch: Vec::new(),
        };
        spline.rebuild(depths)?;
        Ok(spline)
    }

    /// Kruger's constrained spline through `depths`.
    ///
    /// Between two knots it never leaves their range, where the periodic cubic overshoots:
    ///
    /// ```
    /// use std::f64::consts::TAU;
    /// use trepan_core::spline::ClosedSpline;
    ///
    /// // One point already deep, its neighbours not: a step in depth.
    /// let depths = [0.0, 0.0, 0.0, -0.3, -0.3, 0.0, 0.0, 0.0];
    /// let step = TAU / depths.len() as f64;
    /// let lowest = |spline: &ClosedSpline| {
    ///     (0..800).map(|k| spline.eval(k as f64 * step / 100.0)).fold(f64::INFINITY, f64::min)
    /// };
    /// let constrained = ClosedSpline::constrained(&depths).unwrap();
    /// assert!(lowest(&constrained) >= -0.3 - 1e-12);
    /// let cubic = ClosedSpline::periodic_cubic(&depths).unwrap();
    /// assert!(lowest(&cubic) < -0.3 - 1e-3, "the cubic dips below the deepest knot");
    /// ```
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
        let (z, m) = (&self.knots, &self.slopes);
        self.segments.clear();
        self.segments.extend((0..n).map(|i| {
            let j = (i + 1) % n;
            Segment::hermite(z[i], z[j], m[i], m[j])
        }));
        self.per_radian = n as f64 / TAU;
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
        self.segments[i]
    }

    /// The segment index and parameter u ∈ [0, 1) of an angle (any finite real; wrapped to
    /// [0, 2π)).
    #[inline]
    pub fn locate(&self, angle_rad: f64) -> (usize, f64) {
        let n = self.len();
        let mut t = angle_rad * self.per_radian;
        // Angles in [0, 2π) need no (slow) remainder.
        if !(0.0..n as f64).contains(&t) {
            t = t.rem_euclid(n as f64);
        }
        let floor = t.floor();
        // rem_euclid can round up to exactly n for tiny negative angles, so wrap the index too.
        let i = floor as usize;
        if i >= n { (0, 0.0) } else { (i, t - floor) }
    }

    /// Depth at an angle.
    #[inline]
    pub fn eval(&self, angle_rad: f64) -> f64 {
        let (i, u) = self.locate(angle_rad);
        self.segments[i].value(u)
    }

    /// Depth and dz/dθ (per radian) at an angle.
    #[inline]
    pub fn eval_with_slope(&self, angle_rad: f64) -> (f64, f64) {
        let (i, u) = self.locate(angle_rad);
        let segment = &self.segments[i];
        (segment.value(u), segment.slope(u) * self.per_radian)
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
        (0..n)
            .map(|i| ((i * 7919) % 13) as f64 * 1e-5 - 6e-5)
            .collect()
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

    mod properties {
        use super::*;
        use proptest::prelude::*;

        /// Depths as drilling produces them: a mix of distinct values and runs of equal ones
        /// (finished points hold still), over scales from micrometres to metres.
        fn depths() -> impl Strategy<Value = Vec<f64>> {
            (3usize..=200, prop_oneof![Just(1e-6), Just(1e-3), Just(1.0)]).prop_flat_map(
                |(n, scale)| {
                    proptest::collection::vec(
                        prop_oneof![
                            3 => -1.0f64..1.0,
                            1 => Just(0.0),
                            1 => Just(-0.5),
                        ],
                        n,
                    )
                    .prop_map(move |z| z.into_iter().map(|x| x * scale).collect::<Vec<_>>())
                },
            )
        }

        /// The size of the numbers in segment i, for relative tolerances.
        fn scale(s: &ClosedSpline, i: usize) -> f64 {
            let j = (i + 1) % s.len();
            [s.knots()[i], s.knots()[j], s.slopes()[i], s.slopes()[j]]
                .iter()
                .fold(f64::MIN_POSITIVE, |m, x| m.max(x.abs()))
        }

        proptest! {
            #[test]
            fn constrained_passes_through_every_knot(z in depths()) {
                let s = ClosedSpline::constrained(&z).unwrap();
                let n = z.len();
                for i in 0..n {
                    let seg = s.segment(i);
                    prop_assert_eq!(seg.value(0.0), z[i]);
                    let end = seg.value(1.0);
                    prop_assert!((end - z[(i + 1) % n]).abs() <= 1e-12 * scale(&s, i),
                        "segment {} ends at {} not {}", i, end, z[(i + 1) % n]);
                    // Through the angle-based evaluation too; rounding of the angle may land
                    // at the end of the previous segment instead.
                    let at_knot = s.eval(TAU * i as f64 / n as f64);
                    let both = scale(&s, i).max(scale(&s, (i + n - 1) % n));
                    prop_assert!((at_knot - z[i]).abs() <= 1e-12 * both);
                }
            }

            #[test]
            fn constrained_is_c1_at_every_knot(z in depths()) {
                let s = ClosedSpline::constrained(&z).unwrap();
                let n = z.len();
                for i in 0..n {
                    let left = s.segment((i + n - 1) % n).slope(1.0);
                    let right = s.segment(i).slope(0.0);
                    let tolerance = 1e-9 * scale(&s, (i + n - 1) % n).max(scale(&s, i));
                    prop_assert!((left - right).abs() <= tolerance,
                        "knot {}: left {} right {}", i, left, right);
                }
            }

            #[test]
            fn constrained_never_leaves_its_segment_range(z in depths()) {
                let s = ClosedSpline::constrained(&z).unwrap();
                let n = z.len();
                for i in 0..n {
                    let (a, b) = (z[i], z[(i + 1) % n]);
                    let (lo, hi) = (a.min(b), a.max(b));
                    let slack = 1e-12 * scale(&s, i);
                    let seg = s.segment(i);
                    for k in 0..=64 {
                        let v = seg.value(k as f64 / 64.0);
                        prop_assert!(v >= lo - slack && v <= hi + slack,
                            "segment {} at u={}: {} outside [{}, {}]", i, k as f64 / 64.0, v, lo, hi);
                    }
                }
            }

            #[test]
            fn periodic_cubic_passes_through_every_knot_and_is_c1(z in depths()) {
                let s = ClosedSpline::periodic_cubic(&z).unwrap();
                let n = z.len();
                for (i, &knot) in z.iter().enumerate() {
                    prop_assert_eq!(s.segment(i).value(0.0), knot);
                    let left = s.segment((i + n - 1) % n).slope(1.0);
                    let right = s.segment(i).slope(0.0);
                    prop_assert!((left - right).abs() <= 1e-9 * scale(&s, i).max(scale(&s, (i + n - 1) % n)));
                }
            }
        }

        #[test]
        fn periodic_cubic_overshoots_where_constrained_does_not() {
            // One deep point among level ones: the C² spline rings below and above the level
            // segments next to it, the constrained one stays flat there.
            let mut z = vec![0.0; 12];
            z[6] = -1e-4;
            let cubic = ClosedSpline::periodic_cubic(&z).unwrap();
            let constrained = ClosedSpline::constrained(&z).unwrap();
            // Segment 4 runs between two level knots (both 0).
            let overshoot = (0..=100)
                .map(|k| cubic.segment(4).value(k as f64 / 100.0))
                .fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(overshoot > 1e-6, "cubic overshoot {overshoot}");
            assert!((0..=100).all(|k| constrained.segment(4).value(k as f64 / 100.0) == 0.0));
            // A step down (half the points cut deeper): the cubic rings below the deep level,
            // the overshoot into the membrane of the paper's Fig. 4; the constrained one never
            // goes below its deepest knot.
            let step: Vec<f64> = (0..12).map(|i| if i < 6 { 0.0 } else { -1e-4 }).collect();
            let lowest = |s: &ClosedSpline| {
                (0..1200)
                    .map(|k| s.eval(TAU * k as f64 / 1200.0))
                    .fold(f64::INFINITY, f64::min)
            };
            let cubic_low = lowest(&ClosedSpline::periodic_cubic(&step).unwrap());
            let constrained_low = lowest(&ClosedSpline::constrained(&step).unwrap());
            assert!(cubic_low < -1e-4 - 1e-6, "cubic reaches {cubic_low}");
            assert!(
                constrained_low >= -1e-4,
                "constrained reaches {constrained_low}"
            );
        }
    }
}
