//! The checks of the drilling loop's sections, and the [`Validator`] every section's checks
//! (here, in trepan-sim and in trepan-hw) report through: each problem names its dotted field;
//! [`super::error`] then finds it in the file.

use crate::method::MethodRules;
use crate::scenario::error::FieldProblem;
use crate::scenario::{
    CameraConfig, Dist, PerceptionConfig, PerceptionKind, PlannerConfig, TrialsConfig,
};

impl PlannerConfig {
    /// Every check of `[planner]`.
    pub fn validate(&self, v: &mut Validator) {
        let p = self;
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
        if v.finite("planner.tool_tilt_deg", p.tool_tilt_deg)
            && !(0.0..=60.0).contains(&p.tool_tilt_deg)
        {
            v.fail(
                "planner.tool_tilt_deg",
                format!("must lie in [0, 60], got {}", p.tool_tilt_deg),
            );
        }
    }
}

impl CameraConfig {
    /// Every check of `[camera]`, and that the image shows the whole band about the circle
    /// (`band_diameter_mm` across).
    pub fn validate(&self, v: &mut Validator, band_diameter_mm: f64) {
        let circle = band_diameter_mm;
        let cam = self;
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
    }
}

impl PerceptionConfig {
    /// Every check of `[perception]`: its rate against the control rate (`control_hz`), the
    /// latency emulated only where `simulated`, and a force model only for a method that
    /// weighs one (`method`, composed from the preset named `preset`).
    pub fn validate(
        &self,
        v: &mut Validator,
        control_hz: f64,
        simulated: bool,
        method: Option<&MethodRules>,
        preset: &str,
    ) {
        let q = self;
        v.positive("perception.perception_hz", q.perception_hz);
        if v.finite("perception.latency_ms", q.latency_ms) {
            if q.latency_ms < 0.0 {
                v.fail(
                    "perception.latency_ms",
                    format!("must be ≥ 0, got {}", q.latency_ms),
                );
            } else if q.latency_ms > 0.0 && !simulated {
                v.fail(
                    "perception.latency_ms",
                    "emulates a reading's latency in the simulator; the real backend's is its own (leave it out)"
                        .to_owned(),
                );
            }
        }
        if q.perception_hz.is_finite() && control_hz.is_finite() && q.perception_hz > control_hz {
            v.fail(
                "perception.perception_hz",
                format!(
                    "{} Hz is faster than planner.control_hz ({} Hz)",
                    q.perception_hz, control_hz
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

        if q.force_model.is_some() && method.is_some_and(|m| !m.reading.weigh_force_model) {
            v.fail(
                "perception.force_model",
                format!(
                    "is not read: method \"{}\" does not weigh a force model (method.reading.weigh_force_model)",
                    preset
                ),
            );
        }
    }
}

impl TrialsConfig {
    /// Every check of `[trials]`.
    pub fn validate(&self, v: &mut Validator) {
        if self.count == 0 {
            v.fail("trials.count", "must be ≥ 1, got 0".into());
        }
    }
}

/// The allowed range of a quantity, for checking a distribution's support.
#[derive(Debug, Clone, Copy)]
pub struct Range {
    min: f64,
    max: f64,
    min_inclusive: bool,
    max_inclusive: bool,
}

impl Range {
    /// (0, ∞).
    pub fn positive() -> Self {
        Self::half_open(0.0, f64::INFINITY).exclusive_min()
    }
    /// Any finite number.
    pub fn finite() -> Self {
        Self::closed(f64::MIN, f64::MAX)
    }
    /// [min, max].
    pub fn closed(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            min_inclusive: true,
            max_inclusive: true,
        }
    }
    /// [min, max).
    pub fn half_open(min: f64, max: f64) -> Self {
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
#[derive(Debug, Default)]
pub struct Validator {
    problems: Vec<FieldProblem>,
}

impl Validator {
    /// The problems found so far, in the order the checks found them.
    pub fn into_problems(self) -> Vec<FieldProblem> {
        self.problems
    }

    /// The problems found so far.
    pub fn problems(&self) -> &[FieldProblem] {
        &self.problems
    }

    /// Records that `field` is wrong, and why.
    pub fn fail(&mut self, field: &str, message: String) {
        self.problems.push(FieldProblem {
            field: field.to_owned(),
            message,
            location: None,
            file: None,
        });
    }

    /// Fails unless `x` is finite; whether it is.
    pub fn finite(&mut self, field: &str, x: f64) -> bool {
        if !x.is_finite() {
            self.fail(field, format!("must be a finite number, got {x}"));
        }
        x.is_finite()
    }

    /// Fails unless `x` is finite and > 0.
    pub fn positive(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x <= 0.0 {
            self.fail(field, format!("must be > 0, got {x}"));
        }
    }

    /// Fails unless `x` is finite and ≥ `min`.
    pub fn at_least(&mut self, field: &str, x: f64, min: f64) {
        if self.finite(field, x) && x < min {
            self.fail(field, format!("must be ≥ {min}, got {x}"));
        }
    }

    /// Fails unless `x` lies in (0, 1].
    pub fn fraction(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && !(x > 0.0 && x <= 1.0) {
            self.fail(field, format!("must lie in (0, 1], got {x}"));
        }
    }

    /// Checks a distribution's parameters and that its support lies in `allowed`; returns the
    /// support when valid.
    pub fn dist(&mut self, field: &str, dist: &Dist, allowed: Range) -> Option<(f64, f64)> {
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
