//! How a trial ended, as the judge says it.

use serde::{Deserialize, Serialize};

/// Success or failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The patch lifts out and the membrane is intact.
    Success,
    /// Anything else.
    Failure,
}

/// Why a trial failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The burr broke the membrane (too deep, or rubbing one place too long).
    MembraneRuptured,
    /// Drilling stopped with shell left somewhere along the circle: the patch stays.
    PatchNotRemovable,
    /// The burr reached the soft layer over a region it must never enter (a skull's sagittal
    /// sinus under the dura).
    SinusEntered,
    /// The stop rule never held within the time limit.
    Timeout,
    /// The trial could not run (a fault in the loop, the physics or the estimator).
    Error,
}

impl Cause {
    /// The name used in results files.
    pub fn name(self) -> &'static str {
        match self {
            Cause::MembraneRuptured => "membrane_ruptured",
            Cause::PatchNotRemovable => "patch_not_removable",
            Cause::SinusEntered => "sinus_entered",
            Cause::Timeout => "timeout",
            Cause::Error => "error",
        }
    }
}

/// How the membrane broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RuptureKind {
    /// The burr reached deeper than its limit below the membrane's top.
    Penetration,
    /// The burr's rubbing wore one place through.
    Rubbing,
}

impl RuptureKind {
    /// The name used in results files.
    pub fn name(self) -> &'static str {
        match self {
            RuptureKind::Penetration => "penetration",
            RuptureKind::Rubbing => "rubbing",
        }
    }
}

/// Why the burr was on the membrane where it broke: the paper's two kinds of failure
/// (arXiv 2303.12265, §V-B), told apart by how deep the burr ever pressed that place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RuptureCause {
    /// Never pressed deeper than the contact gap (run-out and servo error): the burr rubbed a
    /// place the planner held at its finished depth while it drilled the others (the paper's
    /// tilted eggs).
    Held,
    /// Pressed beyond the contact gap: the planner kept lowering a place that was already
    /// through (the paper's points read as less than complete).
    OverDrilled,
}

impl RuptureCause {
    /// The cause of a rupture at a place the burr pressed at most `deepest_press_m` below the
    /// membrane's top, with contact counted within `gap_m` of it.
    pub fn of(deepest_press_m: f64, gap_m: f64) -> RuptureCause {
        if deepest_press_m > gap_m {
            RuptureCause::OverDrilled
        } else {
            RuptureCause::Held
        }
    }

    /// The name used in results files.
    pub fn name(self) -> &'static str {
        match self {
            RuptureCause::Held => "held",
            RuptureCause::OverDrilled => "over_drilled",
        }
    }
}

/// Where and when the membrane broke.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rupture {
    /// How.
    pub kind: RuptureKind,
    /// Sim time, seconds.
    pub time_s: f64,
    /// Where, drilling frame, metres.
    pub x_m: f64,
    /// Where, drilling frame, metres.
    pub y_m: f64,
    /// Angle of that place around the circle, degrees in [0, 360).
    pub angle_deg: f64,
    /// Penetration there, metres.
    pub penetration_m: f64,
    /// Seconds the burr was in contact there (within the contact gap).
    pub rub_s: f64,
    /// Membrane worn away there, metres (absent from results written before wear was
    /// modelled).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wear_m: Option<f64>,
    /// The deepest the burr ever pressed that place below the membrane's top, metres
    /// (negative: it only came within the gap). Absent from results written before it was
    /// recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deepest_press_m: Option<f64>,
    /// Why the burr was there (absent from results written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cause: Option<RuptureCause>,
}

impl Rupture {
    /// Its cause; for results written before causes were recorded, the one its kind implies
    /// (penetration needs pressing, wear alone was taken as holding).
    pub fn cause_or_implied(&self) -> RuptureCause {
        self.cause.unwrap_or(match self.kind {
            RuptureKind::Penetration => RuptureCause::OverDrilled,
            RuptureKind::Rubbing => RuptureCause::Held,
        })
    }
}

/// The egg a trial drew, in the units of the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EggReport {
    /// Length, mm.
    pub length_mm: f64,
    /// Breadth, mm.
    pub breadth_mm: f64,
    /// Asymmetry.
    pub asymmetry: f64,
    /// The operator's placement error: the clamp's axis from the circle's centre, mm.
    pub offset_x_mm: f64,
    /// Along y, mm.
    pub offset_y_mm: f64,
    /// Tilt about x, degrees.
    pub tilt_x_deg: f64,
    /// Tilt about y, degrees.
    pub tilt_y_deg: f64,
    /// Angle between the egg axis and the vertical, degrees.
    pub tilt_deg: f64,
    /// Mean shell thickness, mm.
    pub shell_thickness_mm: f64,
    /// Membrane thickness, mm.
    pub membrane_thickness_mm: f64,
    /// Height of the clamp's pivot above the egg's lower pole, mm. This and the two below
    /// are absent from results written before the clamp was modelled, which round-trip
    /// unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clamp_height_mm: Option<f64>,
    /// Horizontal distance from the circle's centre to the shell's highest point, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub apex_offset_mm: Option<f64>,
    /// Highest minus lowest point of the shell along the circle, mm: what the planner's
    /// common start height turns into waiting.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_spread_mm: Option<f64>,
}

/// Everything a simulated trial produced, as `trepan trial --json` prints it and a batch's
/// results line holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialReport {
    /// The trial seed.
    pub seed: u64,
    /// The estimator's name.
    pub estimator: String,
    /// Success or failure.
    pub outcome: Outcome,
    /// Why it failed (`null` on success).
    pub cause: Option<Cause>,
    /// The judge's words.
    pub detail: String,
    /// Sim time from the start to the end of drilling, seconds.
    pub drilling_time_s: f64,
    /// Wall-clock time of the trial, seconds (the only field that differs between reruns).
    pub wall_time_s: f64,
    /// Deepest reach of the burr below the membrane's top, µm.
    pub max_membrane_penetration_um: f64,
    /// Largest contact force, mN.
    pub max_force_mn: f64,
    /// Largest burr distance from the planner's target after the first lap, µm.
    pub max_tracking_error_um: f64,
    /// Largest distance between the simulated burr and an ideal arm's, µm.
    pub max_servo_error_um: f64,
    /// Thinnest-shell-across-the-groove, at the worst angle, µm.
    pub max_residual_shell_um: f64,
    /// Points at or above the stop completion at the end.
    pub completed_points: usize,
    /// Shell volume removed, mm³.
    pub removed_volume_mm3: f64,
    /// How the membrane broke, if it did.
    pub rupture: Option<Rupture>,
    /// The egg drawn (an egg trial).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub egg: Option<EggReport>,
    /// The skull drawn (a mouse-skull trial).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skull: Option<SkullReport>,
    /// How the tool was loaded and what the force sensor saw (`None` in results written
    /// before the force was modelled).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force: Option<crate::force::ForceSummary>,
    /// The true completion of the points the method held when it held them (trepan; `None`
    /// for other methods and in results written before it was kept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held: Option<HeldTruth>,
    /// The force windows of the burr's passes (a method that reads force), labelled with the
    /// true completion: the force model's training data. Not written to results.
    #[serde(skip)]
    pub pass_windows: Vec<crate::force_window::LabelledWindow>,
}

/// How far through the points were when the trepan method held them: a point held short of
/// through keeps its shell once lifted, one held late has been pressed on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeldTruth {
    /// Points held.
    pub points: usize,
    /// Their mean true completion at the hold.
    pub mean_true_completion: f64,
    /// The least of them.
    pub min_true_completion: f64,
}

impl HeldTruth {
    /// The summary of each point's true completion at its hold (`None`: not held); `None`
    /// when no point was held.
    pub fn of(held: &[Option<f64>]) -> Option<Self> {
        let truths: Vec<f64> = held.iter().flatten().copied().collect();
        if truths.is_empty() {
            return None;
        }
        Some(Self {
            points: truths.len(),
            mean_true_completion: truths.iter().sum::<f64>() / truths.len() as f64,
            min_true_completion: truths.iter().copied().fold(f64::INFINITY, f64::min),
        })
    }
}

impl TrialReport {
    /// Highest minus lowest point of the specimen's surface along the circle, mm (absent from
    /// egg results written before the clamp was modelled).
    pub fn height_spread_mm(&self) -> Option<f64> {
        match (&self.egg, &self.skull) {
            (Some(e), _) => e.height_spread_mm,
            (None, Some(s)) => Some(s.height_spread_mm),
            (None, None) => None,
        }
    }

    /// How far the specimen leans: the egg's axis from the vertical, or the skull's surface
    /// normal under the circle's centre, degrees.
    pub fn tilt_deg(&self) -> f64 {
        match (&self.egg, &self.skull) {
            (Some(e), _) => e.tilt_deg,
            (None, Some(s)) => s.surface_tilt_deg,
            (None, None) => f64::NAN,
        }
    }

    /// The hard layer's thickness: the egg's mean shell, or the skull's bone under the
    /// circle's centre, mm.
    pub fn hard_layer_thickness_mm(&self) -> f64 {
        match (&self.egg, &self.skull) {
            (Some(e), _) => e.shell_thickness_mm,
            (None, Some(s)) => s.bone_thickness_um * 1e-3,
            (None, None) => f64::NAN,
        }
    }
}

/// The mouse skull a trial drew, in the units of the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SkullReport {
    /// Bregma to lambda, mm.
    pub bregma_lambda_mm: f64,
    /// The midline's rise above the bregma–lambda line, mm.
    pub midline_rise_mm: f64,
    /// Scale of the dome's fall from the midline.
    pub dome_scale: f64,
    /// The animal's mean parietal thickness, µm.
    pub parietal_thickness_um: f64,
    /// The bone's thickness under the circle's centre, normal to the surface, µm.
    pub bone_thickness_um: f64,
    /// Suture width, µm.
    pub suture_width_um: f64,
    /// Dura thickness, µm.
    pub dura_thickness_um: f64,
    /// The sinus's half width about the midline, mm.
    pub sinus_half_width_mm: f64,
    /// Where the circle's centre lies from bregma, ML and AP (the planned window plus the
    /// placement error), mm.
    pub centre_ml_mm: f64,
    /// AP, mm.
    pub centre_ap_mm: f64,
    /// The head's roll and pitch in the frame, degrees.
    pub roll_deg: f64,
    /// Pitch, degrees.
    pub pitch_deg: f64,
    /// The surface normal's angle from the vertical under the circle's centre, degrees.
    pub surface_tilt_deg: f64,
    /// Highest minus lowest point of the surface along the circle, mm.
    pub height_spread_mm: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rupture(kind: RuptureKind, cause: Option<RuptureCause>) -> Rupture {
        Rupture {
            kind,
            time_s: 1.0,
            x_m: 8e-3,
            y_m: 0.0,
            angle_deg: 0.0,
            penetration_m: 0.0,
            rub_s: 0.5,
            wear_m: None,
            deepest_press_m: None,
            cause,
        }
    }

    #[test]
    fn a_rupture_is_over_drilling_only_where_the_burr_pressed_beyond_the_gap() {
        let gap = 10e-6;
        assert_eq!(RuptureCause::of(-3e-6, gap), RuptureCause::Held);
        assert_eq!(RuptureCause::of(10e-6, gap), RuptureCause::Held);
        assert_eq!(RuptureCause::of(10.5e-6, gap), RuptureCause::OverDrilled);
        assert_eq!(RuptureCause::of(f64::NEG_INFINITY, gap), RuptureCause::Held);
    }

    #[test]
    fn results_without_a_cause_take_the_one_their_kind_implies() {
        let implied = |kind| rupture(kind, None).cause_or_implied();
        assert_eq!(implied(RuptureKind::Rubbing), RuptureCause::Held);
        assert_eq!(implied(RuptureKind::Penetration), RuptureCause::OverDrilled);
        let recorded = rupture(RuptureKind::Rubbing, Some(RuptureCause::OverDrilled));
        assert_eq!(recorded.cause_or_implied(), RuptureCause::OverDrilled);
        let text = serde_json::to_string(&recorded).unwrap();
        assert!(text.contains(r#""cause":"over_drilled""#), "{text}");
        let old = r#"{"kind":"rubbing","time_s":1.0,"x_m":0.008,"y_m":0.0,"angle_deg":0.0,"penetration_m":0.0,"rub_s":0.5}"#;
        let back: Rupture = serde_json::from_str(old).unwrap();
        assert_eq!((back.cause, back.deepest_press_m), (None, None));
    }

    #[test]
    fn the_held_points_truth_is_summarised_over_the_held_ones_only() {
        assert_eq!(HeldTruth::of(&[None, None]), None);
        let held = HeldTruth::of(&[Some(0.9), None, Some(0.6), Some(0.96)]).unwrap();
        assert_eq!(held.points, 3);
        assert!((held.mean_true_completion - 0.82).abs() < 1e-12, "{held:?}");
        assert_eq!(held.min_true_completion, 0.6);
    }
}
