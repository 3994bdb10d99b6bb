//! The shell's surface along the drilling circle, fitted online to the heights where the burr
//! first touched it.
//!
//! Each first contact gives one height z at one place (x, y) of the circle. Two models:
//!
//! - [`SurfaceModel::Plane`]: z = a + b·x + c·y (the journal version of the paper, arXiv
//!   2406.14135, fits a plane online).
//! - [`SurfaceModel::Quadric`]: a quadric z = a + b·x + c·y + d·(x² − y²) + e·2xy. On a circle
//!   x² + y² = R² is constant, so a general quadric's rotationally symmetric part cannot be told
//!   from the constant there: these five terms are all of a quadric that contacts on one circle
//!   determine (in angle, the Fourier series of z(θ) up to the second harmonic). It follows the
//!   saddle a tilted, offset ellipsoid shows along the circle, which a plane cannot.
//!
//! The fit is least squares. Its stated error at a place is the standard error of the fitted
//! height there, σ·√(φᵀ(ΦᵀΦ)⁻¹φ), with σ the residuals' standard deviation (never below the
//! contacts' stated noise, which stands in for it while the fit has no degrees of freedom left).

use nalgebra::{DMatrix, DVector};

/// Contacts beyond the coefficients a fit needs.
pub const SPARE_DEGREES: usize = 3;

/// Which surface is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceModel {
    /// A plane: three coefficients.
    Plane,
    /// The quadric terms a circle determines: five coefficients.
    Quadric,
}

impl SurfaceModel {
    /// Coefficients of the model.
    pub fn terms(self) -> usize {
        match self {
            SurfaceModel::Plane => 3,
            SurfaceModel::Quadric => 5,
        }
    }

    fn basis(self, x: f64, y: f64, out: &mut [f64]) {
        out[0] = 1.0;
        out[1] = x;
        out[2] = y;
        if self == SurfaceModel::Quadric {
            out[3] = x * x - y * y;
            out[4] = 2.0 * x * y;
        }
    }
}

/// Contacts gathered so far, fitted by either model.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceFit {
    contact_noise_m: f64,
    /// Length the coordinates are divided by, so that the normal equations stay well scaled.
    scale_m: f64,
    contacts: Vec<[f64; 3]>,
}

/// A fitted surface.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedSurface {
    model: SurfaceModel,
    scale_m: f64,
    coefficients: Vec<f64>,
    /// (ΦᵀΦ)⁻¹ in scaled coordinates.
    covariance_shape: DMatrix<f64>,
    sigma_m: f64,
    residual_rms_m: f64,
    contacts: usize,
}

impl SurfaceFit {
    /// No contacts yet. `scale_m` is the size of the region (the circle's radius);
    /// `contact_noise_m` the standard deviation of one contact height.
    pub fn new(scale_m: f64, contact_noise_m: f64) -> Self {
        Self {
            contact_noise_m: contact_noise_m.abs(),
            scale_m: if scale_m > 0.0 { scale_m } else { 1.0 },
            contacts: Vec::new(),
        }
    }

    /// Adds a contact at (x, y) with height z, metres. Non-finite contacts are ignored.
    pub fn add(&mut self, x_m: f64, y_m: f64, z_m: f64) {
        if x_m.is_finite() && y_m.is_finite() && z_m.is_finite() {
            self.contacts.push([x_m, y_m, z_m]);
        }
    }

    /// Contacts gathered.
    pub fn contacts(&self) -> usize {
        self.contacts.len()
    }

    /// The least-squares fit of `model`, or `None` while the contacts do not determine every
    /// coefficient with three degrees of freedom to spare (so that the residuals measure the
    /// fit's error), or lie in too small an arc to tell the terms apart.
    pub fn fit(&self, model: SurfaceModel) -> Option<FittedSurface> {
        let p = model.terms();
        let n = self.contacts.len();
        if n < p + SPARE_DEGREES {
            return None;
        }
        let mut normal = DMatrix::<f64>::zeros(p, p);
        let mut rhs = DVector::<f64>::zeros(p);
        let mut phi = vec![0.0; p];
        for &[x, y, z] in &self.contacts {
            model.basis(x / self.scale_m, y / self.scale_m, &mut phi);
            for r in 0..p {
                rhs[r] += phi[r] * z;
                for c in 0..p {
                    normal[(r, c)] += phi[r] * phi[c];
                }
            }
        }
        // A nearly singular system (contacts in a short arc) extrapolates wildly: refuse it.
        let eigen = normal.clone().symmetric_eigen();
        let (lo, hi) = eigen
            .eigenvalues
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
                (lo.min(e), hi.max(e))
            });
        const CONDITION_LIMIT: f64 = 1e8;
        if !(lo > 0.0 && hi / lo < CONDITION_LIMIT) {
            return None;
        }
        let inverse = normal.try_inverse()?;
        let coefficients = &inverse * rhs;
        let mut squares = 0.0;
        for &[x, y, z] in &self.contacts {
            model.basis(x / self.scale_m, y / self.scale_m, &mut phi);
            let fitted: f64 = phi
                .iter()
                .zip(coefficients.iter())
                .map(|(a, b)| a * b)
                .sum();
            squares += (z - fitted).powi(2);
        }
        let residual_rms_m = (squares / n as f64).sqrt();
        let sigma_m = (squares / (n - p) as f64).sqrt().max(self.contact_noise_m);
        Some(FittedSurface {
            model,
            scale_m: self.scale_m,
            coefficients: coefficients.iter().copied().collect(),
            covariance_shape: inverse,
            sigma_m,
            residual_rms_m,
            contacts: n,
        })
    }
}

impl FittedSurface {
    /// The fitted height at (x, y), metres.
    pub fn height_m(&self, x_m: f64, y_m: f64) -> f64 {
        let mut phi = [0.0; 5];
        self.model
            .basis(x_m / self.scale_m, y_m / self.scale_m, &mut phi);
        phi.iter().zip(&self.coefficients).map(|(a, b)| a * b).sum()
    }

    /// The standard error of [`height_m`](Self::height_m) at (x, y), metres.
    pub fn std_m(&self, x_m: f64, y_m: f64) -> f64 {
        let p = self.model.terms();
        let mut phi = [0.0; 5];
        self.model
            .basis(x_m / self.scale_m, y_m / self.scale_m, &mut phi);
        let phi = DVector::from_column_slice(&phi[..p]);
        let leverage = (phi.transpose() * &self.covariance_shape * &phi)[(0, 0)];
        self.sigma_m * leverage.max(0.0).sqrt()
    }

    /// Root mean square of the contacts' residuals, metres.
    pub fn residual_rms_m(&self) -> f64 {
        self.residual_rms_m
    }

    /// Contacts the fit used.
    pub fn contacts(&self) -> usize {
        self.contacts
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    const R: f64 = 8e-3;
    const NOISE: f64 = 5e-6;

    fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
        // Box–Muller: core has no distribution crate.
        let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
        (-2.0 * u.ln()).sqrt() * (TAU * v).cos()
    }

    /// Fits `truth` from `n` noisy contacts around the circle and checks the fit against it
    /// at 360 places: within 4 stated standard errors everywhere, and the stated error itself
    /// of the order of the noise.
    fn recovers(model: SurfaceModel, truth: impl Fn(f64, f64) -> f64, n: usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut fit = SurfaceFit::new(R, NOISE);
        for i in 0..n {
            let a = TAU * i as f64 / n as f64 + 0.01 * gaussian(&mut rng);
            let (x, y) = (R * a.cos(), R * a.sin());
            fit.add(x, y, truth(x, y) + NOISE * gaussian(&mut rng));
        }
        let surface = fit
            .fit(model)
            .expect("contacts all round determine the surface");
        for k in 0..360 {
            let a = TAU * k as f64 / 360.0;
            let (x, y) = (R * a.cos(), R * a.sin());
            let error = (surface.height_m(x, y) - truth(x, y)).abs();
            let std = surface.std_m(x, y);
            assert!(
                error <= 4.0 * std,
                "at {k}°: error {error:e} against std {std:e}"
            );
            assert!(std < NOISE, "stated error {std:e} at {k}°");
        }
        assert!((surface.residual_rms_m() - NOISE).abs() < 0.3 * NOISE);
    }

    #[test]
    fn a_tilted_plane_is_recovered_from_noisy_contacts() {
        // 4° about x and 2° about y, 1.3 mm up.
        let (sx, sy) = (4f64.to_radians().tan(), 2f64.to_radians().tan());
        recovers(SurfaceModel::Plane, |x, y| 1.3e-3 + sx * x - sy * y, 60);
    }

    #[test]
    fn a_saddle_is_recovered_by_the_quadric() {
        let truth =
            |x: f64, y: f64| 0.2e-3 + 0.05 * x + 0.02 * y + 3.0 * (x * x - y * y) + 5.0 * x * y;
        recovers(SurfaceModel::Quadric, truth, 60);
    }

    #[test]
    fn a_plane_cannot_follow_a_saddle_and_says_so() {
        // The plane's residuals carry the saddle, so its stated error grows with them.
        let mut fit = SurfaceFit::new(R, NOISE);
        for i in 0..60 {
            let a = TAU * i as f64 / 60.0;
            let (x, y) = (R * a.cos(), R * a.sin());
            fit.add(x, y, 3.0 * (x * x - y * y));
        }
        let plane = fit.fit(SurfaceModel::Plane).unwrap();
        // The saddle's amplitude on the circle is 3·R² = 192 µm; its rms 136 µm.
        assert!((plane.residual_rms_m() - 3.0 * R * R / 2f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn too_few_or_bunched_contacts_give_no_fit() {
        let mut fit = SurfaceFit::new(R, NOISE);
        for a in [0.0f64, 1.0, 2.0, 3.0, 4.0] {
            fit.add(R * a.cos(), R * a.sin(), 0.0);
        }
        assert!(
            fit.fit(SurfaceModel::Plane).is_none(),
            "five contacts leave a plane two spare degrees"
        );
        fit.add(R * 5f64.cos(), R * 5f64.sin(), 0.0);
        assert!(fit.fit(SurfaceModel::Plane).is_some());
        // Six contacts within a thousandth of a radian of each other: nearly collinear.
        let mut bunched = SurfaceFit::new(R, NOISE);
        for k in 0..6 {
            let a = 2e-4 * k as f64;
            bunched.add(R * a.cos(), R * a.sin(), 0.0);
        }
        assert!(bunched.fit(SurfaceModel::Plane).is_none());
        // Non-finite contacts are dropped.
        bunched.add(f64::NAN, 0.0, 0.0);
        assert_eq!(bunched.contacts(), 6);
    }
}
