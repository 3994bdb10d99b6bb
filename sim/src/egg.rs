//! The parametric egg: an ovoid shell with a smooth random thickness field and a membrane,
//! drawn per trial from the scenario's distributions.
//!
//! Shape: Hügelschäffer's egg curve, a surface of revolution whose radius at height u along its
//! axis (u = 0 at the middle, u = L/2 at the blunt top) is
//! ρ(u) = (B/2)·√((L² − 4u²)/(L² − 8wu + 4w²)), w = asymmetry·L (w = 0 is an ellipsoid; w > 0
//! makes the top blunter and moves the widest section toward it).
//!
//! Placement (the paper's set-up: the egg fixed in a clamp, the camera vertically above it, the
//! drill brought over it by an operator): the egg stands blunt end up in a clamp that holds it
//! `clamp_height` above its lower pole, on its axis, and tilts about that point (about x, then
//! y). The circle's centre is where the operator put the drill: the drawn offset from the
//! clamp's axis. The lever from the pivot to the blunt top turns a tilt into a sideways shift
//! of the apex, and the circle's distance from the apex is what spreads the shell's heights
//! along it (docs/simulator.md, "Placement").

use nalgebra::{Rotation3, Vector3};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use trepan_core::scenario::Dist;

use crate::settings::EggConfig;
use crate::streams::{Purpose, Streams};

use crate::field::RandomField;

/// Draws one value of a distribution. A truncated normal is sampled by rejection (its bounds
/// contain the mean, which validation guarantees, so rejection ends quickly); after many
/// misses it falls back to a uniform draw within the bounds.
pub fn sample(dist: &Dist, rng: &mut impl Rng) -> f64 {
    match *dist {
        Dist::Fixed { value } => value,
        Dist::Uniform { min, max } => {
            if min == max {
                min
            } else {
                rng.random_range(min..=max)
            }
        }
        Dist::Normal {
            mean,
            std,
            min,
            max,
        } => {
            let (lo, hi) = (
                min.unwrap_or(f64::NEG_INFINITY),
                max.unwrap_or(f64::INFINITY),
            );
            for _ in 0..1000 {
                let z: f64 = StandardNormal.sample(rng);
                let x = mean + std * z;
                if x >= lo && x <= hi {
                    return x;
                }
            }
            rng.random_range(lo.max(mean - 6.0 * std)..=hi.min(mean + 6.0 * std))
        }
    }
}

/// The parameters of one egg, as drawn (SI).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EggParams {
    /// Length L, metres.
    pub length_m: f64,
    /// Breadth B, metres.
    pub breadth_m: f64,
    /// Asymmetry w / L.
    pub asymmetry: f64,
    /// The clamp's axis from the circle centre (the operator's placement error), metres.
    pub offset_x_m: f64,
    /// Along y, metres.
    pub offset_y_m: f64,
    /// Tilt about x, about the clamp's pivot, radians.
    pub tilt_x_rad: f64,
    /// Tilt about y, radians.
    pub tilt_y_rad: f64,
    /// Height of the clamp's pivot above the egg's lower pole, metres.
    pub clamp_height_m: f64,
    /// Mean shell thickness, metres.
    pub shell_thickness_m: f64,
    /// Standard deviation of the thickness field, metres.
    pub shell_thickness_variation_m: f64,
    /// Correlation length of the thickness field, metres.
    pub shell_correlation_length_m: f64,
    /// Membrane thickness, metres.
    pub membrane_thickness_m: f64,
    /// Seed of the thickness field.
    pub field_seed: u64,
}

impl EggParams {
    /// Draws an egg from the scenario's distributions with a trial's streams: its shape,
    /// placement and thickness each from their own.
    pub fn draw(config: &EggConfig, streams: &Streams) -> Self {
        let mm = 1e-3;
        let shape = &mut streams.rng(Purpose::Shape);
        let place = &mut streams.rng(Purpose::Placement);
        let thickness = &mut streams.rng(Purpose::Thickness);
        Self {
            length_m: sample(&config.length_mm, shape) * mm,
            breadth_m: sample(&config.breadth_mm, shape) * mm,
            asymmetry: sample(&config.asymmetry, shape),
            offset_x_m: sample(&config.offset_x_mm, place) * mm,
            offset_y_m: sample(&config.offset_y_mm, place) * mm,
            tilt_x_rad: sample(&config.tilt_x_deg, place).to_radians(),
            tilt_y_rad: sample(&config.tilt_y_deg, place).to_radians(),
            clamp_height_m: config.clamp_height_mm * mm,
            shell_thickness_m: sample(&config.shell_thickness_mm, thickness) * mm,
            shell_thickness_variation_m: config.shell_thickness_variation_mm * mm,
            shell_correlation_length_m: config.shell_correlation_length_mm * mm,
            membrane_thickness_m: sample(&config.membrane_thickness_mm, thickness) * mm,
            field_seed: thickness.random(),
        }
    }

    /// The nominal egg (docs/simulator.md, "Sources"): L 57 mm, B 43 mm, asymmetry 0.1, centred,
    /// untilted, held 15 mm above its lower pole, a uniform 0.33 mm shell and a 0.085 mm
    /// membrane.
    pub fn nominal() -> Self {
        Self {
            length_m: 57e-3,
            breadth_m: 43e-3,
            asymmetry: 0.1,
            offset_x_m: 0.0,
            offset_y_m: 0.0,
            tilt_x_rad: 0.0,
            tilt_y_rad: 0.0,
            clamp_height_m: 15e-3,
            shell_thickness_m: 0.33e-3,
            shell_thickness_variation_m: 0.0,
            shell_correlation_length_m: 5e-3,
            membrane_thickness_m: 0.085e-3,
            field_seed: 1,
        }
    }

    /// The tilt magnitude: angle between the egg axis and the vertical, radians.
    pub fn tilt_rad(&self) -> f64 {
        self.tilt_x_rad.hypot(self.tilt_y_rad)
    }
}

/// A drawn egg placed in the drilling frame's horizontal coordinates: x, y relative to the
/// circle centre, z relative to the egg centre's height (the platform fixes the heights).
#[derive(Debug, Clone)]
pub struct Egg {
    params: EggParams,
    /// Egg centre.
    centre: Vector3<f64>,
    /// Unit axis toward the blunt top.
    axis: Vector3<f64>,
    /// w, metres.
    w: f64,
    /// The shell's thickness field.
    field: RandomField,
}

/// The layers of the shell under one point of the surface, along the vertical.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColumnGeometry {
    /// Height of the outer shell surface.
    pub outer_z: f64,
    /// Height of the shell–membrane interface.
    pub membrane_top_z: f64,
    /// Height of the membrane's underside.
    pub membrane_bottom_z: f64,
    /// Whether the hard layer here is a suture, the softer seam between two of a skull's
    /// bones (never on an egg): it wears under the band's suture law.
    pub suture: bool,
    /// Whether what lies under the soft layer here must never be reached (a skull's
    /// sagittal sinus; never on an egg): the burr touching the soft layer here fails the trial.
    pub no_go: bool,
}

impl Egg {
    /// Places an egg: centre at (offset_x, offset_y, 0), axis tilted.
    pub fn new(params: EggParams) -> Self {
        let axis = Rotation3::from_axis_angle(&Vector3::y_axis(), params.tilt_y_rad)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), params.tilt_x_rad)
            * Vector3::z();
        let field = RandomField::new(
            params.field_seed,
            params.shell_correlation_length_m,
            params.shell_thickness_variation_m,
        );
        // The pivot sits on the clamp's axis, `lever` below the egg's centre when upright.
        let lever = 0.5 * params.length_m - params.clamp_height_m;
        Self {
            centre: Vector3::new(params.offset_x_m, params.offset_y_m, 0.0)
                + lever * (axis - Vector3::z()),
            axis,
            w: params.asymmetry * params.length_m,
            params,
            field,
        }
    }

    /// The drawn parameters.
    pub fn params(&self) -> &EggParams {
        &self.params
    }

    /// Moves the egg vertically by `dz`.
    pub fn lift(&mut self, dz: f64) {
        self.centre.z += dz;
    }

    /// ρ(u)² and its derivative in u.
    fn profile_sq(&self, u: f64) -> (f64, f64) {
        let (l, b, w) = (self.params.length_m, self.params.breadth_m, self.w);
        let num = l * l - 4.0 * u * u;
        let den = l * l - 8.0 * w * u + 4.0 * w * w;
        let k = 0.25 * b * b;
        (
            k * num / den,
            k * (-8.0 * u * den + 8.0 * w * num) / (den * den),
        )
    }

    /// Signed implicit function of the outer surface (negative inside) and its gradient.
    fn implicit(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let d = p - self.centre;
        let u = d.dot(&self.axis);
        let half = 0.5 * self.params.length_m;
        let radial_sq = d.norm_squared() - u * u;
        if u.abs() >= half {
            // Beyond the ends: outside, distance-like value keeps bisection working.
            let excess = u.abs() - half;
            return (radial_sq + excess * excess + 1e-12, d);
        }
        let (g, dg) = self.profile_sq(u);
        let value = radial_sq - g;
        let gradient = 2.0 * (d - u * self.axis) - dg * self.axis;
        (value, gradient)
    }

    /// Height of the egg's top (the highest point of the outer surface above the centre is at
    /// most L/2 + a little for the tilt).
    fn upper_bound_z(&self) -> f64 {
        self.centre.z + self.params.length_m
    }

    /// The outer surface height above (x, y), and the surface's unit outward normal there.
    /// `None` when the vertical line misses the egg.
    pub fn surface(&self, x: f64, y: f64) -> Option<(f64, Vector3<f64>)> {
        self.surface_near(x, y, None)
    }

    /// As [`surface`](Self::surface), starting the search at `guess` (the height found at a
    /// nearby point), which makes voxelising a band much faster.
    pub fn surface_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<(f64, Vector3<f64>)> {
        let outside = |z: f64| self.implicit(&Vector3::new(x, y, z)).0 > 0.0;
        // Bracket the first crossing from above: hi outside, lo inside.
        let bracket = guess.and_then(|g| {
            let mut width = 50e-6;
            for _ in 0..8 {
                let (hi, lo) = (g + width, g - width);
                if outside(hi) && !outside(lo) {
                    return Some((hi, lo));
                }
                width *= 2.0;
            }
            None
        });
        let (mut hi, mut lo) = match bracket {
            Some(b) => b,
            None => {
                // March down from above the egg until inside.
                let step = 0.25e-3;
                let mut hi = self.upper_bound_z();
                let mut z = hi;
                loop {
                    if z <= self.centre.z {
                        return None;
                    }
                    if !outside(z) {
                        break (hi, z);
                    }
                    hi = z;
                    z -= step;
                }
            }
        };
        while hi - lo > 1e-11 {
            let mid = 0.5 * (lo + hi);
            if outside(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let z = 0.5 * (lo + hi);
        let (_, gradient) = self.implicit(&Vector3::new(x, y, z));
        Some((z, gradient.normalize()))
    }

    /// The highest point of the outer surface, (x, y, z): where the surface's normal is
    /// vertical, found by stepping up the slope one curvature radius at a time.
    pub fn apex(&self) -> Option<Vector3<f64>> {
        // The blunt top's radius of curvature is about B/2 (exactly B²/2L at an ellipsoid's
        // pole): a step of that length times the slope lands near the apex.
        let step = 0.5 * self.params.breadth_m;
        let (mut x, mut y) = (self.centre.x, self.centre.y);
        let mut z = None;
        for _ in 0..60 {
            let (height, n) = self.surface_near(x, y, z)?;
            z = Some(height);
            let (dx, dy) = (n.x / n.z, n.y / n.z);
            if dx.hypot(dy) < 1e-12 {
                break;
            }
            // Uphill: the slope is −(n_x, n_y)/n_z.
            x -= step * dx;
            y -= step * dy;
        }
        z.map(|z| Vector3::new(x, y, z))
    }

    /// Shell thickness (normal to the surface) at the surface point above (x, y).
    pub fn shell_thickness(&self, x: f64, y: f64) -> f64 {
        let p = &self.params;
        // Never thinner than a third of the mean, whatever the field does.
        (p.shell_thickness_m + self.field.at(x, y)).max(p.shell_thickness_m / 3.0)
    }

    /// The vertical layering of shell and membrane above (x, y). The layers are offsets of the
    /// outer surface along its normal; along the vertical they are thicker by 1/|n_z|.
    pub fn column(&self, x: f64, y: f64) -> Option<ColumnGeometry> {
        self.column_near(x, y, None)
    }

    /// As [`column`](Self::column), with a guess of the outer surface's height.
    pub fn column_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<ColumnGeometry> {
        let (outer_z, normal) = self.surface_near(x, y, guess)?;
        let stretch = 1.0 / normal.z.abs().max(0.2);
        let shell = self.shell_thickness(x, y) * stretch;
        let membrane = self.params.membrane_thickness_m * stretch;
        Some(ColumnGeometry {
            outer_z,
            membrane_top_z: outer_z - shell,
            membrane_bottom_z: outer_z - shell - membrane,
            suture: false,
            no_go: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::specimen::Specimen;

    /// An ellipsoid (no asymmetry), whose surface is known exactly.
    fn nominal() -> EggParams {
        EggParams {
            asymmetry: 0.0,
            ..EggParams::nominal()
        }
    }

    #[test]
    fn ellipsoid_surface_is_exact() {
        let egg = Egg::new(nominal());
        let (a, c) = (43e-3 / 2.0, 57e-3 / 2.0);
        for (x, y) in [(0.0, 0.0), (8e-3, 0.0), (3e-3, -5e-3)] {
            let (z, n) = egg.surface(x, y).unwrap();
            let expected = c * (1.0 - (x * x + y * y) / (a * a)).sqrt();
            assert!((z - expected).abs() < 1e-9, "{z} vs {expected}");
            assert!(n.z > 0.0);
        }
        assert!(egg.surface(30e-3, 0.0).is_none());
    }

    #[test]
    fn a_guess_finds_the_same_surface() {
        let mut p = nominal();
        p.tilt_x_rad = 0.1;
        p.asymmetry = 0.1;
        let egg = Egg::new(p);
        let (z, _) = egg.surface(7e-3, 2e-3).unwrap();
        for guess in [z, z + 0.3e-3, z - 2e-3] {
            let (near, _) = egg.surface_near(7e-3, 2e-3, Some(guess)).unwrap();
            assert!((near - z).abs() < 1e-10, "{near} vs {z}");
        }
    }

    #[test]
    fn tilt_raises_one_side_of_the_circle() {
        let mut p = nominal();
        p.tilt_y_rad = 8f64.to_radians();
        let egg = Egg::new(p);
        let (left, _) = egg.surface(-8e-3, 0.0).unwrap();
        let (right, _) = egg.surface(8e-3, 0.0).unwrap();
        // Rotating +y tips the top toward +x.
        assert!(right - left > 1e-3, "{left} {right}");
    }

    /// The height of a tilted ellipsoid (semi-axes a, a, c, centre `centre`, axis `axis`)
    /// above (x, y): the larger root of its quadratic along the vertical.
    fn ellipsoid_height(
        a: f64,
        c: f64,
        centre: Vector3<f64>,
        axis: Vector3<f64>,
        x: f64,
        y: f64,
    ) -> f64 {
        // |d|² − (d·k)² over a², plus (d·k)² over c², = 1, with d = (x, y, z) − centre.
        let p = Vector3::new(x, y, 0.0) - centre;
        let z = Vector3::z();
        let (a2, c2) = (a * a, c * c);
        let (pk, zk) = (p.dot(&axis), z.dot(&axis));
        let qa = (1.0 - zk * zk) / a2 + zk * zk / c2;
        let qb = 2.0 * ((p.dot(&z) - pk * zk) / a2 + pk * zk / c2);
        let qc = (p.norm_squared() - pk * pk) / a2 + pk * pk / c2 - 1.0;
        (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
    }

    #[test]
    fn height_spread_of_an_offset_ellipsoid_is_analytic() {
        let (a, c, r) = (43e-3 / 2.0, 57e-3 / 2.0, 8e-3);
        for d in [0.0, 1e-3, 3e-3] {
            let mut p = nominal();
            p.offset_x_m = d;
            let egg = Egg::new(p);
            let (lo, hi) = egg.heights_along_circle(r, 720).unwrap();
            let z = |rho: f64| c * (1.0 - rho * rho / (a * a)).sqrt();
            let expected = z((r - d).abs()) - z(r + d);
            assert!(
                ((hi - lo) - expected).abs() < 1e-8,
                "d {d}: {} vs {expected}",
                hi - lo
            );
            let apex = egg.apex().unwrap();
            assert!((apex.x - d).abs() < 1e-7 && apex.y.abs() < 1e-7, "{apex:?}");
        }
    }

    #[test]
    fn a_tilt_about_the_clamp_moves_the_apex_by_its_lever() {
        let (a, c, r) = (43e-3 / 2.0, 57e-3 / 2.0, 8e-3);
        let mut p = nominal();
        p.tilt_y_rad = 6f64.to_radians();
        let egg = Egg::new(p);
        // The pivot 15 mm above the lower pole: the centre swings on a lever of 13.5 mm.
        let axis = egg.axis;
        let centre = egg.centre;
        let lever = 28.5e-3 - 15e-3;
        assert!((centre - (lever * (axis - Vector3::z()))).norm() < 1e-12);
        let (lo, hi) = egg.heights_along_circle(r, 1440).unwrap();
        let heights: Vec<f64> = (0..1440)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / 1440.0;
                ellipsoid_height(a, c, centre, axis, r * t.cos(), r * t.sin())
            })
            .collect();
        let expected = heights.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - heights.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            ((hi - lo) - expected).abs() < 1e-8,
            "{} vs {expected}",
            hi - lo
        );
        // The apex of the tilted ellipsoid: where its normal is vertical. For an ellipsoid the
        // gradient of the quadric is vertical at centre + (Q⁻¹ẑ)/√(ẑ·Q⁻¹ẑ).
        let apex = egg.apex().unwrap();
        let (s2, k2) = (a * a, c * c);
        let q_inv_z = s2 * (Vector3::z() - axis * axis.z) + k2 * axis * axis.z;
        let expected_apex = centre + q_inv_z / q_inv_z.dot(&Vector3::z()).sqrt();
        assert!(
            (apex - expected_apex).norm() < 1e-7,
            "{apex:?} vs {expected_apex:?}"
        );
        // Tipping +y moves the top toward +x, by more than the centre moves.
        assert!(apex.x > centre.x && apex.x > 0.0);
    }

    #[test]
    fn thickness_field_has_the_asked_spread() {
        let mut p = nominal();
        p.shell_thickness_variation_m = 0.015e-3;
        let egg = Egg::new(p);
        let samples: Vec<f64> = (0..400)
            .map(|k| egg.shell_thickness((k % 20) as f64 * 3e-3, (k / 20) as f64 * 3e-3))
            .collect();
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let sd =
            (samples.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / samples.len() as f64).sqrt();
        assert!((mean - 0.33e-3).abs() < 0.01e-3, "{mean}");
        assert!(sd > 0.005e-3 && sd < 0.03e-3, "{sd}");
        // Smooth: nearby points are close.
        assert!(
            (egg.shell_thickness(1e-3, 1e-3) - egg.shell_thickness(1.02e-3, 1e-3)).abs() < 1e-6
        );
    }

    #[test]
    fn draws_are_reproducible_and_in_bounds() {
        let config = EggConfig::default();
        let a = EggParams::draw(&config, &Streams::with_specimen_key(5, 0));
        let b = EggParams::draw(&config, &Streams::with_specimen_key(5, 0));
        assert_eq!(a, b);
        for seed in 0..200 {
            let e = EggParams::draw(&config, &Streams::with_specimen_key(seed, 0));
            assert!((52e-3..=62e-3).contains(&e.length_m));
            assert!((0.24e-3..=0.42e-3).contains(&e.shell_thickness_m));
            assert!(e.tilt_x_rad.abs() <= 10f64.to_radians() + 1e-12);
        }
    }
}
