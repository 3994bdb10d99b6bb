//! The parametric mouse skull: the dorsal dome of an adult mouse, with a regional bone
//! thickness map and a smooth random field on it, the open sutures, the dura beneath and the
//! superior sagittal sinus under the midline, drawn per trial from `[skull]`.
//!
//! Skull frame (stereotaxic, flat skull): m mediolateral (+ right), a anteroposterior
//! (+ anterior), both from bregma, h height above the bregma–lambda line. The outer surface is
//! the height field
//!
//! S(m, a) = M(a) − s·(A·m² + B·m⁴),
//!
//! where M(a) is the midline profile, a parabola through bregma (a = 0) and lambda
//! (a = −L) that rises `midline_rise` midway, continued with its end slopes beyond them, and
//! A·m² + B·m⁴ the fall away from the midline fitted to the atlas (0.18 mm at 2 mm and
//! 1.12 mm at 4 mm lateral; s is the animal's scale). docs/specimens.md gives every figure's
//! source.
//!
//! Placement: the circle's centre (the drilling frame's x = y = 0) lies at the window's planned
//! centre plus the drawn placement error; the head is rolled (about AP) and pitched (about ML)
//! by the levelling's error about the surface point there. Drilling x runs along ML, y along AP.

use crate::settings::SkullConfig;
use nalgebra::{Rotation3, Vector3};
use rand::RngExt;
use serde::Serialize;

use crate::egg::{ColumnGeometry, sample};
use crate::field::RandomField;
use crate::streams::{Purpose, Streams};

/// The fall of the dome from the midline, quadratic term, 1/m: with [`DROP_QUARTIC_PER_M3`]
/// the fit of the atlas template's heights below the midline at 2 and 4 mm lateral (0.18 and
/// 1.12 mm; docs/specimens.md).
pub const DROP_QUADRATIC_PER_M: f64 = 0.11 / 3.0 * 1e3;
/// Its quartic term, 1/m³.
pub const DROP_QUARTIC_PER_M3: f64 = 0.025 / 12.0 * 1e9;
/// The coronal suture's curve a = κ·m² from bregma, 1/m (it runs laterally and forward;
/// assumed from atlas figures, docs/specimens.md).
pub const CORONAL_CURVATURE_PER_M: f64 = 100.0;
/// The lambdoid suture's curve a = −L + κ·m² from lambda, 1/m (assumed likewise).
pub const LAMBDOID_CURVATURE_PER_M: f64 = 80.0;
/// The modelled skull: this far either side of the midline, metres.
pub const HALF_WIDTH_M: f64 = crate::settings::SKULL_HALF_WIDTH_MM * 1e-3;
/// In front of bregma, metres.
pub const FRONT_M: f64 = 3.5e-3;
/// Behind lambda, metres.
pub const BEHIND_LAMBDA_M: f64 = 2.5e-3;
/// Over how far behind lambda the interparietal's extra thickness builds up, metres (its
/// thickness is measured 0.8–1.8 mm behind lambda).
const INTERPARIETAL_RAMP_M: f64 = 0.8e-3;
/// Over how far about bregma the midline ridge passes from its sagittal to its frontal height,
/// metres.
const RIDGE_BLEND_M: f64 = 0.5e-3;

/// One mouse's skull, as drawn (SI).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SkullParams {
    /// Bregma to lambda, metres.
    pub bregma_lambda_m: f64,
    /// The midline's rise above the bregma–lambda line midway, metres.
    pub midline_rise_m: f64,
    /// Scale of the fall away from the midline (1: the atlas template).
    pub dome_scale: f64,
    /// Mean parietal thickness, metres.
    pub parietal_thickness_m: f64,
    /// Standard deviation of the random thickness field, metres.
    pub thickness_variation_m: f64,
    /// Its correlation length, metres.
    pub thickness_correlation_length_m: f64,
    /// Extra thickness at the sagittal midline, metres.
    pub sagittal_ridge_m: f64,
    /// Extra thickness at the frontal midline, metres.
    pub frontal_ridge_m: f64,
    /// The ridges' half width, metres.
    pub ridge_half_width_m: f64,
    /// The interparietal's extra thickness, metres.
    pub interparietal_extra_m: f64,
    /// Bounds of the bone's thickness, metres.
    pub min_thickness_m: f64,
    /// Upper bound, metres.
    pub max_thickness_m: f64,
    /// Suture width, metres.
    pub suture_width_m: f64,
    /// Dura thickness, metres.
    pub dura_thickness_m: f64,
    /// The sinus's half width about the midline, metres.
    pub sinus_half_width_m: f64,
    /// The window's planned centre, ML, metres.
    pub window_ml_m: f64,
    /// AP, metres.
    pub window_ap_m: f64,
    /// Placement error along ML, metres.
    pub offset_ml_m: f64,
    /// Along AP, metres.
    pub offset_ap_m: f64,
    /// Roll about the AP axis, radians.
    pub roll_rad: f64,
    /// Pitch about the ML axis, radians.
    pub pitch_rad: f64,
    /// Seed of the thickness field.
    pub field_seed: u64,
}

impl SkullParams {
    /// Draws a skull from the scenario's distributions with a trial's streams: its shape,
    /// placement and layers each from their own.
    pub fn draw(config: &SkullConfig, streams: &Streams) -> Self {
        let (mm, um) = (1e-3, 1e-6);
        let shape = &mut streams.rng(Purpose::Shape);
        let place = &mut streams.rng(Purpose::Placement);
        let thickness = &mut streams.rng(Purpose::Thickness);
        Self {
            bregma_lambda_m: sample(&config.bregma_lambda_mm, shape) * mm,
            midline_rise_m: sample(&config.midline_rise_mm, shape) * mm,
            dome_scale: sample(&config.dome_scale, shape),
            parietal_thickness_m: sample(&config.parietal_thickness_um, thickness) * um,
            thickness_variation_m: config.thickness_variation_um * um,
            thickness_correlation_length_m: config.thickness_correlation_length_mm * mm,
            sagittal_ridge_m: config.sagittal_ridge_um * um,
            frontal_ridge_m: config.frontal_ridge_um * um,
            ridge_half_width_m: config.ridge_half_width_mm * mm,
            interparietal_extra_m: config.interparietal_extra_um * um,
            min_thickness_m: config.min_thickness_um * um,
            max_thickness_m: config.max_thickness_um * um,
            suture_width_m: sample(&config.suture_width_um, shape) * um,
            dura_thickness_m: sample(&config.dura_thickness_um, thickness) * um,
            sinus_half_width_m: sample(&config.sinus_half_width_mm, shape) * mm,
            window_ml_m: config.window_ml_mm * mm,
            window_ap_m: config.window_ap_mm * mm,
            offset_ml_m: sample(&config.offset_ml_mm, place) * mm,
            offset_ap_m: sample(&config.offset_ap_mm, place) * mm,
            roll_rad: sample(&config.roll_deg, place).to_radians(),
            pitch_rad: sample(&config.pitch_deg, place).to_radians(),
            field_seed: thickness.random(),
        }
    }

    /// The nominal skull: every distribution at its mean, no random field, placed exactly and
    /// level.
    pub fn nominal() -> Self {
        let mean = |d: &trepan_core::scenario::Dist| match *d {
            trepan_core::scenario::Dist::Fixed { value } => value,
            trepan_core::scenario::Dist::Uniform { min, max } => 0.5 * (min + max),
            trepan_core::scenario::Dist::Normal { mean, .. } => mean,
        };
        let c = SkullConfig::default();
        let (mm, um) = (1e-3, 1e-6);
        Self {
            bregma_lambda_m: mean(&c.bregma_lambda_mm) * mm,
            midline_rise_m: mean(&c.midline_rise_mm) * mm,
            dome_scale: mean(&c.dome_scale),
            parietal_thickness_m: mean(&c.parietal_thickness_um) * um,
            thickness_variation_m: 0.0,
            suture_width_m: mean(&c.suture_width_um) * um,
            dura_thickness_m: mean(&c.dura_thickness_um) * um,
            sinus_half_width_m: mean(&c.sinus_half_width_mm) * mm,
            offset_ml_m: 0.0,
            offset_ap_m: 0.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            ..Self::draw(&c, &Streams::with_specimen_key(0, 0))
        }
    }
}

/// What the bone is made of at a point of the dorsal skull.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SkullTissue {
    /// Cortical bone.
    Bone,
    /// An open suture (fibrous tissue between the bones).
    Suture,
}

/// A drawn skull placed in the drilling frame's horizontal coordinates: x, y about the
/// circle's centre, z about the surface height there until [`lift`](Skull::lift)ed.
#[derive(Debug, Clone)]
pub struct Skull {
    params: SkullParams,
    /// Drilling frame from skull frame: p = rotation·(s − pivot) + (0, 0, dz).
    rotation: Rotation3<f64>,
    /// The surface point under the circle's centre, skull frame.
    pivot: Vector3<f64>,
    dz: f64,
    /// The bone's thickness field.
    field: RandomField,
}

impl Skull {
    /// Places a skull: its window centre, with the placement error, under the circle's centre.
    pub fn new(params: SkullParams) -> Self {
        let field = RandomField::new(
            params.field_seed,
            params.thickness_correlation_length_m,
            params.thickness_variation_m,
        );
        let (m, a) = (
            params.window_ml_m + params.offset_ml_m,
            params.window_ap_m + params.offset_ap_m,
        );
        let mut skull = Self {
            params,
            rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), params.roll_rad)
                * Rotation3::from_axis_angle(&Vector3::x_axis(), params.pitch_rad),
            pivot: Vector3::zeros(),
            dz: 0.0,
            field,
        };
        skull.pivot = Vector3::new(m, a, skull.height(m, a).0);
        skull
    }

    /// The drawn parameters.
    pub fn params(&self) -> &SkullParams {
        &self.params
    }

    /// Moves the skull vertically by `dz`.
    pub fn lift(&mut self, dz: f64) {
        self.dz += dz;
    }

    /// The midline profile M(a) and its slope.
    fn midline(&self, a: f64) -> (f64, f64) {
        let (l, rise) = (self.params.bregma_lambda_m, self.params.midline_rise_m);
        let half = 0.5 * l;
        let parabola = |a: f64| rise * (1.0 - ((a + half) / half).powi(2));
        let slope = |a: f64| -2.0 * rise * (a + half) / (half * half);
        if a > 0.0 {
            (slope(0.0) * a, slope(0.0))
        } else if a < -l {
            (slope(-l) * (a + l), slope(-l))
        } else {
            (parabola(a), slope(a))
        }
    }

    /// The outer surface's height S(m, a) in the skull frame and its slopes (∂S/∂m, ∂S/∂a).
    pub fn height(&self, m: f64, a: f64) -> (f64, [f64; 2]) {
        let s = self.params.dome_scale;
        let (mid, mid_slope) = self.midline(a);
        let drop = DROP_QUADRATIC_PER_M * m * m + DROP_QUARTIC_PER_M3 * m.powi(4);
        let drop_slope = 2.0 * DROP_QUADRATIC_PER_M * m + 4.0 * DROP_QUARTIC_PER_M3 * m.powi(3);
        (mid - s * drop, [-s * drop_slope, mid_slope])
    }

    /// The skull-frame point of a drilling-frame point.
    fn to_skull(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse() * (p - Vector3::new(0.0, 0.0, self.dz)) + self.pivot
    }

    /// Whether a skull-frame (m, a) lies on the modelled dorsal skull.
    fn modelled(&self, m: f64, a: f64) -> bool {
        m.abs() <= HALF_WIDTH_M
            && a <= FRONT_M
            && a >= -(self.params.bregma_lambda_m + BEHIND_LAMBDA_M)
    }

    /// The outer surface height above (x, y) in the drilling frame and its unit outward
    /// normal there; `None` off the modelled dorsal skull.
    pub fn surface(&self, x: f64, y: f64) -> Option<(f64, Vector3<f64>)> {
        self.surface_near(x, y, None)
    }

    /// As [`surface`](Self::surface), starting Newton's iteration at `guess`.
    pub fn surface_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<(f64, Vector3<f64>)> {
        // F(z) = h − S(m, a) at the skull-frame point of (x, y, z): zero on the surface.
        let up = self.rotation.inverse() * Vector3::z();
        let mut z = guess.unwrap_or(self.dz);
        for _ in 0..50 {
            let s = self.to_skull(&Vector3::new(x, y, z));
            let (h, [sm, sa]) = self.height(s.x, s.y);
            let f = s.z - h;
            let df = up.z - sm * up.x - sa * up.y;
            if df <= 0.1 {
                return None;
            }
            let step = f / df;
            z -= step;
            if step.abs() < 1e-13 {
                let s = self.to_skull(&Vector3::new(x, y, z));
                if !self.modelled(s.x, s.y) {
                    return None;
                }
                let (_, [sm, sa]) = self.height(s.x, s.y);
                let normal = self.rotation * Vector3::new(-sm, -sa, 1.0).normalize();
                return Some((z, normal));
            }
        }
        None
    }

    /// The bone's thickness normal to the surface at skull-frame (m, a): the regional map
    /// plus the random field, within the drawn bounds.
    pub fn thickness_at(&self, m: f64, a: f64) -> f64 {
        let p = &self.params;
        let l = p.bregma_lambda_m;
        let smoothstep = |t: f64| {
            let t = t.clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        };
        // The midline ridge: sagittal behind bregma, frontal in front, blended across it.
        let frontal = smoothstep((a + RIDGE_BLEND_M) / (2.0 * RIDGE_BLEND_M));
        let ridge_height = p.sagittal_ridge_m + (p.frontal_ridge_m - p.sagittal_ridge_m) * frontal;
        let ridge = ridge_height * (-0.5 * (m / p.ridge_half_width_m).powi(2)).exp();
        let interparietal = p.interparietal_extra_m * smoothstep((-l - a) / INTERPARIETAL_RAMP_M);
        (p.parietal_thickness_m + ridge + interparietal + self.field.at(m, a))
            .clamp(p.min_thickness_m, p.max_thickness_m)
    }

    /// The tissue at skull-frame (m, a): suture within half its width of one of the sagittal
    /// (the midline between bregma and lambda), coronal (a = κ·m² from bregma) and lambdoid
    /// (a = −L + κ·m² from lambda) lines, bone elsewhere.
    pub fn tissue_at(&self, m: f64, a: f64) -> SkullTissue {
        let half = 0.5 * self.params.suture_width_m;
        let l = self.params.bregma_lambda_m;
        // Distance to a curve a = a0 + κm², to first order in its offset.
        let off_curve = |a0: f64, kappa: f64| {
            (a - a0 - kappa * m * m).abs() / (1.0 + (2.0 * kappa * m).powi(2)).sqrt()
        };
        let sagittal = if (-l..=0.0).contains(&a) {
            m.abs()
        } else {
            f64::INFINITY
        };
        let nearest = sagittal
            .min(off_curve(0.0, CORONAL_CURVATURE_PER_M))
            .min(off_curve(-l, LAMBDOID_CURVATURE_PER_M));
        if nearest <= half {
            SkullTissue::Suture
        } else {
            SkullTissue::Bone
        }
    }

    /// How far skull-frame ML `m` lies outside the superior sagittal sinus, metres (negative:
    /// over it).
    pub fn sinus_clearance(&self, m: f64) -> f64 {
        m.abs() - self.params.sinus_half_width_m
    }

    /// The vertical layering of bone and dura above (x, y): layers offset from the outer
    /// surface along its normal, so thicker along the vertical by 1/|n_z|.
    pub fn column(&self, x: f64, y: f64) -> Option<ColumnGeometry> {
        self.column_near(x, y, None)
    }

    /// As [`column`](Self::column), with a guess of the outer surface's height.
    pub fn column_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<ColumnGeometry> {
        let (outer_z, normal) = self.surface_near(x, y, guess)?;
        let s = self.to_skull(&Vector3::new(x, y, outer_z));
        let stretch = 1.0 / normal.z.abs().max(0.2);
        let bone = self.thickness_at(s.x, s.y) * stretch;
        let dura = self.params.dura_thickness_m * stretch;
        Some(ColumnGeometry {
            outer_z,
            membrane_top_z: outer_z - bone,
            membrane_bottom_z: outer_z - bone - dura,
            suture: self.tissue_at(s.x, s.y) == SkullTissue::Suture,
            no_go: self.sinus_clearance(s.x) < 0.0,
        })
    }

    /// The top of the dome, drilling frame: the midline's peak midway between bregma and
    /// lambda (the level skull's highest point).
    pub fn top(&self) -> Option<Vector3<f64>> {
        let a = -0.5 * self.params.bregma_lambda_m;
        let peak = Vector3::new(0.0, a, self.height(0.0, a).0);
        Some(self.rotation * (peak - self.pivot) + Vector3::new(0.0, 0.0, self.dz))
    }

    /// The radius of the surface's mean curvature under the circle's centre, metres.
    pub fn window_curvature_radius_m(&self) -> f64 {
        let p = &self.params;
        let (m, a) = (self.pivot.x, self.pivot.y);
        let (_, [sm, sa]) = self.height(m, a);
        let smm = -p.dome_scale * (2.0 * DROP_QUADRATIC_PER_M + 12.0 * DROP_QUARTIC_PER_M3 * m * m);
        let half = 0.5 * p.bregma_lambda_m;
        let saa = if (-p.bregma_lambda_m..=0.0).contains(&a) {
            -2.0 * p.midline_rise_m / (half * half)
        } else {
            0.0
        };
        let bend = |second: f64, first: f64| second.abs() / (1.0 + first * first).powf(1.5);
        let mean = 0.5 * (bend(smm, sm) + bend(saa, sa));
        1.0 / mean.max(1e-6)
    }

    /// The bone's thickness under the circle's centre, normal to the surface, metres.
    pub fn centre_thickness_m(&self) -> f64 {
        self.thickness_at(self.pivot.x, self.pivot.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::specimen::Specimen;

    const MM: f64 = 1e-3;

    #[test]
    fn the_dome_matches_the_atlas_heights_below_the_midline() {
        let skull = Skull::new(SkullParams::nominal());
        // Heights below the midline 1–3 mm behind bregma (docs/specimens.md): the fit passes
        // through 2 and 4 mm; 2.5, 3 and 3.5 mm check it.
        for (m, below) in [
            (2.0, 0.18),
            (2.5, 0.31),
            (3.0, 0.52),
            (3.5, 0.78),
            (4.0, 1.12),
        ] {
            let a = -2.0 * MM;
            let fall = skull.height(0.0, a).0 - skull.height(m * MM, a).0;
            assert!((fall - below * MM).abs() < 0.025 * MM, "{m} mm: {fall}");
        }
        // The midline peaks midway between bregma and lambda at the drawn rise, and is level
        // at both.
        let p = skull.params();
        let l = p.bregma_lambda_m;
        assert!(skull.height(0.0, 0.0).0.abs() < 1e-15);
        assert!(skull.height(0.0, -l).0.abs() < 1e-15);
        assert!((skull.height(0.0, -0.5 * l).0 - p.midline_rise_m).abs() < 1e-15);
        assert!(skull.height(0.0, -0.5 * l).1[1].abs() < 1e-12);
    }

    #[test]
    fn a_level_skull_is_its_height_field_under_the_window() {
        let skull = Skull::new(SkullParams::nominal());
        let p = *skull.params();
        for (x, y) in [(0.0, 0.0), (1.0 * MM, -0.5 * MM), (-1.5 * MM, 1.2 * MM)] {
            let (z, n) = skull.surface(x, y).unwrap();
            let (m, a) = (p.window_ml_m + x, p.window_ap_m + y);
            let (h, [sm, sa]) = skull.height(m, a);
            let h0 = skull.height(p.window_ml_m, p.window_ap_m).0;
            assert!((z - (h - h0)).abs() < 1e-12, "{z} vs {}", h - h0);
            let expected = Vector3::new(-sm, -sa, 1.0).normalize();
            assert!((n - expected).norm() < 1e-12);
        }
        // 2.5 mm lateral the surface falls away from the midline: tilted about 17° there.
        let (_, n) = skull.surface(0.0, 0.0).unwrap();
        let tilt = n.z.acos().to_degrees();
        assert!((15.0..20.0).contains(&tilt), "{tilt}°");
        assert!(n.x > 0.0, "the normal leans away from the midline");
    }

    #[test]
    fn a_rolled_skull_carries_its_surface_with_it() {
        let p = SkullParams {
            roll_rad: 3f64.to_radians(),
            pitch_rad: -2f64.to_radians(),
            offset_ml_m: 0.2 * MM,
            ..SkullParams::nominal()
        };
        let skull = Skull::new(p);
        let level = Skull::new(SkullParams {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            ..p
        });
        // A point of the level skull's surface, turned by the roll and pitch about the circle's
        // centre, is on the turned skull's surface, with its normal turned.
        for (x, y) in [(0.8 * MM, 0.3 * MM), (-1.2 * MM, -0.9 * MM)] {
            let (z, n) = level.surface(x, y).unwrap();
            let turned = skull.rotation * Vector3::new(x, y, z);
            let (z2, n2) = skull.surface(turned.x, turned.y).unwrap();
            assert!((z2 - turned.z).abs() < 1e-11, "{z2} vs {}", turned.z);
            assert!((n2 - skull.rotation * n).norm() < 1e-9);
        }
        // The circle's centre stays on the surface at z = 0, and a guess changes nothing.
        assert!(skull.surface(0.0, 0.0).unwrap().0.abs() < 1e-12);
        let (z, _) = skull.surface(1e-3, 1e-3).unwrap();
        let (near, _) = skull.surface_near(1e-3, 1e-3, Some(z + 0.4e-3)).unwrap();
        assert!((near - z).abs() < 1e-12);
        // Off the modelled skull there is no surface.
        assert!(skull.surface(4.0 * MM, 0.0).is_none());
    }

    #[test]
    fn the_thickness_map_is_regional_and_within_its_bounds() {
        let c = SkullConfig::default();
        for seed in 0..50 {
            let p = SkullParams::draw(&c, &Streams::with_specimen_key(seed, 0));
            let skull = Skull::new(p);
            for i in 0..=20 {
                for j in 0..=30 {
                    let (m, a) = (
                        -5.0 * MM + i as f64 * 0.5 * MM,
                        3.0 * MM - j as f64 * 0.3 * MM,
                    );
                    let t = skull.thickness_at(m, a);
                    assert!(
                        (c.min_thickness_um * 1e-6..=c.max_thickness_um * 1e-6).contains(&t),
                        "{t} at ({m}, {a})"
                    );
                }
            }
        }
        // Without the field: the parietal at its mean, the sagittal strip and the frontal
        // midline raised by their ridges, the interparietal by its extra.
        let skull = Skull::new(SkullParams::nominal());
        let p = *skull.params();
        let um = |t: f64| t * 1e6;
        let parietal = skull.thickness_at(2.0 * MM, -2.0 * MM);
        assert!(
            (um(parietal) - um(p.parietal_thickness_m)).abs() < 0.1,
            "{parietal}"
        );
        let sagittal = skull.thickness_at(0.0, -2.0 * MM);
        assert!((um(sagittal - p.parietal_thickness_m) - um(p.sagittal_ridge_m)).abs() < 0.1);
        let frontal = skull.thickness_at(0.0, 1.5 * MM);
        assert!((um(frontal - p.parietal_thickness_m) - um(p.frontal_ridge_m)).abs() < 0.1);
        let interparietal = skull.thickness_at(2.0 * MM, -p.bregma_lambda_m - 1.2 * MM);
        assert!(
            (um(interparietal - p.parietal_thickness_m) - um(p.interparietal_extra_m)).abs() < 0.1
        );
        // The field has the asked spread over the parietal.
        let spread = SkullParams {
            thickness_variation_m: 19e-6,
            ..SkullParams::nominal()
        };
        let skull = Skull::new(spread);
        let samples: Vec<f64> = (0..400)
            .map(|k| {
                skull.thickness_at(
                    1.0 * MM + (k % 20) as f64 * 0.1 * MM,
                    -(k / 20) as f64 * 0.2 * MM - 0.3 * MM,
                )
            })
            .collect();
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let sd =
            (samples.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / samples.len() as f64).sqrt();
        assert!(sd > 8e-6 && sd < 35e-6, "{sd}");
    }

    #[test]
    fn sutures_lie_where_they_are_placed() {
        let skull = Skull::new(SkullParams::nominal());
        let p = *skull.params();
        let half = 0.5 * p.suture_width_m;
        let l = p.bregma_lambda_m;
        let at = |m: f64, a: f64| skull.tissue_at(m, a);
        // Sagittal: on the midline between bregma and lambda, not behind lambda (the
        // interparietal spans the midline) nor in front of bregma (the frontal suture fuses).
        assert_eq!(at(0.0, -2.0 * MM), SkullTissue::Suture);
        assert_eq!(at(0.9 * half, -2.0 * MM), SkullTissue::Suture);
        assert_eq!(at(1.1 * half, -2.0 * MM), SkullTissue::Bone);
        assert_eq!(at(0.0, -l - 1.0 * MM), SkullTissue::Bone);
        assert_eq!(at(0.0, 1.0 * MM), SkullTissue::Bone);
        // Coronal and lambdoid along their curves.
        for m in [1.0 * MM, 2.5 * MM, -3.0 * MM] {
            assert_eq!(at(m, CORONAL_CURVATURE_PER_M * m * m), SkullTissue::Suture);
            assert_eq!(
                at(m, -l + LAMBDOID_CURVATURE_PER_M * m * m),
                SkullTissue::Suture
            );
            assert_eq!(
                at(m, CORONAL_CURVATURE_PER_M * m * m - 0.3 * MM),
                SkullTissue::Bone
            );
        }
        // The default window, 2.5 mm lateral and 2 mm behind bregma, lies on parietal bone.
        assert_eq!(at(p.window_ml_m, p.window_ap_m), SkullTissue::Bone);
        // The sinus under the midline.
        assert!(skull.sinus_clearance(0.0) < 0.0);
        assert!(skull.sinus_clearance(p.window_ml_m - 1.75 * MM) > 0.0);
    }

    #[test]
    fn columns_stack_bone_over_dura_along_the_normal() {
        let skull = Skull::new(SkullParams::nominal());
        let p = *skull.params();
        let c = skull.column(0.0, 0.0).unwrap();
        let (_, n) = skull.surface(0.0, 0.0).unwrap();
        let bone = skull.thickness_at(p.window_ml_m, p.window_ap_m);
        assert!(((c.outer_z - c.membrane_top_z) * n.z - bone).abs() < 1e-12);
        assert!(
            ((c.membrane_top_z - c.membrane_bottom_z) * n.z - p.dura_thickness_m).abs() < 1e-12
        );
    }

    #[test]
    fn the_dura_over_the_sinus_is_no_go_and_nowhere_else() {
        let skull = Skull::new(SkullParams::nominal());
        let p = *skull.params();
        // The drilling frame's origin is the window's centre, ML 2.5 mm: the midline lies
        // 2.5 mm toward −x.
        let no_go = |x: f64, y: f64| skull.column(x, y).unwrap().no_go;
        for y in [-MM, 0.0, 1.5 * MM] {
            assert!(no_go(-p.window_ml_m, y), "over the midline at y {y}");
            assert!(no_go(-p.window_ml_m + 0.9 * p.sinus_half_width_m, y));
            assert!(!no_go(-p.window_ml_m + 1.1 * p.sinus_half_width_m, y));
            assert!(!no_go(0.0, y), "the window");
        }
    }

    #[test]
    fn draws_are_reproducible_and_within_the_config() {
        let c = SkullConfig::default();
        let a = SkullParams::draw(&c, &Streams::with_specimen_key(3, 0));
        assert_eq!(a, SkullParams::draw(&c, &Streams::with_specimen_key(3, 0)));
        for seed in 0..200 {
            let p = SkullParams::draw(&c, &Streams::with_specimen_key(seed, 0));
            assert!((3.7 * MM..=4.5 * MM).contains(&p.bregma_lambda_m));
            assert!((190e-6..=300e-6).contains(&p.parietal_thickness_m));
            assert!(p.roll_rad.abs() <= 3f64.to_radians() + 1e-12);
            // Every drawn skull lies under the default window's band.
            let skull = Skull::new(p);
            assert!(
                skull.heights_along_circle(2.1 * MM, 360).is_some(),
                "seed {seed}"
            );
        }
    }
}
