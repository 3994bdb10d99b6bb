//! `[specimen]` and `[skull]`: which specimen the simulator drills, and the distributions a
//! mouse skull is drawn from. The egg's distributions are `[egg]` ([`super::EggConfig`]).
//!
//! The skull's defaults are an adult C57BL/6 mouse measured on an open micro-CT atlas and read
//! in the literature; docs/specimens.md gives each figure with its source, and says which are
//! assumed.

use serde::{Deserialize, Serialize};

use super::Dist;

/// How far either side of the midline the dorsal skull is modelled, mm: its heights are
/// measured to 4.5 mm, and their fit is taken 0.5 mm further.
pub const SKULL_HALF_WIDTH_MM: f64 = 5.0;

/// `[specimen]`: what the simulated arm drills.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecimenConfig {
    /// `"egg"` (the paper's stand-in; `[egg]`) or `"mouse_skull"` (`[skull]`).
    #[serde(default)]
    pub kind: SpecimenKind,
}

impl SpecimenConfig {
    /// Whether this is the default (an egg), which a written scenario leaves out.
    pub fn is_egg(&self) -> bool {
        self.kind == SpecimenKind::Egg
    }
}

/// The specimens the simulator knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpecimenKind {
    /// A hen's egg in a clamp (`[egg]`).
    #[default]
    Egg,
    /// An adult mouse's dorsal skull in a stereotaxic frame (`[skull]`).
    MouseSkull,
}

impl SpecimenKind {
    /// The name in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            SpecimenKind::Egg => "egg",
            SpecimenKind::MouseSkull => "mouse_skull",
        }
    }
}

/// `[skull]`: the distributions an adult mouse's dorsal skull is drawn from, and where the
/// window is cut. Coordinates are the stereotaxic ones, from bregma: ML (mediolateral, + to
/// the animal's right) and AP (anteroposterior, + anterior); the skull is levelled flat
/// (bregma and lambda at one height) up to the drawn tilt.
///
/// A field left out takes its default ([`SkullConfig::default`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SkullConfig {
    /// Bregma to lambda along the midline.
    pub bregma_lambda_mm: Dist,
    /// How far the midline rises above the bregma–lambda line, at its peak midway between them.
    pub midline_rise_mm: Dist,
    /// Scale of the fall of the dome away from the midline: 1 is the atlas template (0.18,
    /// 0.52, 1.12 mm below the midline at 2, 3, 4 mm lateral).
    pub dome_scale: Dist,
    /// An animal's mean parietal thickness, normal to the surface.
    pub parietal_thickness_um: Dist,
    /// Standard deviation of the smooth random field on the regional thickness map, within one
    /// animal.
    pub thickness_variation_um: f64,
    /// Correlation length of that field along the surface.
    pub thickness_correlation_length_mm: f64,
    /// Extra thickness along the sagittal suture behind bregma (at the midline).
    pub sagittal_ridge_um: f64,
    /// Extra thickness along the frontal midline in front of bregma.
    pub frontal_ridge_um: f64,
    /// Half width (one standard deviation) of those midline ridges.
    pub ridge_half_width_mm: f64,
    /// Extra thickness of the interparietal bone, behind lambda.
    pub interparietal_extra_um: f64,
    /// The thinnest bone anywhere on the dorsal skull.
    pub min_thickness_um: f64,
    /// The thickest.
    pub max_thickness_um: f64,
    /// Width of the open sutures (sagittal, coronal, lambdoid).
    pub suture_width_um: Dist,
    /// Thickness of the dura under the bone.
    pub dura_thickness_um: Dist,
    /// Half width of the superior sagittal sinus about the midline: no burr may reach it.
    pub sinus_half_width_mm: Dist,
    /// The window's centre, lateral of the midline (ML).
    pub window_ml_mm: f64,
    /// The window's centre, anterior of bregma (AP; negative is behind it).
    pub window_ap_mm: f64,
    /// Where the circle actually lies from the planned centre, along ML (the operator's and the
    /// stereotaxic frame's placement error).
    pub offset_ml_mm: Dist,
    /// Along AP.
    pub offset_ap_mm: Dist,
    /// The head's roll in the frame (about the AP axis) left by levelling.
    pub roll_deg: Dist,
    /// Its pitch (about the ML axis).
    pub pitch_deg: Dist,
    /// Bone's Archard removal coefficient over the eggshell's (`[sim] removal_mm3_per_n_m`).
    pub bone_removal_vs_shell: f64,
    /// A suture's over bone's.
    pub suture_removal_vs_bone: f64,
    /// Young's modulus of the bone, for its flexure under the burr.
    pub bone_modulus_gpa: f64,
    /// Poisson's ratio of the bone.
    pub bone_poisson: f64,
    /// Young's modulus of the dura, pressed as an elastic foundation (as `[sim]
    /// membrane_modulus_mpa` is the egg membrane's).
    pub dura_modulus_mpa: f64,
    /// Archard wear of the dura: depth worn per MPa of pressure per metre slid.
    pub dura_wear_um_per_mpa_m: f64,
    /// The dura tears when pressed deeper than this share of its thickness ...
    pub dura_penetration_limit: f64,
    /// ... or wears through when this share of its thickness is worn away.
    pub dura_wear_limit: f64,
}

impl Default for SkullConfig {
    /// An adult C57BL/6 mouse (docs/specimens.md), the window centred 2.5 mm lateral, 2 mm
    /// behind bregma.
    fn default() -> Self {
        let normal = |mean: f64, std: f64, min: f64, max: f64| Dist::Normal {
            mean,
            std,
            min: Some(min),
            max: Some(max),
        };
        Self {
            bregma_lambda_mm: normal(4.1, 0.15, 3.7, 4.5),
            midline_rise_mm: normal(0.3, 0.03, 0.2, 0.4),
            dome_scale: normal(1.0, 0.05, 0.85, 1.15),
            parietal_thickness_um: normal(245.0, 20.0, 190.0, 300.0),
            thickness_variation_um: 19.0,
            thickness_correlation_length_mm: 1.0,
            sagittal_ridge_um: 125.0,
            frontal_ridge_um: 235.0,
            ridge_half_width_mm: 0.35,
            interparietal_extra_um: 265.0,
            min_thickness_um: 100.0,
            max_thickness_um: 650.0,
            suture_width_um: normal(60.0, 15.0, 30.0, 100.0),
            dura_thickness_um: normal(30.0, 5.0, 20.0, 45.0),
            sinus_half_width_mm: normal(0.2, 0.03, 0.15, 0.3),
            window_ml_mm: 2.5,
            window_ap_mm: -2.0,
            offset_ml_mm: normal(0.0, 0.1, -0.3, 0.3),
            offset_ap_mm: normal(0.0, 0.1, -0.3, 0.3),
            roll_deg: normal(0.0, 1.0, -3.0, 3.0),
            pitch_deg: normal(0.0, 1.0, -3.0, 3.0),
            bone_removal_vs_shell: 3.8,
            suture_removal_vs_bone: 3.0,
            bone_modulus_gpa: 7.1,
            bone_poisson: 0.3,
            // Calibrated on the journal version's mice (14 of 20 with the journal method);
            // the wear and the limits are assumed equal to the egg membrane's
            // (docs/specimens.md).
            dura_modulus_mpa: 1.0,
            dura_wear_um_per_mpa_m: 72.0,
            dura_penetration_limit: 0.35,
            dura_wear_limit: 0.5,
        }
    }
}
