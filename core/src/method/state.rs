//! The per-point state a method's rules keep ([`MethodState`]): each point's phase, its
//! latest passes and readings, and the surface record.

use std::collections::VecDeque;

use crate::circle::Circle;
use crate::force::ForceEstimate;
use crate::surface::SurfaceModel;
use crate::tracking::{SurfaceTracker, Thickness, median};

use super::BREAKTHROUGH_PLAUSIBLE_FROM;
use super::rules::{FinishingLimit, Hold, MethodRules};

/// Standard deviation of one surface sample's height: the contact threshold is reached a few
/// microns into the shell, and the path's height is read at the reading's tick.
const SAMPLE_NOISE_M: f64 = 10e-6;

/// A thickness estimate is used only from this many points ...
const TRUSTED_POINTS: usize = 10;
/// ... with a spread of at most this share of it: an estimate from the first few points is
/// far off, and the floor it sets can hold a point with shell left
/// (see docs/experiments/2026-12-17-surface-fit-and-thickness.md).
const TRUSTED_SPREAD: f64 = 0.1;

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

/// Where a point is in its drilling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Lowered by the descent law (within the feed limit and above its floor).
    Lowering,
    /// At the hold completion, kept still until the force over it settles.
    KeptAtHoldCompletion,
    /// At its depth floor, kept still until the force over it settles or the floor drops
    /// away from it.
    KeptAtFloor,
    /// Done: lifted off its floor, never lowered again.
    Held,
}

impl Phase {
    /// Whether the point is kept still, waiting for its force to settle.
    pub fn is_kept(self) -> bool {
        matches!(self, Phase::KeptAtHoldCompletion | Phase::KeptAtFloor)
    }
}

/// What bounds a point's depth from below.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Floor {
    /// Its sampled surface less the thickness estimate, once both are known.
    Sampled,
    /// None: the point settled at its floor while it read under half done, so the floor was
    /// above the shell (its surface sample was wrong), and it has none from then on.
    AboveShell,
}

/// The inverse-variance mean of a reading and the force model's (an exact reading, σ = 0,
/// wins outright).
fn weighed(c: f64, std: f64, force: ForceEstimate) -> f64 {
    if std <= 0.0 {
        return c;
    }
    let (w, w_force) = (std.powi(-2), force.std.powi(-2));
    ((w * c + w_force * force.completion) / (w + w_force)).clamp(0.0, 1.0)
}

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

/// What the rules keep of one point.
#[derive(Debug, Clone)]
struct PointState {
    phase: Phase,
    floor: Floor,
    /// The highest thrust read in its zone during the burr's latest pass there, N.
    zone_thrust_n: f64,
    /// The force model's latest reading of it.
    force: Option<ForceEstimate>,
    /// Its latest fused readings, oldest first (kept only with a median filter).
    recent: VecDeque<f64>,
    /// Its latest two whole passes through its near window, the latest first.
    near_passes: [Option<NearPass>; 2],
}

/// The per-point state of a method whose rules keep one ([`MethodRules::keeps_point_state`]).
#[derive(Debug, Clone)]
pub struct MethodState {
    rules: MethodRules,
    tracker: SurfaceTracker,
    thickness: Option<Thickness>,
    points: Vec<PointState>,
    /// The zone of the latest reading.
    reading_zone: Option<usize>,
    /// Reused by [`fuse`](Self::fuse) to take each point's median of its recent readings.
    median_scratch: Vec<f64>,
    /// The point whose near window the latest reading fell in, and the pass through it so far.
    near: Option<(usize, NearPass)>,
}

impl MethodState {
    /// For a method whose rules keep per-point state; `None` for one that keeps none (the
    /// paper's).
    pub fn new(rules: MethodRules, circle: &Circle) -> Option<Self> {
        if !rules.keeps_point_state() {
            return None;
        }
        let model = rules.surface.map_or(SurfaceModel::Plane, |s| s.model);
        let point = PointState {
            phase: Phase::Lowering,
            floor: Floor::Sampled,
            zone_thrust_n: 0.0,
            force: None,
            recent: VecDeque::new(),
            near_passes: [None; 2],
        };
        Some(Self {
            rules,
            tracker: SurfaceTracker::new(circle, model, SAMPLE_NOISE_M),
            thickness: None,
            points: vec![point; circle.len()],
            reading_zone: None,
            median_scratch: Vec::with_capacity(rules.reading.median_of.unwrap_or(1)),
            near: None,
        })
    }

    /// The rules.
    pub fn rules(&self) -> &MethodRules {
        &self.rules
    }

    /// The surface record.
    pub fn tracker(&self) -> &SurfaceTracker {
        &self.tracker
    }

    /// Mutable surface record (contact readings and passes).
    pub fn tracker_mut(&mut self) -> &mut SurfaceTracker {
        &mut self.tracker
    }

    /// Point `i`'s phase.
    pub fn phase(&self, i: usize) -> Phase {
        self.points[i].phase
    }

    /// The hold, when it keeps points until their force settles.
    fn settling_hold(&self) -> Option<Hold> {
        self.rules.hold.filter(|h| h.once_force_settles)
    }

    /// The finishing limit, if the feed limit has one.
    fn finishing(&self) -> Option<FinishingLimit> {
        self.rules.feed_limit.and_then(|f| f.finish)
    }

    /// Records the contact force with the burr at `angle_rad` on the path at `z_m` (the path
    /// moving toward larger angles): a pass's figure starts afresh when the burr enters a zone
    /// and keeps the highest reading while it stays. With the feed limit and the force over
    /// it: returns the burr's own point and the next two ahead, which the path must not go
    /// below `z_m` at: the path sinks toward points lowered since their last pass, and pressing
    /// on would only raise the force. Held level, not along the fitted surface: level never
    /// lowers a point, while the fit's slope can be wrong where the first lap's samples were
    /// taken late and lead the path into the shell (see docs/experiments/2026-12-18-force-limit.md).
    /// Two ahead: the spline toward the second would still sink the path before the next
    /// readings arrive, and each clamp would start from the sunken height.
    pub fn on_thrust(&mut self, angle_rad: f64, force_n: f64) -> Option<[usize; 3]> {
        let zone = self.tracker.zone(angle_rad);
        let thrust = &mut self.points[zone].zone_thrust_n;
        if self.reading_zone == Some(zone) {
            *thrust = thrust.max(force_n);
        } else {
            *thrust = force_n;
            self.reading_zone = Some(zone);
        }
        let limit = self.rules.feed_limit?;
        if force_n <= limit.thrust_limit_n {
            return None;
        }
        let circle = self.tracker.circle();
        let ahead = circle.ahead(angle_rad);
        Some([zone, ahead, (ahead + 1) % circle.len()])
    }

    /// Records the contact force with the burr at `angle_rad`, and whether it is contact
    /// ([`crate::contact`]), with the nearest point commanded at `command_z_m`, for the hold
    /// [`once_force_settles`](Hold::once_force_settles): a pass through a point's near window
    /// ends when a reading falls outside it.
    pub fn on_near_force(
        &mut self,
        angle_rad: f64,
        force_n: f64,
        in_contact: bool,
        command_z_m: f64,
    ) {
        use std::f64::consts::{PI, TAU};
        if self.settling_hold().is_none() {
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
                    let passes = &mut self.points[j].near_passes;
                    *passes = [Some(pass), passes[0]];
                }
                self.near = inside.then_some((
                    i,
                    NearPass {
                        contact: in_contact,
                        peak_n: force_n,
                        kept: self.points[i].phase.is_kept(),
                        command_z_m,
                    },
                ));
            }
        }
    }

    /// Whether point `i`'s force has settled while it was kept.
    fn force_settled(&self, i: usize) -> bool {
        match self.points[i].near_passes {
            [Some(last), _] if last.kept && !last.contact => true,
            [Some(last), Some(before)] if last.kept && before.kept => last.steady_after(&before),
            _ => false,
        }
    }

    /// Whether point `i`, at `completion`, shows the membrane's signature while the finishing
    /// limit stalls it: its last two passes both in contact above that limit, at one command
    /// (so nothing lowered it between them), the later peak fallen by less than
    /// [`SETTLED_FALL`]. Under a still command shell gives way pass by pass, and the lead with
    /// it; the membrane does not, and a point stalled on it wears it through (see
    /// docs/experiments/2026-12-24-finishing-the-cut.md). Needs both the finishing limit and
    /// the settling hold, which records the passes.
    fn through_while_stalled(&self, i: usize, completion: f64) -> bool {
        let (Some(finish), Some(_)) = (self.finishing(), self.settling_hold()) else {
            return false;
        };
        if completion < finish.from_completion {
            return false;
        }
        let limit = finish.thrust_limit_n;
        match self.points[i].near_passes {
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
    /// until its force settles: it is then not lowered.
    pub fn awaits_settled_force(&self, i: usize, completion: f64) -> bool {
        let Some(hold) = self.settling_hold() else {
            return false;
        };
        let phase = self.points[i].phase;
        phase != Phase::Held
            && (completion >= hold.completion || phase.is_kept())
            && !self.force_settled(i)
    }

    /// Point `i`'s command has reached its depth floor ([`floor_z`](Self::floor_z)): with the
    /// settling hold it is kept there until its force settles, and then held by
    /// [`hold`](Self::hold) whatever its reading.
    pub fn reached_floor(&mut self, i: usize) {
        if self.settling_hold().is_some() && self.points[i].phase != Phase::Held {
            self.points[i].phase = Phase::KeptAtFloor;
        }
    }

    /// Point `i`'s depth floor is now at `floor_m`, with its command at `z_m`: a point kept at
    /// its floor is released, to be lowered on, once the floor has dropped more than the
    /// floor's release margin below the command; its passes while kept no longer count.
    pub fn left_floor(&mut self, i: usize, z_m: f64, floor_m: f64) {
        let Some(floor) = self.rules.depth_floor else {
            return;
        };
        if self.points[i].phase == Phase::KeptAtFloor && z_m - floor_m > floor.release_m {
            self.release(i);
        }
    }

    /// Point `i`, kept at its floor, is lowered on; its passes while kept no longer count.
    fn release(&mut self, i: usize) {
        self.points[i].phase = Phase::Lowering;
        self.points[i].near_passes = [None; 2];
        // A pass under way began at the old floor: it must not count as a kept one.
        if let Some((j, pass)) = self.near.as_mut()
            && *j == i
        {
            pass.kept = false;
        }
    }

    /// Whether point `i`, at `completion`, may be lowered: always without a feed limit; with
    /// one, when its latest pass read at most the thrust limit (from the finishing limit's
    /// completion on, at most the finishing limit).
    pub fn may_lower(&self, i: usize, completion: f64) -> bool {
        let Some(feed) = self.rules.feed_limit else {
            return true;
        };
        let limit = match feed.finish {
            Some(finish) if completion >= finish.from_completion => finish.thrust_limit_n,
            _ => feed.thrust_limit_n,
        };
        self.points[i].zone_thrust_n <= limit
    }

    /// How far to lift point `i` as it is held: the hold's lift plus the deflection its latest
    /// pass's contact force implies (0 without a hold).
    pub fn lift_of(&self, i: usize) -> f64 {
        let Some(hold) = self.rules.hold else {
            return 0.0;
        };
        match hold.compliance_m_per_n {
            Some(compliance) => hold.lift_m + compliance * self.points[i].zone_thrust_n,
            None => hold.lift_m,
        }
    }

    /// The latest thickness estimate (kept with a depth floor).
    pub fn thickness(&self) -> Option<Thickness> {
        self.thickness
    }

    /// Whether point `i` is held.
    pub fn is_held(&self, i: usize) -> bool {
        self.points[i].phase == Phase::Held
    }

    /// With the surface approach: how high a never-touched point `i` need start, the fitted
    /// surface plus the clearance and three standard errors; `None` for a touched point,
    /// without a fit or without the rule.
    pub fn approach_z(&self, i: usize) -> Option<f64> {
        let surface = self.rules.surface?;
        if self.tracker.touched(i) {
            return None;
        }
        let (h, std) = self.tracker.plane_height_at(i)?;
        Some(h + surface.clearance_m + 3.0 * std)
    }

    /// With the depth floor: the deepest point `i` may be commanded, its surface where it was
    /// sampled in its own zone less the thickness estimate (none for a zone without a sample).
    pub fn floor_z(&self, i: usize) -> Option<f64> {
        self.rules.depth_floor?;
        if self.points[i].floor == Floor::AboveShell {
            return None;
        }
        let t = self.thickness?;
        Some(self.tracker.sampled_height(i)? - t.median_m)
    }

    /// Keeps the force model's reading of point `i`, where the readings are weighed against
    /// it.
    pub fn observe_force(&mut self, i: usize, read: ForceEstimate) {
        if self.rules.reading.weigh_force_model {
            self.points[i].force = Some(read);
        }
    }

    /// The reading filter: the image's estimate weighed against the force model's reading
    /// where both state their uncertainty (inverse-variance weights: the mean of two
    /// Gaussians' product), then, with a median filter, per point the median of its last
    /// readings. `levels` are the kept completions (for the thickness estimate that caps each
    /// point's depth, [`floor_z`](Self::floor_z)).
    ///
    /// The geometry's completion, (s − z_pass)/t̂, is not fused: once the surface samples
    /// were right it over-read (the path runs ahead of the cut by the arm's lag, and t̂ rests
    /// on the network's own mid-range readings), and taken as the larger of it and the
    /// image's it held points with shell left (see docs/experiments/2026-12-21-contact-fix.md).
    pub fn fuse(&mut self, image: &[f64], image_std: Option<&[f64]>, levels: &[f64]) -> Vec<f64> {
        if self.rules.depth_floor.is_some()
            && let Some(t) = self.tracker.thickness(levels)
            && t.points >= TRUSTED_POINTS
            && t.spread_m <= TRUSTED_SPREAD * t.median_m
        {
            self.thickness = Some(t);
        }
        let window = self.rules.reading.median_of.unwrap_or(1).max(1);
        let mut out = Vec::with_capacity(image.len());
        for (i, &c_image) in image.iter().enumerate() {
            let point = &mut self.points[i];
            let fused = match (image_std.map(|s| s[i]), point.force) {
                (Some(s_image), Some(force)) => weighed(c_image, s_image, force),
                _ => c_image,
            };
            if window == 1 {
                // Each reading as it comes: nothing to keep.
                out.push(fused);
                continue;
            }
            let recent = &mut point.recent;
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

    /// With a hold: holds point `i` (a breakthrough there); whether it was not held yet.
    pub fn hold_point(&mut self, i: usize) -> bool {
        if self.rules.hold.is_none() || self.points[i].phase == Phase::Held {
            return false;
        }
        self.points[i].phase = Phase::Held;
        true
    }

    /// With a hold: marks the points at or above the hold completion as held (for good), with
    /// the settling hold once their force has settled (and then also the points kept at their
    /// depth floors); returns the points newly held.
    pub fn hold(&mut self, levels: &[f64]) -> Vec<usize> {
        let Some(hold) = self.rules.hold else {
            return Vec::new();
        };
        let mut newly = Vec::new();
        for (i, &c) in levels.iter().enumerate() {
            let phase = self.points[i].phase;
            if phase != Phase::Held && self.through_while_stalled(i, c) {
                self.points[i].phase = Phase::Held;
                newly.push(i);
                continue;
            }
            if phase == Phase::Held || (c < hold.completion && !phase.is_kept()) {
                continue;
            }
            if self.awaits_settled_force(i, c) {
                if phase == Phase::Lowering {
                    self.points[i].phase = Phase::KeptAtHoldCompletion;
                }
            } else if phase == Phase::KeptAtFloor && c < BREAKTHROUGH_PLAUSIBLE_FROM {
                // Settled at its floor while it reads under half done: the floor is where
                // the shell is not (its surface sample was wrong; see
                // docs/experiments/2026-12-24-finishing-the-cut.md). Lower on.
                self.points[i].floor = Floor::AboveShell;
                self.release(i);
            } else {
                self.points[i].phase = Phase::Held;
                newly.push(i);
            }
        }
        newly
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::rules::{FeedLimit, FinishingLimit};

    fn trepan() -> MethodRules {
        MethodRules::trepan()
    }

    /// trepan's rules with its hold changed by `change`.
    fn trepan_holding(change: impl FnOnce(&mut Hold)) -> MethodRules {
        let mut rules = trepan();
        change(rules.hold.as_mut().expect("trepan holds"));
        rules
    }

    /// trepan's rules with a finishing limit of `limit_n` from `from`.
    fn finishing(mut rules: MethodRules, from: f64, limit_n: f64) -> MethodRules {
        let feed = rules.feed_limit.as_mut().expect("trepan limits its feed");
        *feed = FeedLimit {
            finish: Some(FinishingLimit {
                from_completion: from,
                thrust_limit_n: limit_n,
            }),
            ..*feed
        };
        rules
    }

    #[test]
    fn the_paper_keeps_no_state() {
        let circle = Circle::new(30, 8e-3).unwrap();
        assert!(MethodState::new(MethodRules::paper(), &circle).is_none());
        assert!(MethodState::new(MethodRules::journal(), &circle).is_some());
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
        let mut state = MethodState::new(MethodRules::journal(), &circle).unwrap();
        assert!(
            !state.hold_point(0),
            "a method without a hold holds no point"
        );
    }

    #[test]
    fn pressing_over_the_limit_names_the_burrs_point_and_two_ahead() {
        let circle = Circle::new(30, 8e-3).unwrap();
        let mut state = MethodState::new(trepan(), &circle).unwrap();
        let limit = state.rules().feed_limit.unwrap().thrust_limit_n;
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
        let params = finishing(trepan(), 0.7, 0.04);
        let mut state = MethodState::new(params, &circle).unwrap();
        // A pass over point 1 at 60 mN: under the thrust limit, over the finishing one.
        state.on_thrust(12f64.to_radians(), 0.06);
        assert!(state.may_lower(1, 0.69), "below the finishing completion");
        assert!(!state.may_lower(1, 0.7), "from it on, 60 mN is too much");
        // The next pass over it reads 35 mN: the lead is cut down, lower on.
        state.on_thrust(36f64.to_radians(), 0.0);
        state.on_thrust(12f64.to_radians(), 0.035);
        assert!(state.may_lower(1, 0.8));
        // Off in the preset: one limit.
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
        let params = trepan_holding(|h| h.compliance_m_per_n = Some(1e-3)); // 1 N/mm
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

    /// The trepan method's state with the hold [`once_force_settles`](Hold::once_force_settles).
    fn settled_hold(circle: &Circle) -> MethodState {
        let params = trepan_holding(|h| h.once_force_settles = true);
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
        let mut params = trepan();
        params.reading.median_of = Some(5);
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
            let params = finishing(trepan_holding(|h| h.once_force_settles = true), 0.7, 0.04);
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
        assert!(state.points[5].floor == Floor::AboveShell && state.floor_z(5).is_none());
    }
}
