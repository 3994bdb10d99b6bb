//! The drilling methods the planner can follow (docs/design.md, "Methods").
//!
//! - **paper** (arXiv 2303.12265): every point starts at one height and sinks at (1 − c_i)·v0
//!   until the stop rule holds; perception is the image alone.
//! - **journal** (its journal version, arXiv 2406.14135, as far as its abstract describes it):
//!   the force sensor's first contacts fit a plane online, and a point never touched starts
//!   from that plane instead of descending through the air; otherwise the paper's law and
//!   stop rule. The journal's force LSTM is not reproduced: force enters through the surface.
//! - **trepan** (ours): the surface fitted as a quadric; each point stops at the hold
//!   completion and is lifted off its floor while the others finish, and drilling ends when
//!   every point is held; the image's calibrated completion is weighed against the force
//!   model's where one is given; the feed is force-limited; and no point is ever commanded
//!   below its surface by more than the egg's thickness estimate.
//!
//! Journal and trepan need a force sensor: the session errors when the platform sends no
//! samples.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::circle::Circle;
use crate::force::ForceEstimate;
use crate::surface::SurfaceModel;
use crate::tracking::{SurfaceTracker, Thickness, median};

/// The least completion at which a breakthrough the force shows is believed. The force alone is
/// not enough: on the paper's eggs the detector also fires where the shell is not through, and
/// a point held there fails the egg (see docs/experiments/2026-12-18-breakthrough-detector.md).
pub const BREAKTHROUGH_PLAUSIBLE_FROM: f64 = 0.5;

/// Which method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's.
    #[default]
    Paper,
    /// The journal version's plane fit.
    Journal,
    /// trepan's.
    Trepan,
}

impl Method {
    /// Its name in a scenario.
    pub fn name(self) -> &'static str {
        match self {
            Method::Paper => "paper",
            Method::Journal => "journal",
            Method::Trepan => "trepan",
        }
    }

    /// Whether it reads the force sensor.
    pub fn needs_force(self) -> bool {
        match self {
            Method::Paper => false,
            Method::Journal | Method::Trepan => true,
        }
    }

    /// Whether it reads the network's completions calibrated against the truth (and their
    /// spread), rather than as the network gives them: trepan's holds and floors compare a
    /// reading with completions the truth defines; the paper's and the journal's descents
    /// take the raw reading, as the real systems did.
    pub fn reads_calibrated_completion(self) -> bool {
        match self {
            Method::Paper | Method::Journal => false,
            Method::Trepan => true,
        }
    }
}

/// A method and its parameters, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodParams {
    /// Which method.
    pub method: Method,
    /// Journal, trepan: a never-touched point starts this far above the fitted surface, plus
    /// three of the fit's standard errors there.
    pub surface_clearance_m: f64,
    /// Trepan: a point stops lowering at this completion, and drilling ends when all have.
    pub hold_completion: f64,
    /// Trepan: a held point is lifted this far off its floor ...
    pub lift_m: f64,
    /// ... plus this compliance of the arm and handpiece at the burr times the highest
    /// contact force of the point's latest pass, m/N: while it cuts, the burr rides that far
    /// above its command, and it springs down by as much once the last shell under it goes.
    /// 0 lifts by `lift_m` alone.
    pub compliance_m_per_n: f64,
    /// Trepan: a point whose last pass read a thrust above this is not lowered until a pass
    /// reads less (a force-limited feed), newtons.
    pub thrust_limit_n: f64,
    /// Trepan: what a point's completion rises to is the median of its last this many fused
    /// readings (1: each reading as it comes). One frame that over-reads a point would
    /// otherwise hold it for good: the running maximum keeps every spike.
    pub median_of_readings: usize,
    /// Trepan: a point at the hold completion, or at its depth floor ([`MethodState::floor_z`])
    /// whatever its reading, is kept still until the force over it (the burr within a quarter
    /// of the points' spacing) settles: a kept pass without contact, or one whose peak fell by
    /// less than [`SETTLED_FALL`]. Only then is it held and lifted: a falling force is shell
    /// still giving way under the burr, a steady one the membrane
    /// (see docs/experiments/2026-12-21-hold-on-settled-force.md).
    pub hold_on_settled_force: bool,
    /// Trepan: from this completion on, a point is lowered only after a pass that read at
    /// most [`finish_thrust_limit_n`](Self::finish_thrust_limit_n) ...
    pub finish_from_completion: f64,
    /// ... newtons: the command's lead over the cut (force ÷ the arm's stiffness) springs into
    /// the membrane when the last shell under the burr gives way, so near the end it is kept
    /// under what the membrane bears (see docs/experiments/2026-12-24-finishing-the-cut.md).
    /// Equal to `thrust_limit_n`, it changes nothing.
    pub finish_thrust_limit_n: f64,
}

impl MethodParams {
    /// The paper's method (the other fields unused).
    pub fn paper() -> Self {
        Self {
            method: Method::Paper,
            surface_clearance_m: 30e-6,
            hold_completion: 0.9,
            lift_m: 20e-6,
            compliance_m_per_n: 0.0,
            thrust_limit_n: 0.15,
            median_of_readings: 1,
            hold_on_settled_force: false,
            finish_from_completion: 1.0,
            finish_thrust_limit_n: 0.15,
        }
    }
}

/// Standard deviation of one surface sample's height: the contact threshold is reached a few
/// microns into the shell, and the path's height is read at the reading's tick.
const SAMPLE_NOISE_M: f64 = 10e-6;

/// A thickness estimate is used only from this many points ...
const TRUSTED_POINTS: usize = 10;
/// ... with a spread of at most this share of it: an estimate from the first few points is
/// far off, and the floor it sets can hold a point with shell left
/// (see docs/experiments/2026-12-17-surface-fit-and-thickness.md).
const TRUSTED_SPREAD: f64 = 0.1;

/// The inverse-variance mean of a reading and the force model's (an exact reading, σ = 0,
/// wins outright).
fn weighed(c: f64, std: f64, force: ForceEstimate) -> f64 {
    if std <= 0.0 {
        return c;
    }
    let (w, w_force) = (std.powi(-2), force.std.powi(-2));
    ((w * c + w_force * force.completion) / (w + w_force)).clamp(0.0, 1.0)
}

/// The per-point state a force-reading method keeps.
#[derive(Debug, Clone)]
pub struct MethodState {
    params: MethodParams,
    tracker: SurfaceTracker,
    held: Vec<bool>,
    thickness: Option<Thickness>,
    /// The highest thrust read in each point's zone during the burr's latest pass there, N.
    zone_thrust: Vec<f64>,
    /// The zone of the latest reading.
    reading_zone: Option<usize>,
    /// The force model's latest reading of each point.
    force: Vec<Option<ForceEstimate>>,
    /// Each point's latest fused readings, oldest first, at most `median_of_readings` (kept
    /// only when that is more than one).
    recent: Vec<VecDeque<f64>>,
    /// Reused by [`fuse`](Self::fuse) to take each point's median of its recent readings.
    median_scratch: Vec<f64>,
    /// The point whose near window the latest reading fell in, and the pass through it so far.
    near: Option<(usize, NearPass)>,
    /// Per point: its latest two whole passes through its near window, the latest first.
    near_passes: Vec<[Option<NearPass>; 2]>,
    /// Per point: kept at the hold completion or at its depth floor until its force settles
    /// ([`MethodParams::hold_on_settled_force`]); unset only when a point kept at its floor is
    /// released ([`left_floor`](Self::left_floor)).
    kept: Vec<bool>,
    /// Per point: kept because its command reached its depth floor
    /// ([`reached_floor`](Self::reached_floor)), until the floor drops away from it
    /// ([`left_floor`](Self::left_floor)).
    floor_kept: Vec<bool>,
    /// Per point: its floor was found above the shell ([`hold`](Self::hold)), and it has
    /// none from then on.
    floor_above_shell: Vec<bool>,
}

/// A floor-kept point is released once its floor has dropped this far below its command: the
/// thickness estimate grows as more points reach mid-range, and a point kept at an early
/// floor keeps the shell under it (see docs/experiments/2026-12-21-settled-hold-test-seed.md).
/// About one surface sample's noise ([`SAMPLE_NOISE_M`]), so that the floor's small changes do
/// not release and keep a point over and over. Chosen, not fitted.
pub const FLOOR_RELEASE_M: f64 = 10e-6;

/// One pass of the burr through a point's near window.
#[derive(Debug, Clone, Copy, PartialEq)]
struct NearPass {
    /// Whether it was in contact at any reading.
    contact: bool,
    /// The highest contact force read, N.
    peak_n: f64,
    /// Whether the point was kept when the pass began and has not been released from its
    /// floor since (a release forgets the point's passes, the one under way too).
    kept: bool,
    /// The point's command when the pass began, m.
    command_z_m: f64,
}

impl NearPass {
    /// Whether this pass's peak fell by less than [`SETTLED_FALL`] from `before`'s: the
    /// force did not give way as shell under a still command does.
    fn steady_after(&self, before: &NearPass) -> bool {
        self.peak_n >= (1.0 - SETTLED_FALL) * before.peak_n
    }
}

/// A kept point's force has settled when a pass's peak fell by less than this share of the
/// one before: under a still command shell gives way pass by pass and the peak falls steeply,
/// while the membrane's stays steady. Chosen between the two, not fitted
/// (see docs/experiments/2026-12-21-hold-on-settled-force.md).
pub const SETTLED_FALL: f64 = 0.25;

/// Two passes are at one command when it moved by at most this between them: a stalled
/// point is lowered only while the force of a new pass is still under the limit, a fraction
/// of a second at about a micron a second.
const STILL_M: f64 = 2e-6;

/// A pass "over" a point is the burr within this share of the points' spacing of it: the
/// zone (half the spacing) reaches the shell toward the neighbours, which may still be there
/// when the point is through.
const NEAR_SHARE: f64 = 0.25;

impl MethodState {
    /// For a method that reads force; `None` for the paper's.
    pub fn new(params: MethodParams, circle: &Circle) -> Option<Self> {
        let model = match params.method {
            Method::Paper => return None,
            Method::Journal => SurfaceModel::Plane,
            Method::Trepan => SurfaceModel::Quadric,
        };
        Some(Self {
            params,
            tracker: SurfaceTracker::new(circle, model, SAMPLE_NOISE_M),
            held: vec![false; circle.len()],
            thickness: None,
            zone_thrust: vec![0.0; circle.len()],
            reading_zone: None,
            force: vec![None; circle.len()],
            recent: vec![VecDeque::new(); circle.len()],
            median_scratch: Vec::with_capacity(params.median_of_readings),
            near: None,
            near_passes: vec![[None; 2]; circle.len()],
            kept: vec![false; circle.len()],
            floor_kept: vec![false; circle.len()],
            floor_above_shell: vec![false; circle.len()],
        })
    }

    /// The parameters.
    pub fn params(&self) -> &MethodParams {
        &self.params
    }

    /// The surface record.
    pub fn tracker(&self) -> &SurfaceTracker {
        &self.tracker
    }

    /// Mutable surface record (contact readings and passes).
    pub fn tracker_mut(&mut self) -> &mut SurfaceTracker {
        &mut self.tracker
    }

    /// Records the contact force with the burr at `angle_rad` on the path at `z_m` (the path
    /// moving toward larger angles): a pass's figure starts afresh when the burr enters a zone
    /// and keeps the highest reading while it stays. Trepan, with the force over the limit:
    /// returns the burr's own point and the next two ahead, which the path must not go below
    /// `z_m` at: the path sinks toward points lowered since their last pass, and pressing on
    /// would only raise the force. Held level, not along the fitted surface: level never lowers
    /// a point, while the fit's slope can be wrong where the first lap's samples were taken
    /// late and lead the path into the shell (see docs/experiments/2026-12-18-force-limit.md).
    /// Two ahead: the spline toward the second would still sink the path before the next
    /// readings arrive (the burr moves 0.4 mm between estimates at 5 Hz, a quarter of the
    /// points' spacing), and each clamp would start from the sunken height.
    pub fn on_thrust(&mut self, angle_rad: f64, force_n: f64) -> Option<[usize; 3]> {
        let zone = self.tracker.zone(angle_rad);
        if self.reading_zone == Some(zone) {
            self.zone_thrust[zone] = self.zone_thrust[zone].max(force_n);
        } else {
            self.zone_thrust[zone] = force_n;
            self.reading_zone = Some(zone);
        }
        if self.params.method != Method::Trepan || force_n <= self.params.thrust_limit_n {
            return None;
        }
        let circle = self.tracker.circle();
        let ahead = circle.ahead(angle_rad);
        Some([zone, ahead, (ahead + 1) % circle.len()])
    }

    /// Records the contact force with the burr at `angle_rad`, and whether it is contact
    /// ([`crate::contact`]), with the nearest point commanded at `command_z_m`, for
    /// [`MethodParams::hold_on_settled_force`]: a pass through a point's near window ends
    /// when a reading falls outside it.
    pub fn on_near_force(
        &mut self,
        angle_rad: f64,
        force_n: f64,
        in_contact: bool,
        command_z_m: f64,
    ) {
        use std::f64::consts::{PI, TAU};
        if !self.params.hold_on_settled_force {
            // Nothing reads the passes: keep the force sample's path as it was.
            return;
        }
        let circle = self.tracker.circle();
        let i = circle.nearest(angle_rad);
        let spacing = TAU / circle.len() as f64;
        let off = (angle_rad - circle.angle(i) + PI).rem_euclid(TAU) - PI;
        let inside = off.abs() <= NEAR_SHARE * spacing;
        let force_n = if in_contact { force_n } else { 0.0 };
        match self.near {
            Some((j, ref mut pass)) if inside && j == i => {
                pass.contact |= in_contact;
                pass.peak_n = pass.peak_n.max(force_n);
            }
            previous => {
                if let Some((j, pass)) = previous {
                    let passes = &mut self.near_passes[j];
                    *passes = [Some(pass), passes[0]];
                }
                self.near = inside.then_some((
                    i,
                    NearPass {
                        contact: in_contact,
                        peak_n: force_n,
                        kept: self.kept[i],
                        command_z_m,
                    },
                ));
            }
        }
    }

    /// Whether point `i`'s force has settled while it was kept
    /// ([`MethodParams::hold_on_settled_force`]).
    fn force_settled(&self, i: usize) -> bool {
        match self.near_passes[i] {
            [Some(last), _] if last.kept && !last.contact => true,
            [Some(last), Some(before)] if last.kept && before.kept => last.steady_after(&before),
            _ => false,
        }
    }

    /// Whether point `i`, at `completion`, shows the membrane's signature while the finishing
    /// limit stalls it ([`MethodParams::finish_thrust_limit_n`]): its last two passes both in
    /// contact above that limit, at one command (so nothing lowered it between them), the
    /// later peak fallen by less than [`SETTLED_FALL`]. Under a still command shell gives way
    /// pass by pass, and the lead with it; the membrane does not, and a point stalled on it
    /// wears it through (see docs/experiments/2026-12-24-finishing-the-cut.md). The passes are
    /// recorded only with [`MethodParams::hold_on_settled_force`]; without it this is never so.
    fn through_while_stalled(&self, i: usize, completion: f64) -> bool {
        if completion < self.params.finish_from_completion {
            return false;
        }
        let limit = self.params.finish_thrust_limit_n;
        match self.near_passes[i] {
            [Some(last), Some(before)] => {
                last.contact
                    && before.contact
                    && before.peak_n > limit
                    && last.peak_n > limit
                    && (last.command_z_m - before.command_z_m).abs() <= STILL_M
                    && last.steady_after(&before)
            }
            _ => false,
        }
    }

    /// Whether point `i`, with `completion`, is kept at the hold completion or its depth floor
    /// until its force settles ([`MethodParams::hold_on_settled_force`]): it is then not
    /// lowered.
    pub fn awaits_settled_force(&self, i: usize, completion: f64) -> bool {
        self.params.hold_on_settled_force
            && !self.held[i]
            && (completion >= self.params.hold_completion || self.kept[i])
            && !self.force_settled(i)
    }

    /// Point `i`'s command has reached its depth floor ([`floor_z`](Self::floor_z)): with
    /// [`MethodParams::hold_on_settled_force`] it is kept there until its force settles, and
    /// then held by [`hold`](Self::hold) whatever its reading.
    pub fn reached_floor(&mut self, i: usize) {
        if self.params.hold_on_settled_force && !self.held[i] {
            self.kept[i] = true;
            self.floor_kept[i] = true;
        }
    }

    /// Point `i`'s depth floor is now at `floor_m`, with its command at `z_m`: a point kept at
    /// its floor is released, to be lowered on, once the floor has dropped more than
    /// [`FLOOR_RELEASE_M`] below the command; its passes while kept no longer count.
    pub fn left_floor(&mut self, i: usize, z_m: f64, floor_m: f64) {
        if self.floor_kept[i] && !self.held[i] && z_m - floor_m > FLOOR_RELEASE_M {
            self.release(i);
        }
    }

    /// Point `i`, kept at its floor, is lowered on; its passes while kept no longer count.
    fn release(&mut self, i: usize) {
        self.floor_kept[i] = false;
        self.kept[i] = false;
        self.near_passes[i] = [None; 2];
        // A pass under way began at the old floor: it must not count as a kept one.
        if let Some((j, pass)) = self.near.as_mut()
            && *j == i
        {
            pass.kept = false;
        }
    }

    /// Trepan: whether point `i`, at `completion`, may be lowered, its latest pass having read
    /// at most the thrust limit (from [`MethodParams::finish_from_completion`] on, the
    /// finishing limit). The arm is position-controlled: a point lowered faster than the burr
    /// cuts there only raises the force, and the command runs ahead of the cut by force ÷
    /// stiffness; when the shell under the burr gives way that lead is released into the
    /// membrane at once. Capping the force caps the lead, whatever the stiffness.
    pub fn may_lower(&self, i: usize, completion: f64) -> bool {
        if self.params.method != Method::Trepan {
            return true;
        }
        let limit = if completion >= self.params.finish_from_completion {
            self.params.finish_thrust_limit_n
        } else {
            self.params.thrust_limit_n
        };
        self.zone_thrust[i] <= limit
    }

    /// Trepan: how far to lift point `i` as it is held: [`MethodParams::lift_m`] plus the
    /// deflection its latest pass's contact force implies.
    pub fn lift_of(&self, i: usize) -> f64 {
        self.params.lift_m + self.params.compliance_m_per_n * self.zone_thrust[i]
    }

    /// The latest thickness estimate.
    pub fn thickness(&self) -> Option<Thickness> {
        self.thickness
    }

    /// Whether point `i` is held.
    pub fn is_held(&self, i: usize) -> bool {
        self.held[i]
    }

    /// How high a never-touched point `i` need start: the fitted surface plus the clearance
    /// and three standard errors; `None` for a touched point or without a fit.
    pub fn approach_z(&self, i: usize) -> Option<f64> {
        if self.tracker.touched(i) {
            return None;
        }
        let (h, std) = self.tracker.plane_height_at(i)?;
        Some(h + self.params.surface_clearance_m + 3.0 * std)
    }

    /// The deepest point `i` may be commanded (trepan): its surface where it was sampled in
    /// its own zone less the thickness estimate (none for a zone without a sample).
    pub fn floor_z(&self, i: usize) -> Option<f64> {
        if self.params.method != Method::Trepan {
            return None;
        }
        if self.floor_above_shell[i] {
            return None;
        }
        let t = self.thickness?;
        Some(self.tracker.sampled_height(i)? - t.median_m)
    }

    /// Keeps the force model's reading of point `i` (trepan).
    pub fn observe_force(&mut self, i: usize, read: ForceEstimate) {
        if self.params.method == Method::Trepan {
            self.force[i] = Some(read);
        }
    }

    /// Trepan: the image's estimate weighed against the force model's reading where both
    /// state their uncertainty (inverse-variance weights: the mean of two Gaussians' product),
    /// then, per point, the median of its last [`MethodParams::median_of_readings`] such
    /// readings. Other methods: the image's as it is. `levels` are the kept completions (for
    /// the thickness estimate that caps each point's depth, [`floor_z`](Self::floor_z)).
    ///
    /// The geometry's completion, (s − z_pass)/t̂, is not fused: once the surface samples
    /// were right it over-read (the path runs ahead of the cut by the arm's lag, and t̂ rests
    /// on the network's own mid-range readings), and taken as the larger of it and the
    /// image's it held points with shell left (see docs/experiments/2026-12-21-contact-fix.md).
    pub fn fuse(&mut self, image: &[f64], image_std: Option<&[f64]>, levels: &[f64]) -> Vec<f64> {
        if self.params.method != Method::Trepan {
            return image.to_vec();
        }
        if let Some(t) = self.tracker.thickness(levels)
            && t.points >= TRUSTED_POINTS
            && t.spread_m <= TRUSTED_SPREAD * t.median_m
        {
            self.thickness = Some(t);
        }
        let window = self.params.median_of_readings.max(1);
        let mut out = Vec::with_capacity(image.len());
        for (i, &c_image) in image.iter().enumerate() {
            let fused = match (image_std.map(|s| s[i]), self.force[i]) {
                (Some(s_image), Some(force)) => weighed(c_image, s_image, force),
                _ => c_image,
            };
            if window == 1 {
                // Each reading as it comes: nothing to keep.
                out.push(fused);
                continue;
            }
            let recent = &mut self.recent[i];
            if recent.len() == window {
                recent.pop_front();
            }
            recent.push_back(fused);
            // One buffer for every point's median: no allocation per point per observation.
            self.median_scratch.clear();
            self.median_scratch.extend(recent.iter().copied());
            out.push(median(&mut self.median_scratch));
        }
        out
    }

    /// Trepan: holds point `i` (a breakthrough there); whether it was not held yet.
    pub fn hold_point(&mut self, i: usize) -> bool {
        if self.params.method != Method::Trepan || self.held[i] {
            return false;
        }
        self.held[i] = true;
        true
    }

    /// Trepan: marks the points at or above the hold completion as held (for good), with
    /// [`MethodParams::hold_on_settled_force`] once their force has settled (and then also the
    /// points kept at their depth floors); returns the points newly held.
    pub fn hold(&mut self, levels: &[f64]) -> Vec<usize> {
        if self.params.method != Method::Trepan {
            return Vec::new();
        }
        let hold = self.params.hold_completion;
        let mut newly = Vec::new();
        for (i, &c) in levels.iter().enumerate() {
            if !self.held[i] && self.through_while_stalled(i, c) {
                self.held[i] = true;
                newly.push(i);
                continue;
            }
            if self.held[i] || (c < hold && !self.kept[i]) {
                continue;
            }
            if self.awaits_settled_force(i, c) {
                self.kept[i] = true;
            } else if self.floor_kept[i] && c < BREAKTHROUGH_PLAUSIBLE_FROM {
                // Settled at its floor while it reads under half done: the floor is where
                // the shell is not (its surface sample was wrong; see
                // docs/experiments/2026-12-24-finishing-the-cut.md). Lower on.
                self.floor_above_shell[i] = true;
                self.release(i);
            } else {
                self.held[i] = true;
                newly.push(i);
            }
        }
        newly
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trepan() -> MethodParams {
        MethodParams {
            method: Method::Trepan,
            ..MethodParams::paper()
        }
    }

    #[test]
    fn the_paper_keeps_no_state_and_needs_no_force() {
        let circle = Circle::new(30, 8e-3).unwrap();
        assert!(MethodState::new(MethodParams::paper(), &circle).is_none());
        assert!(!Method::Paper.needs_force());
        assert!(Method::Journal.needs_force() && Method::Trepan.needs_force());
    }

    #[test]
    fn without_a_thickness_the_image_passes_through() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let mut state = MethodState::new(trepan(), &circle).unwrap();
        let image: Vec<f64> = (0..30).map(|i| i as f64 / 30.0).collect();
        assert_eq!(state.fuse(&image, None, &image), image);
        assert_eq!(state.floor_z(0), None);
    }

    #[test]
    fn a_breakthrough_holds_a_point_once() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let mut state = MethodState::new(trepan(), &circle).unwrap();
        assert!(state.hold_point(1));
        assert!(!state.hold_point(1), "held already");
        assert!(state.is_held(1) && !state.is_held(0) && !state.is_held(2));
        let journal = MethodParams {
            method: Method::Journal,
            ..MethodParams::paper()
        };
        let mut state = MethodState::new(journal, &circle).unwrap();
        assert!(!state.hold_point(0), "only trepan holds points");
    }

    #[test]
    fn pressing_over_the_limit_names_the_burrs_point_and_two_ahead() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let mut state = MethodState::new(trepan(), &circle).unwrap();
        let limit = state.params().thrust_limit_n;
        assert_eq!(state.on_thrust(13f64.to_radians(), limit), None);
        assert_eq!(
            state.on_thrust(13f64.to_radians(), limit * 1.01),
            Some([1, 2, 3])
        );
        // The pass's highest reading gates the zone's lowering until the next pass.
        assert!(!state.may_lower(1, 0.0));
        state.on_thrust(14f64.to_radians(), 0.0);
        assert!(!state.may_lower(1, 0.0), "still the same pass");
        // Past the middle of the zone: its point is behind the burr; across 0°, wrapping.
        assert_eq!(state.on_thrust(355f64.to_radians(), 1.0), Some([0, 0, 1]));
        state.on_thrust(13f64.to_radians(), 0.01);
        assert!(state.may_lower(1, 0.0), "a new pass read less");
    }

    #[test]
    fn near_the_end_a_point_is_lowered_only_under_the_finishing_limit() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let params = MethodParams {
            finish_from_completion: 0.7,
            finish_thrust_limit_n: 0.04,
            ..trepan()
        };
        let mut state = MethodState::new(params, &circle).unwrap();
        // A pass over point 1 at 60 mN: under the thrust limit, over the finishing one.
        state.on_thrust(12f64.to_radians(), 0.06);
        assert!(state.may_lower(1, 0.69), "below the finishing completion");
        assert!(!state.may_lower(1, 0.7), "from it on, 60 mN is too much");
        // The next pass over it reads 35 mN: the lead is cut down, lower on.
        state.on_thrust(36f64.to_radians(), 0.0);
        state.on_thrust(12f64.to_radians(), 0.035);
        assert!(state.may_lower(1, 0.8));
        // Off by default: the paper's parameters keep one limit.
        let mut plain = MethodState::new(trepan(), &circle).unwrap();
        plain.on_thrust(12f64.to_radians(), 0.06);
        assert!(plain.may_lower(1, 0.99));
    }

    #[test]
    fn the_image_and_the_force_are_weighed_by_their_uncertainty() {
        let circle = Circle::new(3, 8e-3).unwrap();
        let mut state = MethodState::new(trepan(), &circle).unwrap();
        let image = [0.5, 0.5, 0.5];
        state.observe_force(
            0,
            ForceEstimate {
                completion: 0.9,
                std: 0.1,
            },
        );
        state.observe_force(
            1,
            ForceEstimate {
                completion: 0.9,
                std: 0.2,
            },
        );
        let fused = state.fuse(&image, Some(&[0.1, 0.1, 0.1]), &[0.0; 3]);
        // Equal σ: the mean; a force reading twice as uncertain: a fifth of the way to it;
        // no force reading: the image.
        assert!((fused[0] - 0.7).abs() < 1e-12, "{fused:?}");
        assert!((fused[1] - 0.58).abs() < 1e-12, "{fused:?}");
        assert_eq!(fused[2], 0.5);
        // An image without a stated uncertainty, or an exact one, stands alone.
        assert_eq!(state.fuse(&image, None, &[0.0; 3]), image.to_vec());
        assert_eq!(
            state.fuse(&image, Some(&[0.0; 3]), &[0.0; 3]),
            image.to_vec()
        );
    }

    #[test]
    fn points_are_held_once_at_the_hold_completion() {
        let circle = Circle::new(4, 8e-3).unwrap();
        let mut state = MethodState::new(trepan(), &circle).unwrap();
        assert_eq!(state.hold(&[0.95, 0.5, 0.9, 0.1]), vec![0, 2]);
        assert_eq!(state.hold(&[0.95, 0.91, 0.9, 0.1]), vec![1]);
        assert!(state.is_held(0) && state.is_held(1) && state.is_held(2) && !state.is_held(3));
    }

    #[test]
    fn a_held_point_is_lifted_by_the_deflection_its_last_pass_pressed() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let params = MethodParams {
            compliance_m_per_n: 1e-3, // 1 N/mm
            ..trepan()
        };
        let mut state = MethodState::new(params, &circle).unwrap();
        let zone = state.tracker().zone(circle.angle(3));
        state.on_thrust(circle.angle(3), 0.07);
        state.on_thrust(circle.angle(3), 0.05);
        // The pass's highest force, 70 mN, is 70 µm of deflection on top of the 20 µm.
        assert!(
            (state.lift_of(zone) - 90e-6).abs() < 1e-12,
            "{}",
            state.lift_of(zone)
        );
        // An untouched zone is lifted by lift_m alone.
        assert!((state.lift_of((zone + 15) % 30) - 20e-6).abs() < 1e-12);
    }

    /// The burr sweeping over point `i` from its zone's start to its end, reading `force`
    /// (newtons; contact above 10 mN) at each share of the spacing from the point.
    fn sweep(state: &mut MethodState, i: usize, force: impl Fn(f64) -> f64) {
        let circle = *state.tracker().circle();
        let spacing = std::f64::consts::TAU / circle.len() as f64;
        for k in 0..=100 {
            let share = k as f64 / 100.0 - 0.5;
            let f = force(share);
            state.on_near_force(circle.angle(i) + share * spacing, f, f > 0.01, 0.0);
        }
    }

    /// The trepan method's state with [`MethodParams::hold_on_settled_force`] on.
    fn settled_hold(circle: &Circle) -> MethodState {
        let params = MethodParams {
            hold_on_settled_force: true,
            ..trepan()
        };
        MethodState::new(params, circle).unwrap()
    }

    #[test]
    fn a_kept_point_is_held_once_the_force_over_it_settles() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let mut state = settled_hold(&circle);
        let mut levels = [0.5; 30];
        levels[3] = 0.92;
        // A steady force before the point was kept says nothing: the point is kept.
        sweep(&mut state, 3, |_| 0.03);
        sweep(&mut state, 3, |_| 0.03);
        assert!(state.hold(&levels).is_empty() && state.awaits_settled_force(3, 0.92));
        // Kept: the shell gives way (40, then 20 mN: it fell by half) ...
        sweep(&mut state, 3, |_| 0.04);
        sweep(&mut state, 3, |_| 0.02);
        assert!(state.hold(&levels).is_empty());
        // ... then a force that no longer falls (18 mN, a tenth less): held.
        sweep(&mut state, 3, |_| 0.018);
        assert_eq!(state.hold(&levels), vec![3]);
        assert!(!state.awaits_settled_force(3, 0.92), "held");

        // Another kept point: a pass without contact over it is enough, and the force outside
        // its window (the neighbours' shell) does not count.
        levels[7] = 0.95;
        assert!(state.hold(&levels).is_empty());
        sweep(&mut state, 7, |_| 0.05);
        sweep(
            &mut state,
            7,
            |share| if share.abs() > 0.3 { 0.08 } else { 0.0 },
        );
        assert_eq!(state.hold(&levels), vec![7]);
        // A point below the hold completion is never kept.
        assert!(!state.awaits_settled_force(4, 0.5));
        // Without the option the point is held at once.
        let mut at_once = MethodState::new(trepan(), &circle).unwrap();
        levels[7] = 0.5;
        assert!(!at_once.awaits_settled_force(3, 0.92));
        assert_eq!(at_once.hold(&levels), vec![3]);
    }

    #[test]
    fn a_point_at_its_floor_is_held_once_its_force_settles_whatever_its_reading() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let mut state = settled_hold(&circle);
        let mut levels = [0.5; 30];
        levels[10] = 0.84;
        assert!(
            !state.awaits_settled_force(10, 0.84),
            "not at its floor yet"
        );
        state.reached_floor(10);
        assert!(state.awaits_settled_force(10, 0.84));
        // Kept at the floor: the force falls by half, then steadies; the reading never
        // reaches the hold completion.
        sweep(&mut state, 10, |_| 0.04);
        sweep(&mut state, 10, |_| 0.02);
        assert!(state.hold(&levels).is_empty());
        sweep(&mut state, 10, |_| 0.019);
        assert_eq!(state.hold(&levels), vec![10]);
        assert!(state.is_held(10) && !state.awaits_settled_force(10, 0.84));
        // Point 12 is kept at a floor that then drops (a larger thickness estimate): released,
        // its passes while kept forgotten, and kept again at the new floor.
        levels[12] = 0.6;
        state.reached_floor(12);
        sweep(&mut state, 12, |_| 0.03);
        state.left_floor(12, -200e-6, -205e-6);
        assert!(
            state.awaits_settled_force(12, 0.6),
            "5 µm: within the release margin"
        );
        state.left_floor(12, -200e-6, -300e-6);
        assert!(!state.awaits_settled_force(12, 0.6), "released: lowered on");
        assert!(state.hold(&levels).is_empty());
        state.reached_floor(12);
        sweep(&mut state, 12, |_| 0.03);
        assert!(
            state.hold(&levels).is_empty(),
            "one kept pass at the new floor"
        );
        sweep(&mut state, 12, |_| 0.03);
        assert_eq!(state.hold(&levels), vec![12]);
        // Point 14 is released while the burr is over it: the pass under way began at the
        // old floor and does not count once it is kept again.
        levels[14] = 0.6;
        state.reached_floor(14);
        sweep(&mut state, 14, |_| 0.03);
        let a14 = circle.angle(14);
        let spacing = std::f64::consts::TAU / 30.0;
        state.on_near_force(a14 - 0.1 * spacing, 0.03, true, 0.0);
        state.left_floor(14, -200e-6, -300e-6);
        state.reached_floor(14);
        state.on_near_force(a14 + 0.1 * spacing, 0.03, true, 0.0);
        state.on_near_force(a14 + 0.5 * spacing, 0.0, false, 0.0);
        sweep(&mut state, 14, |_| 0.03);
        assert!(
            state.hold(&levels).is_empty(),
            "one kept pass at the new floor, and the one the release cut short"
        );
        sweep(&mut state, 14, |_| 0.03);
        assert_eq!(state.hold(&levels), vec![14]);
        // A held point is not kept again, and without the option the floor keeps nothing.
        state.reached_floor(10);
        assert!(!state.awaits_settled_force(10, 0.84));
        let mut off = MethodState::new(trepan(), &circle).unwrap();
        off.reached_floor(10);
        assert!(!off.awaits_settled_force(10, 0.84) && off.hold(&levels).is_empty());
    }

    #[test]
    fn one_over_read_frame_does_not_raise_a_point_through_the_median() {
        let circle = Circle::new(3, 8e-3).unwrap();
        let params = MethodParams {
            median_of_readings: 5,
            ..trepan()
        };
        let mut state = MethodState::new(params, &circle).unwrap();
        let levels = [0.0; 3];
        // Point 0 reads 0.6 but for one frame at 0.95; point 1 climbs steadily.
        let frames = [
            [0.6, 0.1, 0.0],
            [0.6, 0.2, 0.0],
            [0.95, 0.3, 0.0],
            [0.6, 0.4, 0.0],
            [0.6, 0.5, 0.0],
            [0.6, 0.6, 0.0],
        ];
        let mut out = Vec::new();
        for frame in frames {
            out.push(state.fuse(&frame, None, &levels));
        }
        // The spike never reaches the output ...
        assert!(out.iter().all(|o| (o[0] - 0.6).abs() < 1e-12), "{out:?}");
        // ... and a steady climb is followed with a lag of half the window.
        let climb: Vec<f64> = out.iter().map(|o| o[1]).collect();
        let expected = [0.1, 0.15, 0.2, 0.25, 0.3, 0.4];
        for (got, want) in climb.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12, "{climb:?}");
        }
        // A window of one passes every reading through.
        let mut single = MethodState::new(trepan(), &circle).unwrap();
        assert_eq!(
            single.fuse(&[0.95, 0.3, 0.0], None, &levels),
            vec![0.95, 0.3, 0.0]
        );
    }

    /// A pass over point `i` with the force `force_n` in contact all through its near
    /// window and the point commanded at `command_z_m`.
    fn pass_at(state: &mut MethodState, i: usize, force_n: f64, command_z_m: f64) {
        let circle = *state.tracker().circle();
        let spacing = std::f64::consts::TAU / circle.len() as f64;
        for k in 0..=100 {
            let share = k as f64 / 100.0 - 0.5;
            let inside = share.abs() <= NEAR_SHARE;
            let f = if inside { force_n } else { 0.0 };
            state.on_near_force(circle.angle(i) + share * spacing, f, inside, command_z_m);
        }
    }

    #[test]
    fn a_point_stalled_by_the_finishing_limit_is_held_on_the_membrane_s_steady_force() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let stalled = || {
            let params = MethodParams {
                hold_on_settled_force: true,
                finish_from_completion: 0.7,
                finish_thrust_limit_n: 0.04,
                ..trepan()
            };
            MethodState::new(params, &circle).unwrap()
        };
        let mut levels = vec![0.0; 30];
        levels[3] = 0.8;
        // Two passes at one command, 60 then 55 mN: the membrane, held.
        let mut state = stalled();
        pass_at(&mut state, 3, 0.060, -300e-6);
        pass_at(&mut state, 3, 0.055, -300e-6);
        assert_eq!(state.hold(&levels), vec![3]);
        // The force halved: shell gave way under the still command, not held.
        let mut state = stalled();
        pass_at(&mut state, 3, 0.060, -300e-6);
        pass_at(&mut state, 3, 0.030, -300e-6);
        assert!(state.hold(&levels).is_empty());
        // Steady, but lowered 10 µm between the passes: that is cutting, not held.
        let mut state = stalled();
        pass_at(&mut state, 3, 0.060, -300e-6);
        pass_at(&mut state, 3, 0.060, -310e-6);
        assert!(state.hold(&levels).is_empty());
        // Steady and still, but under the finishing completion: not stalled, not held.
        let mut state = stalled();
        pass_at(&mut state, 3, 0.060, -300e-6);
        pass_at(&mut state, 3, 0.060, -300e-6);
        levels[3] = 0.65;
        assert!(state.hold(&levels).is_empty());
    }

    #[test]
    fn a_point_settled_at_its_floor_under_half_done_loses_its_floor_and_is_lowered_on() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let settle_at_floor = |c: f64| {
            let mut state = settled_hold(&circle);
            let mut levels = vec![0.0; 30];
            levels[5] = c;
            state.reached_floor(5);
            // Two kept passes without contact: settled.
            sweep(&mut state, 5, |_| 0.0);
            sweep(&mut state, 5, |_| 0.0);
            let newly = state.hold(&levels);
            (state, newly)
        };
        // Reading 0.6: through at its floor as far as anything says, held.
        let (state, newly) = settle_at_floor(0.6);
        assert_eq!(newly, vec![5]);
        assert!(state.is_held(5));
        // Reading 0.3: a floor the burr never cut down to is above the shell; released.
        let (state, newly) = settle_at_floor(0.3);
        assert!(newly.is_empty() && !state.is_held(5));
        assert!(!state.awaits_settled_force(5, 0.3), "no longer kept");
        assert!(state.floor_above_shell[5] && state.floor_z(5).is_none());
    }
}
