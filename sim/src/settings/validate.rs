//! The checks of the simulator's sections, each beside its type's fields; a problem names its
//! dotted field (`sim.voxel_um`) for the scenario's errors to locate.

use trepan_core::scenario::{Dist, Range, Validator};

use super::specimen::SKULL_HALF_WIDTH_MM;
use super::{EggConfig, SimConfig, SkullConfig, SpecimenConfig, SpecimenKind};

/// `[specimen]` and `[skull]`, with the relations of the window to the skull: the groove
/// (`radius_mm` plus the burr) keeps off the sinus, the band stays on the modelled skull.
pub fn validate_specimen(
    v: &mut Validator,
    specimen: &SpecimenConfig,
    skull: Option<&SkullConfig>,
    radius_mm: f64,
    sim: &SimConfig,
) {
    if skull.is_some() && specimen.kind != SpecimenKind::MouseSkull {
        v.fail(
            "skull",
            format!(
                "describes a mouse skull, but specimen.kind is \"{}\" (set it to \"mouse_skull\", or leave [skull] out)",
                specimen.kind.name()
            ),
        );
        return;
    }
    if specimen.kind != SpecimenKind::MouseSkull {
        return;
    }
    let s = skull.copied().unwrap_or_default();
    let f = |name: &str| format!("skull.{name}");
    let positive = |name: &str, d: &Dist, v: &mut Validator| v.dist(&f(name), d, Range::positive());
    let bregma_lambda = positive("bregma_lambda_mm", &s.bregma_lambda_mm, v);
    v.dist(
        &f("midline_rise_mm"),
        &s.midline_rise_mm,
        Range::closed(0.0, 2.0),
    );
    v.dist(&f("dome_scale"), &s.dome_scale, Range::closed(0.5, 2.0));
    let parietal = positive("parietal_thickness_um", &s.parietal_thickness_um, v);
    v.at_least(&f("thickness_variation_um"), s.thickness_variation_um, 0.0);
    v.positive(
        &f("thickness_correlation_length_mm"),
        s.thickness_correlation_length_mm,
    );
    v.at_least(&f("sagittal_ridge_um"), s.sagittal_ridge_um, 0.0);
    v.at_least(&f("frontal_ridge_um"), s.frontal_ridge_um, 0.0);
    v.positive(&f("ridge_half_width_mm"), s.ridge_half_width_mm);
    v.at_least(&f("interparietal_extra_um"), s.interparietal_extra_um, 0.0);
    v.positive(&f("min_thickness_um"), s.min_thickness_um);
    if v.finite(&f("max_thickness_um"), s.max_thickness_um)
        && s.max_thickness_um <= s.min_thickness_um
    {
        v.fail(
            &f("max_thickness_um"),
            format!(
                "must be > min_thickness_um ({}), got {}",
                s.min_thickness_um, s.max_thickness_um
            ),
        );
    }
    if let Some((lo, hi)) = parietal
        && s.max_thickness_um > s.min_thickness_um
        && (lo < s.min_thickness_um || hi > s.max_thickness_um)
    {
        v.fail(
            &f("parietal_thickness_um"),
            format!(
                "can reach [{lo}, {hi}] µm, outside [min_thickness_um, max_thickness_um] = [{}, {}]",
                s.min_thickness_um, s.max_thickness_um
            ),
        );
    }
    positive("suture_width_um", &s.suture_width_um, v);
    positive("dura_thickness_um", &s.dura_thickness_um, v);
    let sinus = positive("sinus_half_width_mm", &s.sinus_half_width_mm, v);
    v.finite(&f("window_ap_mm"), s.window_ap_mm);
    v.finite(&f("window_ml_mm"), s.window_ml_mm);
    let off_ml = v.dist(
        &f("offset_ml_mm"),
        &s.offset_ml_mm,
        Range::closed(-2.0, 2.0),
    );
    v.dist(
        &f("offset_ap_mm"),
        &s.offset_ap_mm,
        Range::closed(-2.0, 2.0),
    );
    v.dist(&f("roll_deg"), &s.roll_deg, Range::closed(-15.0, 15.0));
    v.dist(&f("pitch_deg"), &s.pitch_deg, Range::closed(-15.0, 15.0));
    v.positive(&f("bone_removal_vs_shell"), s.bone_removal_vs_shell);
    v.positive(&f("suture_removal_vs_bone"), s.suture_removal_vs_bone);
    v.positive(&f("bone_modulus_gpa"), s.bone_modulus_gpa);
    if v.finite(&f("bone_poisson"), s.bone_poisson) && !(0.0..0.5).contains(&s.bone_poisson) {
        v.fail(
            &f("bone_poisson"),
            format!("must lie in [0, 0.5), got {}", s.bone_poisson),
        );
    }
    v.positive(&f("dura_modulus_mpa"), s.dura_modulus_mpa);
    v.at_least(&f("dura_wear_um_per_mpa_m"), s.dura_wear_um_per_mpa_m, 0.0);
    v.positive(&f("dura_penetration_limit"), s.dura_penetration_limit);
    v.positive(&f("dura_wear_limit"), s.dura_wear_limit);
    // The groove's inner edge must keep off the sinus for every drawn animal and placement.
    let groove = radius_mm + sim.burr_radius_mm;
    if let (Some((_, sinus_hi)), Some((off_lo, off_hi))) = (sinus, off_ml)
        && s.window_ml_mm.is_finite()
        && groove.is_finite()
    {
        let nearest = (s.window_ml_mm + off_lo)
            .abs()
            .min((s.window_ml_mm + off_hi).abs());
        let straddles = (s.window_ml_mm + off_lo) * (s.window_ml_mm + off_hi) <= 0.0;
        if straddles || nearest - groove <= sinus_hi {
            v.fail(
                &f("window_ml_mm"),
                format!(
                    "a window of radius {} mm (the groove to {groove} mm) centred {} mm lateral (placement {off_lo}..{off_hi} mm) reaches the sagittal sinus ({sinus_hi} mm either side of the midline)",
                    radius_mm, s.window_ml_mm
                ),
            );
        }
    }
    let reach = radius_mm + sim.band_half_width_mm;
    // The dome is measured to 4.5 mm either side of the midline (its fit is taken 0.5 mm
    // further) and about bregma–lambda.
    if let Some((_, bl_hi)) = bregma_lambda
        && s.window_ml_mm.is_finite()
        && s.window_ap_mm.is_finite()
        && (s.window_ml_mm.abs() + reach > SKULL_HALF_WIDTH_MM
            || s.window_ap_mm + reach > 3.0
            || s.window_ap_mm - reach < -(bl_hi + 2.0))
    {
        v.fail(
            &f("window_ml_mm"),
            format!(
                "the band (to {reach} mm about ML {} mm, AP {} mm) leaves the modelled dorsal skull (ML within ±{SKULL_HALF_WIDTH_MM} mm, AP from 3 mm in front of bregma to 2 mm behind lambda)",
                s.window_ml_mm, s.window_ap_mm
            ),
        );
    }
}

impl EggConfig {
    /// Every check of `[egg]`, and that a circle of `radius_mm` (`planner.radius_mm`) fits on
    /// the narrowest egg.
    pub fn validate(&self, v: &mut Validator, radius_mm: f64) {
        let e = self;
        let length = v.dist("egg.length_mm", &e.length_mm, Range::positive());
        let breadth = v.dist("egg.breadth_mm", &e.breadth_mm, Range::positive());
        v.dist("egg.asymmetry", &e.asymmetry, Range::half_open(0.0, 0.5));
        v.dist("egg.offset_x_mm", &e.offset_x_mm, Range::finite());
        v.dist("egg.offset_y_mm", &e.offset_y_mm, Range::finite());
        v.dist("egg.tilt_x_deg", &e.tilt_x_deg, Range::closed(-45.0, 45.0));
        v.dist("egg.tilt_y_deg", &e.tilt_y_deg, Range::closed(-45.0, 45.0));
        v.at_least("egg.clamp_height_mm", e.clamp_height_mm, 0.0);
        if let Some((l_min, _)) = length
            && e.clamp_height_mm.is_finite()
            && e.clamp_height_mm >= 0.5 * l_min
        {
            v.fail(
                "egg.clamp_height_mm",
                format!(
                    "{} mm must hold the egg below its middle (the shortest egg is {l_min} mm)",
                    e.clamp_height_mm
                ),
            );
        }
        let shell = v.dist(
            "egg.shell_thickness_mm",
            &e.shell_thickness_mm,
            Range::positive(),
        );
        v.at_least(
            "egg.shell_thickness_variation_mm",
            e.shell_thickness_variation_mm,
            0.0,
        );
        v.positive(
            "egg.shell_correlation_length_mm",
            e.shell_correlation_length_mm,
        );
        v.dist(
            "egg.membrane_thickness_mm",
            &e.membrane_thickness_mm,
            Range::positive(),
        );
        if let (Some((l_min, _)), Some((_, b_max))) = (length, breadth)
            && b_max > l_min
        {
            v.fail(
                "egg.breadth_mm",
                format!("can reach {b_max} mm, more than the smallest length {l_min} mm"),
            );
        }
        if let Some((b_min, _)) = breadth
            && radius_mm.is_finite()
            && radius_mm >= 0.5 * b_min
        {
            v.fail(
                "planner.radius_mm",
                format!(
                    "{} mm does not fit on an egg as narrow as egg.breadth_mm allows ({b_min} mm)",
                    radius_mm
                ),
            );
        }
        if let Some((s_min, _)) = shell
            && e.shell_thickness_variation_mm.is_finite()
            && e.shell_thickness_variation_mm >= s_min
        {
            v.fail(
                "egg.shell_thickness_variation_mm",
                format!(
                    "{} mm must be smaller than the thinnest mean shell ({s_min} mm)",
                    e.shell_thickness_variation_mm
                ),
            );
        }
    }
}

impl SimConfig {
    /// Every check of `[sim]` and `[sim.force_sensor]`, and that a substep divides the control
    /// period (`control_hz`, `planner.control_hz`).
    pub fn validate(&self, v: &mut Validator, control_hz: f64) {
        let sim = self;
        for (field, value) in [
            ("sim.substep_hz", sim.substep_hz),
            ("sim.voxel_um", sim.voxel_um),
            ("sim.band_half_width_mm", sim.band_half_width_mm),
            ("sim.burr_radius_mm", sim.burr_radius_mm),
            ("sim.spindle_rpm", sim.spindle_rpm),
            ("sim.removal_mm3_per_n_m", sim.removal_mm3_per_n_m),
            (
                "sim.contact_stiffness_n_per_mm3",
                sim.contact_stiffness_n_per_mm3,
            ),
            ("sim.arm_stiffness_n_per_mm", sim.arm_stiffness_n_per_mm),
            ("sim.shell_modulus_gpa", sim.shell_modulus_gpa),
            ("sim.membrane_modulus_mpa", sim.membrane_modulus_mpa),
            (
                "sim.membrane_penetration_limit",
                sim.membrane_penetration_limit,
            ),
            ("sim.membrane_wear_limit", sim.membrane_wear_limit),
            ("sim.residual_shell_um", sim.residual_shell_um),
            ("sim.max_time_min", sim.max_time_min),
            ("sim.servo_stiffness_per_s2", sim.servo_stiffness_per_s2),
            ("sim.servo_damping_per_s", sim.servo_damping_per_s),
            ("sim.servo_integral_per_s", sim.servo_integral_per_s),
        ] {
            v.positive(field, value);
        }
        for (field, value) in [
            ("sim.cutting_force_ratio", sim.cutting_force_ratio),
            (
                "sim.membrane_wear_um_per_mpa_m",
                sim.membrane_wear_um_per_mpa_m,
            ),
            ("sim.contact_gap_um", sim.contact_gap_um),
        ] {
            v.at_least(field, value, 0.0);
        }
        if v.finite("sim.shell_poisson", sim.shell_poisson)
            && !(0.0..0.5).contains(&sim.shell_poisson)
        {
            v.fail(
                "sim.shell_poisson",
                format!("must lie in [0, 0.5), got {}", sim.shell_poisson),
            );
        }
        let fs = &sim.force_sensor;
        let f = |name: &str| format!("sim.force_sensor.{name}");
        for (name, value) in [
            ("sample_hz", fs.sample_hz),
            ("filter_hz", fs.filter_hz),
            ("tool_length_mm", fs.tool_length_mm),
        ] {
            v.positive(&f(name), value);
        }
        for (name, value) in [
            ("force_noise_mn", fs.force_noise_mn),
            ("torque_noise_n_mm", fs.torque_noise_n_mm),
            ("vibration_mn", fs.vibration_mn),
            ("force_bias_mn", fs.force_bias_mn),
            ("force_drift_mn_per_sqrt_s", fs.force_drift_mn_per_sqrt_s),
            ("force_resolution_mn", fs.force_resolution_mn),
            ("torque_resolution_n_mm", fs.torque_resolution_n_mm),
            ("handpiece_mass_g", fs.handpiece_mass_g),
            ("handpiece_com_mm", fs.handpiece_com_mm),
        ] {
            v.at_least(&f(name), value, 0.0);
        }
        if fs.sample_hz.is_finite() && fs.sample_hz > 0.0 && sim.substep_hz.is_finite() {
            let ratio = sim.substep_hz / fs.sample_hz;
            if ratio < 1.0 || (ratio - ratio.round()).abs() > 1e-9 {
                v.fail(
                    &f("sample_hz"),
                    format!(
                        "{} Hz must divide sim.substep_hz ({} Hz) a whole number of times",
                        fs.sample_hz, sim.substep_hz
                    ),
                );
            }
        }
        if sim.voxel_um.is_finite() && sim.voxel_um > 20.0 {
            v.fail(
                "sim.voxel_um",
                format!(
                    "must be ≤ 20 (a 300 µm shell then spans ≥ 15 voxels), got {}",
                    sim.voxel_um
                ),
            );
        }
        if sim.substep_hz.is_finite() && control_hz.is_finite() && control_hz > 0.0 {
            let ratio = sim.substep_hz / control_hz;
            if ratio < 1.0 || (ratio - ratio.round()).abs() > 1e-9 {
                v.fail(
                    "sim.substep_hz",
                    format!(
                        "{} Hz must be a whole multiple of planner.control_hz ({} Hz)",
                        sim.substep_hz, control_hz
                    ),
                );
            }
        }
        if sim.band_half_width_mm.is_finite()
            && sim.burr_radius_mm.is_finite()
            && sim.band_half_width_mm <= sim.burr_radius_mm
        {
            v.fail(
                "sim.band_half_width_mm",
                format!(
                    "{} mm must exceed sim.burr_radius_mm ({} mm) so the burr stays in the band",
                    sim.band_half_width_mm, sim.burr_radius_mm
                ),
            );
        }
    }
}
