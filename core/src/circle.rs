//! The circle the method drills: its n points, their angles and zones, in the x–y plane of the
//! drilling frame. A leaf of the crate: the planner, the method, the surface tracker and the
//! pass windows all index points by it.

use std::f64::consts::TAU;

/// Why a circle cannot be made.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CircleError {
    /// A circle needs at least three points.
    #[error("the circle needs at least 3 points, got {n}")]
    TooFewPoints {
        /// The number asked for.
        n: usize,
    },
    /// The radius is not a finite positive number.
    #[error("radius must be finite and > 0, got {value}")]
    NotPositiveRadius {
        /// The radius asked for, metres.
        value: f64,
    },
}

/// The n points of the circular path in the x–y plane of the drilling frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    n: usize,
    radius_m: f64,
}

impl Circle {
    /// A circle of `n ≥ 3` points and radius `radius_m > 0`.
    pub fn new(n: usize, radius_m: f64) -> Result<Self, CircleError> {
        if n < 3 {
            return Err(CircleError::TooFewPoints { n });
        }
        if !(radius_m.is_finite() && radius_m > 0.0) {
            return Err(CircleError::NotPositiveRadius { value: radius_m });
        }
        Ok(Self { n, radius_m })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: a circle has at least three points.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Radius in metres.
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// Angle of point i, θ_i = 2πi/n.
    pub fn angle(&self, i: usize) -> f64 {
        TAU * i as f64 / self.n as f64
    }

    /// The point nearest to `angle_rad`: the point whose zone holds it.
    pub fn nearest(&self, angle_rad: f64) -> usize {
        ((angle_rad.rem_euclid(TAU) / TAU * self.n as f64).round() as usize) % self.n
    }

    /// The first point at or after `angle_rad` in the direction of travel (growing angles).
    pub fn ahead(&self, angle_rad: f64) -> usize {
        ((angle_rad.rem_euclid(TAU) / TAU * self.n as f64).ceil() as usize) % self.n
    }

    /// The x–y position on the circle at an angle.
    pub fn xy(&self, angle_rad: f64) -> [f64; 2] {
        let (sin, cos) = angle_rad.sin_cos();
        [self.radius_m * cos, self.radius_m * sin]
    }
}
