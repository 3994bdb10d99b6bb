//! Every value and relation check of a parsed scenario: each problem names its dotted field;
//! [`super::error`] then finds it in the file.

use crate::method::MethodRules;
use crate::scenario::error::FieldProblem;
use crate::scenario::{Backend, Dist, PerceptionKind, RealCameraConfig, Scenario, SpecimenKind};

impl Scenario {
    fn validate_backend(&self, v: &mut Validator, method: Option<&MethodRules>) {
        let Backend::Real(r) = &self.backend else {
            return;
        };
        let f = |name: &str| format!("backend.real.{name}");
        if v.finite(&f("cycle_ms"), r.cycle_ms) && !(4.0..=8.0).contains(&r.cycle_ms) {
            v.fail(
                &f("cycle_ms"),
                format!(
                    "must lie in [4, 8] (the COBOTTA needs a target every 8 ms), got {}",
                    r.cycle_ms
                ),
            );
        }
        v.positive(&f("reply_timeout_ms"), r.reply_timeout_ms);
        if !(1..=7).contains(&r.retries) {
            v.fail(
                &f("retries"),
                format!("must lie in 1..=7, got {}", r.retries),
            );
        }
        if v.finite(&f("command_deadline_ms"), r.command_deadline_ms)
            && r.command_deadline_ms < r.cycle_ms
        {
            v.fail(
                &f("command_deadline_ms"),
                format!(
                    "must be ≥ cycle_ms ({}), got {}",
                    r.cycle_ms, r.command_deadline_ms
                ),
            );
        }
        if r.controller_watchdog_ms < 80 {
            v.fail(
                &f("controller_watchdog_ms"),
                format!(
                    "must be ≥ 80 (the controller's minimum), got {}",
                    r.controller_watchdog_ms
                ),
            );
        }
        if v.finite(&f("ext_speed_percent"), r.ext_speed_percent)
            && !(r.ext_speed_percent > 0.0 && r.ext_speed_percent <= 100.0)
        {
            v.fail(
                &f("ext_speed_percent"),
                format!("must lie in (0, 100], got {}", r.ext_speed_percent),
            );
        }
        for (k, x) in r.circle_centre_mm.iter().enumerate() {
            v.finite(&format!("backend.real.circle_centre_mm[{k}]"), *x);
        }
        v.positive(&f("start_tolerance_mm"), r.start_tolerance_mm);
        v.positive(&f("workspace_margin_mm"), r.workspace_margin_mm);
        v.positive(&f("clearance_mm"), r.clearance_mm);
        v.positive(&f("depth_limit_mm"), r.depth_limit_mm);
        v.positive(&f("max_time_min"), r.max_time_min);
        let perception_period_ms = 1e3 / self.perception.perception_hz;
        if v.finite(&f("estimate_staleness_ms"), r.estimate_staleness_ms)
            && perception_period_ms.is_finite()
            && r.estimate_staleness_ms < perception_period_ms
        {
            v.fail(
                &f("estimate_staleness_ms"),
                format!(
                    "must be ≥ the perception period (1000 / perception.perception_hz = {perception_period_ms:.0} ms), got {}",
                    r.estimate_staleness_ms
                ),
            );
        }
        if r.clearance_mm.is_finite() && r.clearance_mm <= self.planner.start_height_mm {
            v.fail(
                &f("clearance_mm"),
                format!(
                    "must be above planner.start_height_mm ({} mm), got {}",
                    self.planner.start_height_mm, r.clearance_mm
                ),
            );
        }
        match &r.force_sensor {
            Some(fs) => {
                let g = |name: &str| format!("backend.real.force_sensor.{name}");
                v.positive(&g("counts_per_n"), fs.counts_per_n);
                v.positive(&g("counts_per_n_m"), fs.counts_per_n_m);
                v.positive(&g("stale_after_ms"), fs.stale_after_ms);
            }
            None if method.is_some_and(MethodRules::needs_force) => v.fail(
                &f("force_sensor"),
                format!(
                    "method \"{}\" reads a force sensor: add [backend.real.force_sensor]",
                    self.method.preset
                ),
            ),
            None => {}
        }
        match &r.camera {
            RealCameraConfig::Folder { fps, .. } => v.positive("backend.real.camera.fps", *fps),
            RealCameraConfig::V4l2 {
                fourcc,
                width_px,
                height_px,
                ..
            } => {
                if fourcc != "YUYV" && fourcc != "MJPG" {
                    v.fail(
                        "backend.real.camera.fourcc",
                        format!("must be \"YUYV\" or \"MJPG\", got {fourcc:?}"),
                    );
                }
                if *width_px == 0 || *height_px == 0 || !width_px.is_multiple_of(2) {
                    v.fail(
                        "backend.real.camera.width_px",
                        format!(
                            "{width_px}x{height_px} is not a capture size (width even, both > 0)"
                        ),
                    );
                }
            }
        }
    }

    fn validate_specimen(&self, v: &mut Validator) {
        use crate::scenario::specimen::SKULL_HALF_WIDTH_MM;
        if self.skull.is_some() && self.specimen.kind != SpecimenKind::MouseSkull {
            v.fail(
                "skull",
                format!(
                    "describes a mouse skull, but specimen.kind is \"{}\" (set it to \"mouse_skull\", or leave [skull] out)",
                    self.specimen.kind.name()
                ),
            );
            return;
        }
        if self.specimen.kind != SpecimenKind::MouseSkull {
            return;
        }
        let s = self.skull_config();
        let f = |name: &str| format!("skull.{name}");
        let positive =
            |name: &str, d: &Dist, v: &mut Validator| v.dist(&f(name), d, Range::positive());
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
        let groove = self.planner.radius_mm + self.sim.burr_radius_mm;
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
                        self.planner.radius_mm, s.window_ml_mm
                    ),
                );
            }
        }
        let reach = self.planner.radius_mm + self.sim.band_half_width_mm;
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

    /// Every value and relation check; returns the problems found (empty when valid).
    pub(super) fn validate(&self) -> Vec<FieldProblem> {
        let mut v = Validator::default();
        // Composed once: the method's own checks, the backend's sensor and the force model
        // all ask what it is.
        let method = self.method.validate(&mut v);
        self.validate_backend(&mut v, method.as_ref());
        let p = &self.planner;
        if p.n_points < 3 {
            v.fail(
                "planner.n_points",
                format!("must be ≥ 3, got {}", p.n_points),
            );
        } else if p.n_points > 100_000 {
            v.fail(
                "planner.n_points",
                format!("must be ≤ 100000, got {}", p.n_points),
            );
        }
        v.positive("planner.radius_mm", p.radius_mm);
        v.positive("planner.v0_um_per_s", p.v0_um_per_s);
        v.positive("planner.control_hz", p.control_hz);
        v.positive(
            "planner.tangential_speed_mm_per_s",
            p.tangential_speed_mm_per_s,
        );
        v.at_least("planner.start_height_mm", p.start_height_mm, 0.0);
        if self.perception.force_model.is_some()
            && method.is_some_and(|m| !m.reading.weigh_force_model)
        {
            v.fail(
                "perception.force_model",
                format!(
                    "is not read: method \"{}\" does not weigh a force model (method.reading.weigh_force_model)",
                    self.method.preset
                ),
            );
        }
        if v.finite("planner.tool_tilt_deg", p.tool_tilt_deg)
            && !(0.0..=60.0).contains(&p.tool_tilt_deg)
        {
            v.fail(
                "planner.tool_tilt_deg",
                format!("must lie in [0, 60], got {}", p.tool_tilt_deg),
            );
        }

        self.validate_specimen(&mut v);
        let e = &self.egg;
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
            && p.radius_mm.is_finite()
            && p.radius_mm >= 0.5 * b_min
        {
            v.fail(
                "planner.radius_mm",
                format!(
                    "{} mm does not fit on an egg as narrow as egg.breadth_mm allows ({b_min} mm)",
                    p.radius_mm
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

        if p.control_hz.is_finite() && p.control_hz > 0.0 {
            for (field, message) in self.controller.problems(1.0 / p.control_hz) {
                v.fail(&format!("controller.{field}"), message);
            }
        }

        let sim = &self.sim;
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
        if sim.substep_hz.is_finite() && p.control_hz.is_finite() && p.control_hz > 0.0 {
            let ratio = sim.substep_hz / p.control_hz;
            if ratio < 1.0 || (ratio - ratio.round()).abs() > 1e-9 {
                v.fail(
                    "sim.substep_hz",
                    format!(
                        "{} Hz must be a whole multiple of planner.control_hz ({} Hz)",
                        sim.substep_hz, p.control_hz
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

        let cam = &self.camera;
        for (field, px) in [
            ("camera.width_px", cam.width_px),
            ("camera.height_px", cam.height_px),
        ] {
            if !(16..=4096).contains(&px) {
                v.fail(field, format!("must lie in [16, 4096], got {px}"));
            }
        }
        v.positive("camera.distance_mm", cam.distance_mm);
        for (k, o) in cam.offset_mm.iter().enumerate() {
            let field = format!("camera.offset_mm[{k}]");
            if v.finite(&field, *o) && cam.distance_mm.is_finite() && o.abs() > cam.distance_mm {
                v.fail(
                    &field,
                    format!("{o} mm is more than the camera's height: it would look sideways"),
                );
            }
        }
        if cam.blur_px > 8 {
            v.fail(
                "camera.blur_px",
                format!("must be at most 8, got {}", cam.blur_px),
            );
        }
        v.positive("camera.view_mm", cam.view_mm);
        if v.finite("camera.noise_std", cam.noise_std) && !(0.0..=0.5).contains(&cam.noise_std) {
            v.fail(
                "camera.noise_std",
                format!("must lie in [0, 0.5], got {}", cam.noise_std),
            );
        }
        let circle = 2.0 * (p.radius_mm + sim.band_half_width_mm);
        if cam.view_mm.is_finite()
            && circle.is_finite()
            && cam.view_mm * (cam.height_px.min(cam.width_px) as f64 / cam.width_px.max(1) as f64)
                < circle
        {
            v.fail(
                "camera.view_mm",
                format!(
                    "{} mm does not show the whole {circle} mm band around the circle",
                    cam.view_mm
                ),
            );
        }

        let q = &self.perception;
        v.positive("perception.perception_hz", q.perception_hz);
        if v.finite("perception.latency_ms", q.latency_ms) {
            if q.latency_ms < 0.0 {
                v.fail(
                    "perception.latency_ms",
                    format!("must be ≥ 0, got {}", q.latency_ms),
                );
            } else if q.latency_ms > 0.0 && !matches!(self.backend, Backend::Sim) {
                v.fail(
                    "perception.latency_ms",
                    "emulates a reading's latency in the simulator; the real backend's is its own (leave it out)"
                        .to_owned(),
                );
            }
        }
        if q.perception_hz.is_finite() && p.control_hz.is_finite() && q.perception_hz > p.control_hz
        {
            v.fail(
                "perception.perception_hz",
                format!(
                    "{} Hz is faster than planner.control_hz ({} Hz)",
                    q.perception_hz, p.control_hz
                ),
            );
        }
        match (q.kind, &q.model) {
            (PerceptionKind::Network, None) => v.fail(
                "perception.model",
                "is required when perception.kind = \"network\"".into(),
            ),
            (_, Some(m)) if m.as_os_str().is_empty() => {
                v.fail("perception.model", "must not be empty".into())
            }
            _ => {}
        }

        if self.trials.count == 0 {
            v.fail("trials.count", "must be ≥ 1, got 0".into());
        }
        v.problems
    }
}

/// The allowed range of a quantity, for checking a distribution's support.
#[derive(Debug, Clone, Copy)]
struct Range {
    min: f64,
    max: f64,
    min_inclusive: bool,
    max_inclusive: bool,
}

impl Range {
    fn positive() -> Self {
        Self::half_open(0.0, f64::INFINITY).exclusive_min()
    }
    fn finite() -> Self {
        Self::closed(f64::MIN, f64::MAX)
    }
    fn closed(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            min_inclusive: true,
            max_inclusive: true,
        }
    }
    fn half_open(min: f64, max: f64) -> Self {
        Self {
            max_inclusive: false,
            ..Self::closed(min, max)
        }
    }
    fn exclusive_min(self) -> Self {
        Self {
            min_inclusive: false,
            ..self
        }
    }
    fn admits_min(&self, x: f64) -> bool {
        if self.min_inclusive {
            x >= self.min
        } else {
            x > self.min
        }
    }
    fn admits_max(&self, x: f64) -> bool {
        if self.max_inclusive {
            x <= self.max
        } else {
            x < self.max
        }
    }
    fn describe(&self) -> String {
        let lo = if self.min_inclusive { '[' } else { '(' };
        let hi = if self.max_inclusive { ']' } else { ')' };
        let fmt = |x: f64| {
            if x >= f64::MAX {
                "∞".to_owned()
            } else if x <= f64::MIN {
                "-∞".to_owned()
            } else {
                x.to_string()
            }
        };
        format!("{lo}{}, {}{hi}", fmt(self.min), fmt(self.max))
    }
}

/// Collects the problems of a scenario's checks, each with its dotted field; every section's
/// checks use the same wording through it.
#[derive(Default)]
pub(super) struct Validator {
    pub(super) problems: Vec<FieldProblem>,
}

impl Validator {
    pub(super) fn fail(&mut self, field: &str, message: String) {
        self.problems.push(FieldProblem {
            field: field.to_owned(),
            message,
            location: None,
            file: None,
        });
    }

    pub(super) fn finite(&mut self, field: &str, x: f64) -> bool {
        if !x.is_finite() {
            self.fail(field, format!("must be a finite number, got {x}"));
        }
        x.is_finite()
    }

    pub(super) fn positive(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x <= 0.0 {
            self.fail(field, format!("must be > 0, got {x}"));
        }
    }

    pub(super) fn at_least(&mut self, field: &str, x: f64, min: f64) {
        if self.finite(field, x) && x < min {
            self.fail(field, format!("must be ≥ {min}, got {x}"));
        }
    }

    pub(super) fn fraction(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && !(x > 0.0 && x <= 1.0) {
            self.fail(field, format!("must lie in (0, 1], got {x}"));
        }
    }

    /// Checks a distribution's parameters and that its support lies in `allowed`; returns the
    /// support when valid.
    fn dist(&mut self, field: &str, dist: &Dist, allowed: Range) -> Option<(f64, f64)> {
        let before = self.problems.len();
        let sub = |name: &str| format!("{field}.{name}");
        match *dist {
            Dist::Fixed { value } => {
                self.finite(&sub("value"), value);
            }
            Dist::Uniform { min, max } => {
                if self.finite(&sub("min"), min) & self.finite(&sub("max"), max) && min > max {
                    self.fail(&sub("max"), format!("must be ≥ min ({min}), got {max}"));
                }
            }
            Dist::Normal {
                mean,
                std,
                min,
                max,
            } => {
                self.finite(&sub("mean"), mean);
                if self.finite(&sub("std"), std) && std < 0.0 {
                    self.fail(&sub("std"), format!("must be ≥ 0, got {std}"));
                }
                let lo = min.is_none_or(|x| self.finite(&sub("min"), x));
                let hi = max.is_none_or(|x| self.finite(&sub("max"), x));
                if lo && hi {
                    if let (Some(lo), Some(hi)) = (min, max)
                        && lo >= hi
                    {
                        self.fail(&sub("max"), format!("must be > min ({lo}), got {hi}"));
                    } else if min.is_some_and(|lo| lo > mean) || max.is_some_and(|hi| hi < mean) {
                        self.fail(
                            &sub("mean"),
                            format!("{mean} lies outside its truncation bounds"),
                        );
                    }
                }
            }
        }
        if self.problems.len() > before {
            return None;
        }
        let (lo, hi) = dist.support();
        let (lo_name, hi_name) = match dist {
            Dist::Fixed { .. } => ("value", "value"),
            _ => ("min", "max"),
        };
        if !allowed.admits_min(lo) {
            let message = if lo == f64::NEG_INFINITY {
                format!(
                    "an untruncated normal can go below the allowed range {}: set min",
                    allowed.describe()
                )
            } else {
                format!("{lo} is outside the allowed range {}", allowed.describe())
            };
            self.fail(&sub(lo_name), message);
        }
        if !allowed.admits_max(hi) {
            let message = if hi == f64::INFINITY {
                format!(
                    "an untruncated normal can go above the allowed range {}: set max",
                    allowed.describe()
                )
            } else {
                format!("{hi} is outside the allowed range {}", allowed.describe())
            };
            self.fail(&sub(hi_name), message);
        }
        (self.problems.len() == before).then_some((lo, hi))
    }
}
