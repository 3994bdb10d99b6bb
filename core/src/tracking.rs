//! What the force sensor tells the planner about each point: where the shell's surface is,
//! and, with the image's completion, how thick the shell is.
//!
//! **Surface.** The burr touches the untouched shell where its path first dips below the
//! surface, and leaves it where the path rises above it again. At each of those two places, in
//! the first lap a point's zone is touched, the path's height is the surface's (the groove cut
//! in earlier laps lies elsewhere). Those heights feed an online fit ([`crate::surface`]), and
//! a point never touched starts from the fitted surface plus a clearance rather than descending
//! through the air at the cutting speed.
//!
//! **Thickness.** A point the burr last passed at height z_pass, with surface s and read
//! completion c, says the shell there is (s − z_pass)/c thick. The median over the points with
//! mid-range completions (where the reading is most reliable) is the egg's thickness estimate,
//! and the spread of the per-point values its uncertainty. The commanded heights run ahead of
//! the cut by the arm's lag, but the same lag is in every point's figure, so the completion
//! the geometry implies, (s − z)/t̂, carries it consistently.

use crate::circle::Circle;
use crate::surface::{FittedSurface, SurfaceFit, SurfaceModel};

/// The lowest completion a point's figure counts toward the thickness estimate.
const THICKNESS_FROM: f64 = 0.35;
/// The highest (the reading of a nearly finished point is its least reliable).
const THICKNESS_TO: f64 = 0.75;
/// Points needed for a thickness estimate.
const THICKNESS_POINTS: usize = 5;

/// The egg's shell thickness as the points show it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thickness {
    /// The median of the per-point figures, metres.
    pub median_m: f64,
    /// Their spread (1.4826 × the median absolute deviation), metres.
    pub spread_m: f64,
    /// Points that gave a figure.
    pub points: usize,
}

/// The first surface sample in a zone: where on the circle, and the height.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ZoneSample {
    xy: [f64; 2],
    z_m: f64,
}

/// Per-point surface and pass record of one trial.
#[derive(Debug, Clone)]
pub struct SurfaceTracker {
    circle: Circle,
    xy: Vec<[f64; 2]>,
    model: SurfaceModel,
    contacts: SurfaceFit,
    /// The model's fit, or the plane's until the model's has contacts enough.
    fitted: Option<FittedSurface>,
    plane_fitted: Option<FittedSurface>,
    first_contact_lap: Vec<Option<u64>>,
    pass_z: Vec<Option<f64>>,
    /// The path's height at each point's last pass before its zone was first touched: the
    /// surface there is below it.
    air_z: Vec<Option<f64>>,
    /// The path's height at each point's first pass once touched: the surface is above it.
    contact_z: Vec<Option<f64>>,
    /// The first surface sample taken in each zone.
    zone_surface: Vec<Option<ZoneSample>>,
    was_in_contact: bool,
}

impl SurfaceTracker {
    /// For `circle`, fitting `model`; one surface sample's height is good to
    /// `sample_noise_m`.
    pub fn new(circle: &Circle, model: SurfaceModel, sample_noise_m: f64) -> Self {
        let n = circle.len();
        Self {
            circle: *circle,
            xy: (0..n).map(|i| circle.xy(circle.angle(i))).collect(),
            model,
            contacts: SurfaceFit::new(circle.radius_m(), sample_noise_m),
            fitted: None,
            plane_fitted: None,
            first_contact_lap: vec![None; n],
            pass_z: vec![None; n],
            air_z: vec![None; n],
            contact_z: vec![None; n],
            zone_surface: vec![None; n],
            was_in_contact: false,
        }
    }

    /// The circle.
    pub fn circle(&self) -> &Circle {
        &self.circle
    }

    /// The point whose zone holds `angle_rad` (the nearest point).
    pub fn zone(&self, angle_rad: f64) -> usize {
        self.circle.nearest(angle_rad)
    }

    /// One contact reading with the burr at `angle_rad`, its path at `z_m`, in lap `lap`.
    /// Returns whether the surface fit changed.
    pub fn on_reading(&mut self, angle_rad: f64, z_m: f64, lap: u64, in_contact: bool) -> bool {
        let zone = self.zone(angle_rad);
        if in_contact && self.first_contact_lap[zone].is_none() {
            self.first_contact_lap[zone] = Some(lap);
        }
        let transition = in_contact != self.was_in_contact;
        self.was_in_contact = in_contact;
        // Only where the shell is untouched, or was first touched in this very lap, is the
        // path's height at a transition the surface's.
        let fresh = self.first_contact_lap[zone].is_none_or(|first| first == lap);
        if !transition || !fresh {
            return false;
        }
        let [x, y] = self.circle.xy(angle_rad);
        self.zone_surface[zone].get_or_insert(ZoneSample { xy: [x, y], z_m });
        self.contacts.add(x, y, z_m);
        self.plane_fitted = self.contacts.fit(SurfaceModel::Plane);
        self.fitted = match self.model {
            SurfaceModel::Plane => None,
            model => self.contacts.fit(model),
        }
        .or_else(|| self.plane_fitted.clone());
        self.fitted.is_some()
    }

    /// Whether every zone has been in contact.
    fn all_touched(&self) -> bool {
        self.first_contact_lap.iter().all(Option::is_some)
    }

    /// `surface`'s height at point `i` and its standard error.
    fn at_point(&self, surface: &FittedSurface, i: usize) -> (f64, f64) {
        let [x, y] = self.xy[i];
        (surface.height_m(x, y), surface.std_m(x, y))
    }

    /// A zone's sample carried to its point along the fitted surface: the sample can lie
    /// anywhere in the zone (12° of a 30-point circle, 1.7 mm of an 8 mm one), and on a steep
    /// egg the shell falls a long way across it, and an uncarried sample makes the geometry
    /// call points done with shell left (see docs/experiments/2026-12-21-contact-fix.md). The
    /// fit's slope is good where its offset may not be.
    fn at_point_from(&self, sample: ZoneSample, i: usize) -> f64 {
        match self.current_fit() {
            Some(surface) => {
                let [x, y] = self.xy[i];
                let [sx, sy] = sample.xy;
                sample.z_m + surface.height_m(x, y) - surface.height_m(sx, sy)
            }
            None => sample.z_m,
        }
    }

    /// Whether point `i`'s zone has been in contact.
    pub fn touched(&self, i: usize) -> bool {
        self.first_contact_lap[i].is_some()
    }

    /// The fitted surface, once the samples determine it (a plane while they determine only
    /// that).
    pub fn surface(&self) -> Option<&FittedSurface> {
        self.fitted.as_ref()
    }

    /// The fitted surface's height at point `i` and its standard error, metres: the model's
    /// once every zone has been touched (it then interpolates), the plane's before.
    pub fn height_at(&self, i: usize) -> Option<(f64, f64)> {
        Some(self.at_point(self.current_fit()?, i))
    }

    /// The fit to read heights from: the model's once every zone has been touched (it then
    /// interpolates), the plane's before.
    fn current_fit(&self) -> Option<&FittedSurface> {
        if self.all_touched() {
            self.fitted.as_ref()
        } else {
            self.plane_fitted.as_ref()
        }
    }

    /// The surface at point `i`, metres, where it is known without extrapolating: sampled in
    /// its own zone, or else the fit's once every zone has been touched (the fit then
    /// interpolates between samples all round) if it lies between the path's heights at the
    /// point's last pass in the air and its first in contact, and else halfway between them.
    /// The burr met the shell there between those two passes, a lap's descent apart, whatever
    /// the fit says: samples come only where
    /// contact starts or ends, and a zone inside a long arc of contact has none, so the fit can
    /// be far off there, even on a near-level egg, and make the geometry call the point done
    /// with shell left (see docs/experiments/2026-12-21-contact-fix.md).
    pub fn sampled_height(&self, i: usize) -> Option<f64> {
        if let Some(sample) = self.zone_surface[i] {
            return Some(self.at_point_from(sample, i));
        }
        if !self.all_touched() {
            return None;
        }
        let (h, _) = self.height_at(i)?;
        Some(match (self.contact_z[i], self.air_z[i]) {
            // A fit outside the bracket is wrong there and says nothing more: the middle.
            (Some(below), Some(above)) if below <= above && !(below..=above).contains(&h) => {
                0.5 * (below + above)
            }
            _ => h,
        })
    }

    /// The surface at point `i` as well as it is known, metres: sampled in its zone, or else
    /// the fit's ([`height_at`](Self::height_at)); `None` before any fit.
    pub fn surface_at(&self, i: usize) -> Option<f64> {
        self.sampled_height(i)
            .or_else(|| self.height_at(i).map(|(h, _)| h))
    }

    /// The fitted plane's height at point `i` and its standard error, metres: where a
    /// never-touched point may start. The plane, not the model: a quadric fitted to the arc
    /// touched so far extrapolates far worse to the untouched side, and points placed by it
    /// ruptured the membrane by penetration (docs/design.md, "Methods"; see
    /// docs/experiments/2026-12-17-surface-fit-and-thickness.md).
    pub fn plane_height_at(&self, i: usize) -> Option<(f64, f64)> {
        Some(self.at_point(self.plane_fitted.as_ref()?, i))
    }

    /// Records that the burr passed point `i` with the path at `z_m`.
    pub fn passed(&mut self, i: usize, z_m: f64) {
        self.pass_z[i] = Some(z_m);
        if !self.touched(i) {
            self.air_z[i] = Some(z_m);
        } else if self.contact_z[i].is_none() {
            self.contact_z[i] = Some(z_m);
        }
    }

    /// The path's height when the burr last passed point `i`.
    pub fn pass_z(&self, i: usize) -> Option<f64> {
        self.pass_z[i]
    }

    /// The thickness estimate from the points' completions, once enough points are in the
    /// middle range.
    pub fn thickness(&self, completion: &[f64]) -> Option<Thickness> {
        let mut figures: Vec<f64> = (0..self.circle.len())
            .filter_map(|i| {
                let c = completion[i];
                if !(THICKNESS_FROM..=THICKNESS_TO).contains(&c) || !self.touched(i) {
                    return None;
                }
                let s = self.sampled_height(i)?;
                let depth = s - self.pass_z[i]?;
                (depth > 0.0).then(|| depth / c)
            })
            .collect();
        if figures.len() < THICKNESS_POINTS {
            return None;
        }
        let centre = median(&mut figures);
        let mut deviations: Vec<f64> = figures.iter().map(|f| (f - centre).abs()).collect();
        Some(Thickness {
            median_m: centre,
            spread_m: 1.4826 * median(&mut deviations),
            points: figures.len(),
        })
    }
}

/// The median of `values` (the mean of the middle two for an even count); sorts them.
pub(crate) fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use super::*;

    const R: f64 = 8e-3;

    /// A plane tilted 3° about x: z = 0.8 mm + tan 3° · y.
    fn surface(angle: f64) -> f64 {
        0.8e-3 + 3f64.to_radians().tan() * R * angle.sin()
    }

    /// Laps of a path that starts at the plane's top and descends 150 µm a lap, the burr in
    /// contact wherever the path is below the surface: the tracker fits the plane from the
    /// onsets and exits alone, to a few microns.
    #[test]
    fn the_surface_is_fitted_from_where_contact_starts_and_ends() {
        let circle = Circle::new(30, R).unwrap();
        let mut tracker = SurfaceTracker::new(&circle, SurfaceModel::Plane, 5e-6);
        let top = 0.8e-3 + 3f64.to_radians().tan() * R;
        let steps = 3000;
        for lap in 0..4u64 {
            for k in 0..steps {
                let a = TAU * k as f64 / steps as f64;
                let z = top - 150e-6 * (lap as f64 + k as f64 / steps as f64);
                tracker.on_reading(a, z, lap, z < surface(a));
            }
        }
        let fitted = tracker.surface().expect("a fit after four laps");
        for i in 0..30 {
            let (h, std) = tracker.height_at(i).unwrap();
            let truth = surface(circle.angle(i));
            assert!((h - truth).abs() < 8e-6, "point {i}: {h} against {truth}");
            assert!(std < 10e-6);
        }
        assert!(fitted.contacts() >= 4, "{}", fitted.contacts());
        // A zone's own sample, taken where contact started or ended in the zone (up to 6°
        // from its point, 44 µm of this slope), is carried to the point along the fit.
        let mut carried = 0;
        for i in 0..30 {
            if let Some(s) = tracker.sampled_height(i) {
                let truth = surface(circle.angle(i));
                assert!((s - truth).abs() < 8e-6, "point {i}: {s} against {truth}");
                carried += 1;
            }
        }
        assert!(carried >= 2, "{carried}");
        // Zones on the high side were touched; the lowest (270°) not yet after 600 µm of the
        // 838 µm spread.
        assert!(tracker.touched(circle.len() / 4));
        assert!(!tracker.touched(3 * circle.len() / 4));
    }

    #[test]
    fn the_thickness_is_the_median_of_the_mid_range_points() {
        let circle = Circle::new(30, R).unwrap();
        let mut tracker = SurfaceTracker::new(&circle, SurfaceModel::Plane, 5e-6);
        // A level surface at 0 sampled all round (contact over half of each of 8 arcs).
        for lap in 0..1u64 {
            for k in 0..800 {
                let a = TAU * k as f64 / 800.0;
                tracker.on_reading(a, 0.0, lap, (k / 50) % 2 == 0);
            }
        }
        assert!(tracker.surface().is_some());
        // A 300 µm shell, every point passed at depth c · 300 µm; two outliers.
        let completion: Vec<f64> = (0..30).map(|i| 0.4 + 0.012 * i as f64).collect();
        for (i, c) in completion.iter().enumerate() {
            let depth = if i == 3 {
                0.0
            } else if i == 4 {
                900e-6
            } else {
                c * 300e-6
            };
            tracker.passed(i, -depth);
        }
        let t = tracker.thickness(&completion).expect("enough points");
        assert!((t.median_m - 300e-6).abs() < 1e-6, "{t:?}");
        assert!(t.spread_m < 1e-6, "{t:?}");
        // Too few mid-range points: none.
        assert!(tracker.thickness(&[0.95; 30]).is_none());
    }

    #[test]
    fn a_fit_outside_the_passes_bracket_gives_way_to_their_middle() {
        let circle = Circle::new(30, R).unwrap();
        let mut tracker = SurfaceTracker::new(&circle, SurfaceModel::Plane, 5e-6);
        // Lap 0: every point passed in the air at 0.
        for i in 0..30 {
            tracker.passed(i, 0.0);
        }
        // Lap 1, the path at -150 µm: contact flickers over the first 60° with the readings'
        // heights on a false slope, then holds all round with no transition.
        for k in 0..60 {
            let a = (k as f64).to_radians();
            tracker.on_reading(a, -150e-6 + 1e-6 * k as f64, 1, k % 4 < 2);
        }
        for k in 60..360 {
            tracker.on_reading((k as f64).to_radians(), -150e-6, 1, true);
        }
        for i in 0..30 {
            tracker.passed(i, -150e-6);
        }
        // The plane through the flicker's samples is far off on the other side ...
        let (fit, _) = tracker.height_at(15).expect("a fit");
        assert!(!(-150e-6..=0.0).contains(&fit), "{fit}");
        // ... where the shell was met between the two passes: halfway.
        assert!((tracker.sampled_height(15).unwrap() + 75e-6).abs() < 1e-12);
        // A zone with a sample of its own keeps it.
        assert!(tracker.sampled_height(1).unwrap() > -150e-6);
        // Where the fit lies inside the bracket it stands.
        for i in 6..30 {
            let (h, _) = tracker.height_at(i).unwrap();
            if (-150e-6..=0.0).contains(&h) {
                assert_eq!(tracker.sampled_height(i), Some(h));
            }
        }
    }
}
