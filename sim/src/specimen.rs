//! The specimen: what the band, the camera and the trial need of the thing drilled, with the
//! egg ([`crate::egg`]) and the mouse skull ([`crate::skull`]) as its two kinds, chosen by the
//! scenario's `[specimen] kind`.
//!
//! A specimen is placed in the drilling frame's horizontal coordinates (x, y about the
//! circle's centre) with heights of its own until the trial lifts it so that the drilling
//! frame sits one burr radius above the highest point of its surface along the circle.

use crate::settings::{SimScenario, SpecimenKind};
use nalgebra::Vector3;
use trepan_core::outcome::{EggReport, SkullReport};

use crate::egg::{ColumnGeometry, Egg, EggParams};
use crate::skull::{Skull, SkullParams};
use crate::streams::Streams;

/// A placed specimen's geometry.
///
/// Contract: `surface_near` and `column_near` agree (the column's `outer_z` is the surface's
/// height) and return `None` exactly where the vertical line misses the modelled specimen; a
/// `guess` only speeds the search and never changes the answer beyond 1e-10 m; the layers of a
/// column are ordered `outer_z > membrane_top_z > membrane_bottom_z` (the hard layer, then the
/// soft one the burr must not break: the egg's membrane, the skull's dura).
pub trait Specimen: std::fmt::Debug + Send + Sync {
    /// The outer surface's height above (x, y) and its unit outward normal there.
    fn surface_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<(f64, Vector3<f64>)>;

    /// The layers under (x, y) along the vertical.
    fn column_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<ColumnGeometry>;

    /// Moves the specimen vertically by `dz`.
    fn lift(&mut self, dz: f64);

    /// The highest point of its top, (x, y, z) (for the placement report).
    fn highest_point(&self) -> Option<Vector3<f64>>;

    /// The surface's radius of curvature under the circle, metres: the hard layer's flexure
    /// under the burr's thrust is that of a shell of this radius.
    fn curvature_radius_m(&self) -> f64;

    /// The hard layer's thickness the force model and the flexure take, metres.
    fn hard_layer_thickness_m(&self) -> f64;

    /// Half breadth and half length of the (decorative) collider in the scene, metres.
    fn collider_half_m(&self) -> [f64; 2];

    /// The outer surface above (x, y).
    fn surface(&self, x: f64, y: f64) -> Option<(f64, Vector3<f64>)> {
        self.surface_near(x, y, None)
    }

    /// The outer surface along the circle of `radius_m` about the origin, at `samples` angles:
    /// (lowest, highest) height. `None` when the circle leaves the specimen.
    fn heights_along_circle(&self, radius_m: f64, samples: usize) -> Option<(f64, f64)> {
        let mut last = None;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..samples {
            let a = std::f64::consts::TAU * k as f64 / samples as f64;
            let (z, _) = self.surface_near(radius_m * a.cos(), radius_m * a.sin(), last)?;
            last = Some(z);
            lo = lo.min(z);
            hi = hi.max(z);
        }
        Some((lo, hi))
    }

    /// A boxed copy (the camera keeps the specimen as placed).
    fn boxed_clone(&self) -> Box<dyn Specimen>;

    /// Whether any column's hard layer may be a suture (so the camera has them to draw).
    fn has_sutures(&self) -> bool {
        false
    }

    /// The layering above (x, y), with no guess.
    fn column(&self, x: f64, y: f64) -> Option<ColumnGeometry> {
        self.column_near(x, y, None)
    }
}

impl Specimen for Egg {
    fn surface_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<(f64, Vector3<f64>)> {
        Egg::surface_near(self, x, y, guess)
    }
    fn column_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<ColumnGeometry> {
        Egg::column_near(self, x, y, guess)
    }
    fn lift(&mut self, dz: f64) {
        Egg::lift(self, dz)
    }
    fn highest_point(&self) -> Option<Vector3<f64>> {
        self.apex()
    }
    fn curvature_radius_m(&self) -> f64 {
        // The blunt top's curvature radius is about half the breadth.
        0.5 * self.params().breadth_m
    }
    fn hard_layer_thickness_m(&self) -> f64 {
        self.params().shell_thickness_m
    }
    fn collider_half_m(&self) -> [f64; 2] {
        [0.5 * self.params().breadth_m, 0.5 * self.params().length_m]
    }
    fn boxed_clone(&self) -> Box<dyn Specimen> {
        Box::new(self.clone())
    }
}

/// A mouse head's (decorative) collider: half breadth and half length, metres.
const HEAD_HALF_M: [f64; 2] = [6e-3, 11e-3];

impl Specimen for Skull {
    fn surface_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<(f64, Vector3<f64>)> {
        Skull::surface_near(self, x, y, guess)
    }
    fn column_near(&self, x: f64, y: f64, guess: Option<f64>) -> Option<ColumnGeometry> {
        Skull::column_near(self, x, y, guess)
    }
    fn lift(&mut self, dz: f64) {
        Skull::lift(self, dz)
    }
    fn highest_point(&self) -> Option<Vector3<f64>> {
        self.top()
    }
    fn curvature_radius_m(&self) -> f64 {
        self.window_curvature_radius_m()
    }
    fn hard_layer_thickness_m(&self) -> f64 {
        self.centre_thickness_m()
    }
    fn collider_half_m(&self) -> [f64; 2] {
        HEAD_HALF_M
    }
    fn has_sutures(&self) -> bool {
        true
    }
    fn boxed_clone(&self) -> Box<dyn Specimen> {
        Box::new(self.clone())
    }
}

/// A drawn specimen's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpecimenParams {
    /// An egg.
    Egg(EggParams),
    /// A mouse skull.
    Skull(SkullParams),
}

impl SpecimenParams {
    /// Draws the scenario's specimen with a trial's streams.
    pub fn draw(scenario: &SimScenario, streams: &Streams) -> Self {
        match scenario.specimen.kind {
            SpecimenKind::Egg => SpecimenParams::Egg(EggParams::draw(&scenario.egg, streams)),
            SpecimenKind::MouseSkull => {
                SpecimenParams::Skull(SkullParams::draw(&scenario.skull_config(), streams))
            }
        }
    }

    /// What it is, in words.
    pub fn name(&self) -> &'static str {
        match self {
            SpecimenParams::Egg(_) => "egg",
            SpecimenParams::Skull(_) => "mouse skull",
        }
    }

    /// The specimen placed under the circle (before the trial lifts it).
    pub fn place(&self) -> Box<dyn Specimen> {
        match *self {
            SpecimenParams::Egg(p) => Box::new(Egg::new(p)),
            SpecimenParams::Skull(p) => Box::new(Skull::new(p)),
        }
    }

    /// The report of the drawn specimen, in the scenario file's units: an egg's or a skull's.
    /// `placed` is this specimen as the trial placed it.
    pub fn report(
        &self,
        placement: &Placement,
        placed: &dyn Specimen,
    ) -> (Option<EggReport>, Option<SkullReport>) {
        match *self {
            SpecimenParams::Egg(p) => (Some(egg_report(&p, placement)), None),
            SpecimenParams::Skull(p) => (None, Some(skull_report(&p, placement, placed))),
        }
    }
}

/// The drawn skull, placed as `placed`, in the units of the scenario file.
fn skull_report(p: &SkullParams, placement: &Placement, placed: &dyn Specimen) -> SkullReport {
    let tilt = placed
        .surface(0.0, 0.0)
        .map_or(f64::NAN, |(_, n)| n.z.clamp(-1.0, 1.0).acos().to_degrees());
    SkullReport {
        bregma_lambda_mm: p.bregma_lambda_m * 1e3,
        midline_rise_mm: p.midline_rise_m * 1e3,
        dome_scale: p.dome_scale,
        parietal_thickness_um: p.parietal_thickness_m * 1e6,
        bone_thickness_um: placed.hard_layer_thickness_m() * 1e6,
        suture_width_um: p.suture_width_m * 1e6,
        dura_thickness_um: p.dura_thickness_m * 1e6,
        sinus_half_width_mm: p.sinus_half_width_m * 1e3,
        centre_ml_mm: (p.window_ml_m + p.offset_ml_m) * 1e3,
        centre_ap_mm: (p.window_ap_m + p.offset_ap_m) * 1e3,
        roll_deg: p.roll_rad.to_degrees(),
        pitch_deg: p.pitch_rad.to_degrees(),
        surface_tilt_deg: tilt,
        height_spread_mm: placement.height_spread_m * 1e3,
    }
}

/// Where the drawn egg's shell lies under the circle: what its placement did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Horizontal distance from the circle's centre to the shell's highest point, metres.
    pub apex_offset_m: f64,
    /// Highest minus lowest point of the shell along the circle, metres.
    pub height_spread_m: f64,
    /// The highest point of the shell along the circle, metres, in the egg's own heights.
    pub highest_m: f64,
}

impl Placement {
    /// Measures a placed specimen under a circle of `radius_m` about the origin; `None` when
    /// the circle leaves it.
    pub fn of(specimen: &dyn Specimen, radius_m: f64) -> Option<Self> {
        let (lo, hi) = specimen.heights_along_circle(radius_m, 720)?;
        let apex = specimen.highest_point()?;
        Some(Self {
            apex_offset_m: apex.x.hypot(apex.y),
            height_spread_m: hi - lo,
            highest_m: hi,
        })
    }
}

/// The drawn egg and its placement in the units of the scenario file.
pub fn egg_report(p: &EggParams, placement: &Placement) -> EggReport {
    EggReport {
        length_mm: p.length_m * 1e3,
        breadth_mm: p.breadth_m * 1e3,
        asymmetry: p.asymmetry,
        offset_x_mm: p.offset_x_m * 1e3,
        offset_y_mm: p.offset_y_m * 1e3,
        tilt_x_deg: p.tilt_x_rad.to_degrees(),
        tilt_y_deg: p.tilt_y_rad.to_degrees(),
        tilt_deg: p.tilt_rad().to_degrees(),
        shell_thickness_mm: p.shell_thickness_m * 1e3,
        membrane_thickness_mm: p.membrane_thickness_m * 1e3,
        clamp_height_mm: Some(p.clamp_height_m * 1e3),
        apex_offset_mm: Some(placement.apex_offset_m * 1e3),
        height_spread_mm: Some(placement.height_spread_m * 1e3),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scenario_draws_its_kind_from_the_trials_streams() {
        let egg = SimScenario::paper();
        let mut skull = egg.clone();
        skull.specimen.kind = SpecimenKind::MouseSkull;
        for seed in 0..20 {
            let streams = Streams::of(&egg, seed);
            assert_eq!(
                SpecimenParams::draw(&egg, &streams),
                SpecimenParams::Egg(EggParams::draw(&egg.egg, &streams))
            );
            let streams = Streams::of(&skull, seed);
            assert_eq!(
                SpecimenParams::draw(&skull, &streams),
                SpecimenParams::Skull(SkullParams::draw(&skull.skull_config(), &streams))
            );
        }
    }

    #[test]
    fn both_kinds_answer_the_same_questions_consistently() {
        let skull = SpecimenParams::Skull(SkullParams::nominal()).place();
        let egg = SpecimenParams::Egg(EggParams::nominal()).place();
        for specimen in [skull, egg] {
            let (z, n) = specimen.surface(0.5e-3, -0.3e-3).unwrap();
            let c = specimen
                .column_near(0.5e-3, -0.3e-3, Some(z + 1e-4))
                .unwrap();
            assert!((c.outer_z - z).abs() < 1e-10, "{specimen:?}");
            assert!(c.outer_z > c.membrane_top_z && c.membrane_top_z > c.membrane_bottom_z);
            assert!((n.norm() - 1.0).abs() < 1e-12 && n.z > 0.0);
            let mut lifted = specimen.boxed_clone();
            lifted.lift(-1e-3);
            let (z2, _) = lifted.surface(0.5e-3, -0.3e-3).unwrap();
            assert!((z2 - (z - 1e-3)).abs() < 1e-10);
            let top = specimen.highest_point().unwrap();
            let (lo, hi) = specimen.heights_along_circle(1.5e-3, 360).unwrap();
            assert!(top.z >= hi - 1e-9 && hi > lo, "{top:?} {hi} {lo}");
            assert!(specimen.curvature_radius_m() > 1e-3);
            assert!(specimen.hard_layer_thickness_m() > 1e-4);
        }
    }
}
