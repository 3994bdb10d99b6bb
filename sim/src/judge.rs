//! The judge: from how the loop ended, the band's material and the membrane's damage, whether
//! the patch lifts out with the membrane intact, and if not, why.
//!
//! A success needs the planner's stop rule, an intact membrane, and, at every angle around
//! the circle, the thinnest shell left across the groove at most `[sim] residual_shell_um`
//! (the patch breaks free along the whole ring). A rupture decides the trial whatever else
//! happened; then the burr touching the soft layer over a no-go region (a skull's sinus)
//! decides it; a loop that stopped on an error or a halt, or ran out of time, fails with that.

use std::f64::consts::TAU;

use trepan_core::error::chain;
use trepan_core::outcome::{Cause, Outcome, Rupture, RuptureCause};
use trepan_core::session::SessionEnd;

use crate::band::Band;

/// Angles around the circle at which the residual shell is measured (every half degree).
const RESIDUAL_ANGLES: usize = 720;

/// What the judge says of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Success or failure.
    pub outcome: Outcome,
    /// Why it failed.
    pub cause: Option<Cause>,
    /// In words.
    pub detail: String,
    /// The thinnest shell left across the groove at the worst angle, metres.
    pub max_residual_shell_m: f64,
}

/// The judge of a scenario's trials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judge {
    /// The patch lifts out where at most this much shell is left across the groove, metres.
    pub residual_limit_m: f64,
}

impl Judge {
    /// The verdict on a trial that ended with `end` after `drilling_time_s`, with the band's
    /// material as it is and the membrane's rupture, if any.
    pub fn judge(
        &self,
        end: &SessionEnd,
        drilling_time_s: f64,
        band: &Band,
        rupture: Option<&Rupture>,
    ) -> Verdict {
        let (worst_deg, worst_m) = worst_residual(band);
        let no_go = band.no_go_touched();
        let (outcome, cause, detail) = match (end, rupture, no_go) {
            (_, Some(r), _) => (
                Outcome::Failure,
                Some(Cause::MembraneRuptured),
                format!(
                    "membrane ruptured by {} at {:.1}° (x {:.3} mm, y {:.3} mm) after {:.1} s: penetration {:.1} µm, wear {:.1} µm over {:.2} s of contact{}",
                    r.kind.name(),
                    r.angle_deg,
                    r.x_m * 1e3,
                    r.y_m * 1e3,
                    r.time_s,
                    r.penetration_m * 1e6,
                    r.wear_m.unwrap_or(0.0) * 1e6,
                    r.rub_s,
                    cause_words(r)
                ),
            ),
            (_, None, Some(c)) => (
                Outcome::Failure,
                Some(Cause::SinusEntered),
                format!(
                    "the burr reached the dura over the sinus at (x {:.3} mm, y {:.3} mm): {:.2} s of contact, pressed {:.1} µm, wore {:.1} µm",
                    c.x_m * 1e3,
                    c.y_m * 1e3,
                    c.rub_s,
                    c.deepest_press_m.max(0.0) * 1e6,
                    c.wear_m * 1e6
                ),
            ),
            (SessionEnd::Error(e), None, None) => (Outcome::Failure, Some(Cause::Error), chain(e)),
            (SessionEnd::Halted(why), None, None) => {
                (Outcome::Failure, Some(Cause::Error), why.clone())
            }
            (SessionEnd::Timeout, None, None) => (
                Outcome::Failure,
                Some(Cause::Timeout),
                format!("stop rule not met after {drilling_time_s:.0} s"),
            ),
            (SessionEnd::StopRule, None, None) if worst_m > self.residual_limit_m => (
                Outcome::Failure,
                Some(Cause::PatchNotRemovable),
                format!(
                    "{:.0} µm of shell left at {worst_deg:.1}° (limit {:.0} µm)",
                    worst_m * 1e6,
                    self.residual_limit_m * 1e6
                ),
            ),
            (SessionEnd::StopRule, None, None) => (
                Outcome::Success,
                None,
                format!(
                    "patch free after {drilling_time_s:.1} s; at most {:.0} µm of shell left along the circle",
                    worst_m * 1e6
                ),
            ),
        };
        Verdict {
            outcome,
            cause,
            detail,
            max_residual_shell_m: worst_m,
        }
    }
}

/// Why the burr was there, in words ("" for a rupture without a recorded cause).
fn cause_words(r: &Rupture) -> String {
    let deepest = r.deepest_press_m.unwrap_or(f64::NAN) * 1e6;
    match r.cause {
        Some(RuptureCause::Held) => {
            format!("; held there (pressed at most {deepest:.1} µm, within the contact gap)")
        }
        Some(RuptureCause::OverDrilled) => {
            format!("; over-drilled there (pressed {deepest:.1} µm, beyond the contact gap)")
        }
        None => String::new(),
    }
}

/// The worst angle around the circle, degrees, and the thinnest shell left across the band
/// there, metres: where the patch holds on most.
pub fn worst_residual(band: &Band) -> (f64, f64) {
    (0..RESIDUAL_ANGLES)
        .map(|k| band.residual_at_angle(TAU * k as f64 / RESIDUAL_ANGLES as f64))
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, r)| (k as f64 * 360.0 / RESIDUAL_ANGLES as f64, r))
        .unwrap_or((0.0, f64::INFINITY))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::band::{BandParams, MembraneLaw};
    use crate::egg::ColumnGeometry;
    use nalgebra::Vector3;
    use trepan_core::outcome::RuptureKind;
    use trepan_core::session::{EstimatorError, SessionError};

    const SHELL_M: f64 = 100e-6;
    const JUDGE: Judge = Judge {
        residual_limit_m: 30e-6,
    };

    /// A flat shell of 100 µm over 80 µm of membrane in a band 7.6–8.4 mm from the centre, with
    /// the ring cut through by a burr of 0.25 mm radius everywhere except `uncut_deg` degrees
    /// around +x.
    fn band_cut_except(uncut_deg: f64) -> Band {
        band_with_no_go_cut_except(uncut_deg, |_, _| false)
    }

    /// The flat shell and membrane of [`band_cut_except`], uncut, the membrane lying over a
    /// no-go region where `no_go(x, y)`.
    fn flat_band(no_go: fn(f64, f64) -> bool) -> Band {
        Band::new(
            BandParams {
                voxel_m: 20e-6,
                inner_radius_m: 7.6e-3,
                outer_radius_m: 8.4e-3,
                removal_m2_per_n: 1.0,
                suture_removal_m2_per_n: 1.0,
                contact_stiffness_n_per_m3: 1e9,
                membrane: MembraneLaw::of(&crate::settings::SimConfig::default()),
            },
            |x, y| {
                Some(ColumnGeometry {
                    outer_z: 0.0,
                    membrane_top_z: -SHELL_M,
                    membrane_bottom_z: -SHELL_M - 80e-6,
                    suture: false,
                    no_go: no_go(x, y),
                })
            },
        )
        .unwrap()
    }

    /// As [`band_cut_except`], the membrane lying over a no-go region where `no_go(x, y)`.
    fn band_with_no_go_cut_except(uncut_deg: f64, no_go: fn(f64, f64) -> bool) -> Band {
        let mut band = flat_band(no_go);
        let r = 0.25e-3;
        // The burr's bottom 10 µm into the membrane: the shell goes, the membrane stays.
        let centre_z = -SHELL_M - 10e-6 + r;
        // The burr (0.25 mm at 8 mm) reaches 1.8° to either side of its centre: keep its centre
        // 3° clear of the part left standing.
        let keep = (uncut_deg > 0.0).then(|| (0.5 * uncut_deg + 3.0).to_radians());
        for k in 0..2000 {
            let a = TAU * k as f64 / 2000.0;
            if keep.is_some_and(|keep| a.min(TAU - a) <= keep) {
                continue;
            }
            for radius in [7.85e-3, 8.0e-3, 8.15e-3] {
                band.apply_burr(
                    Vector3::new(radius * a.cos(), radius * a.sin(), centre_z),
                    r,
                    1e-3,
                    1.0,
                );
            }
        }
        band
    }

    fn rupture(kind: RuptureKind) -> Rupture {
        Rupture {
            kind,
            time_s: 120.0,
            x_m: 0.0,
            y_m: 8e-3,
            angle_deg: 90.0,
            penetration_m: 31e-6,
            rub_s: 0.0,
            wear_m: None,
            deepest_press_m: Some(31e-6),
            cause: Some(RuptureCause::OverDrilled),
        }
    }

    #[test]
    fn a_ring_cut_through_everywhere_lifts_out() {
        let band = band_cut_except(0.0);
        let v = JUDGE.judge(&SessionEnd::StopRule, 150.0, &band, None);
        assert_eq!((v.outcome, v.cause), (Outcome::Success, None), "{v:?}");
        assert!(v.max_residual_shell_m <= 20e-6, "{v:?}");
        assert!(v.detail.starts_with("patch free after 150.0 s"), "{v:?}");
    }

    #[test]
    fn shell_left_at_one_place_holds_the_patch() {
        let band = band_cut_except(20.0);
        let v = JUDGE.judge(&SessionEnd::StopRule, 150.0, &band, None);
        assert_eq!(v.cause, Some(Cause::PatchNotRemovable), "{v:?}");
        // The whole shell stands at the uncut place, at about 0°.
        assert!((v.max_residual_shell_m - SHELL_M).abs() < 1e-9, "{v:?}");
        let at: f64 = v
            .detail
            .split(" at ")
            .nth(1)
            .unwrap()
            .split('°')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(at.min(360.0 - at) <= 10.0, "{v:?}");
    }

    #[test]
    fn a_rupture_decides_whatever_the_band_says() {
        let band = band_cut_except(0.0);
        for end in [SessionEnd::StopRule, SessionEnd::Timeout] {
            let v = JUDGE.judge(&end, 130.0, &band, Some(&rupture(RuptureKind::Penetration)));
            assert_eq!(v.cause, Some(Cause::MembraneRuptured), "{v:?}");
            assert!(
                v.detail
                    .starts_with("membrane ruptured by penetration at 90.0°"),
                "{v:?}"
            );
        }
        let v = JUDGE.judge(
            &SessionEnd::StopRule,
            1.0,
            &band,
            Some(&rupture(RuptureKind::Rubbing)),
        );
        assert!(v.detail.contains("by rubbing"), "{v:?}");
        assert!(
            v.detail
                .ends_with("; over-drilled there (pressed 31.0 µm, beyond the contact gap)"),
            "{v:?}"
        );
        let held = Rupture {
            deepest_press_m: Some(-2.5e-6),
            cause: Some(RuptureCause::Held),
            ..rupture(RuptureKind::Rubbing)
        };
        let v = JUDGE.judge(&SessionEnd::StopRule, 1.0, &band, Some(&held));
        assert!(
            v.detail
                .ends_with("; held there (pressed at most -2.5 µm, within the contact gap)"),
            "{v:?}"
        );
    }

    #[test]
    fn touching_the_dura_over_the_sinus_fails_even_a_freed_patch() {
        // A sinus strip under the band at x < −7.9 mm (around 180°), where the ring is cut
        // through, the burr's bottom 10 µm into the soft layer.
        let band = band_with_no_go_cut_except(0.0, |x, _| x < -7.9e-3);
        let touched = band.no_go_touched().expect("the burr touched it");
        assert!(touched.x_m < -7.9e-3 && touched.rub_s > 0.0, "{touched:?}");
        for end in [SessionEnd::StopRule, SessionEnd::Timeout] {
            let v = JUDGE.judge(&end, 150.0, &band, None);
            assert_eq!(
                (v.outcome, v.cause),
                (Outcome::Failure, Some(Cause::SinusEntered))
            );
            assert!(
                v.detail
                    .starts_with("the burr reached the dura over the sinus at (x -"),
                "{v:?}"
            );
        }
        // A rupture still decides first.
        let v = JUDGE.judge(
            &SessionEnd::StopRule,
            1.0,
            &band,
            Some(&rupture(RuptureKind::Penetration)),
        );
        assert_eq!(v.cause, Some(Cause::MembraneRuptured));
        // A sinus the groove keeps clear of (beyond the band) changes nothing.
        let clear = band_with_no_go_cut_except(0.0, |x, _| x < -8.5e-3);
        assert_eq!(clear.no_go_touched(), None);
        let v = JUDGE.judge(&SessionEnd::StopRule, 150.0, &clear, None);
        assert_eq!(v.outcome, Outcome::Success, "{v:?}");
        // Bone removed over the sinus without reaching the dura is not entering it.
        let shallow = {
            let mut b = flat_band(|_, _| true);
            // The burr's bottom 50 µm into the 100 µm of bone.
            b.apply_burr(
                Vector3::new(-8e-3, 0.0, -50e-6 + 0.25e-3),
                0.25e-3,
                1e-3,
                1.0,
            );
            b
        };
        assert!(shallow.removed_voxels().0 > 0);
        assert_eq!(shallow.no_go_touched(), None);
    }

    #[test]
    fn errors_and_timeouts_are_failures_with_their_words() {
        let band = band_cut_except(0.0);
        let error = SessionEnd::Error(SessionError::Estimate(EstimatorError::Missing(
            "a camera image",
        )));
        let v = JUDGE.judge(&error, 3.0, &band, None);
        assert_eq!(v.cause, Some(Cause::Error));
        assert_eq!(
            v.detail,
            "estimation: the estimator needs a camera image, which this platform does not provide"
        );
        let v = JUDGE.judge(&SessionEnd::Timeout, 3600.0, &band, None);
        assert_eq!(v.cause, Some(Cause::Timeout));
        assert_eq!(v.detail, "stop rule not met after 3600 s");
    }
}
