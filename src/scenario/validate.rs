//! The scenario's checks: each section's own, beside its type in its crate, called in the
//! file's order, with what each needs of the others.

use trepan_core::method::MethodRules;
use trepan_core::scenario::{FieldProblem, Validator};
use trepan_hw::settings::RealContext;
use trepan_sim::settings::validate_specimen;

use super::{Backend, Scenario};

impl Scenario {
    /// Every value and relation check; returns the problems found (empty when valid).
    pub(super) fn validate(&self) -> Vec<FieldProblem> {
        let mut v = Validator::default();
        // Composed once: the method's own checks, the backend's sensor and the force model
        // all ask what it is.
        let method = self.method.validate(&mut v);
        let p = &self.planner;
        if let Backend::Real(real) = &self.backend {
            real.validate(
                &mut v,
                &RealContext {
                    perception_hz: self.perception.perception_hz,
                    start_height_mm: p.start_height_mm,
                    force_needed_by: method
                        .as_ref()
                        .is_some_and(MethodRules::needs_force)
                        .then_some(self.method.preset.as_str()),
                },
            );
        }
        p.validate(&mut v);
        validate_specimen(
            &mut v,
            &self.specimen,
            self.skull.as_ref(),
            p.radius_mm,
            &self.sim,
        );
        self.egg.validate(&mut v, p.radius_mm);
        if p.control_hz.is_finite() && p.control_hz > 0.0 {
            for (field, message) in self.controller.problems(1.0 / p.control_hz) {
                v.fail(&format!("controller.{field}"), message);
            }
        }
        self.sim.validate(&mut v, p.control_hz);
        self.camera
            .validate(&mut v, 2.0 * (p.radius_mm + self.sim.band_half_width_mm));
        self.perception.validate(
            &mut v,
            p.control_hz,
            matches!(self.backend, Backend::Sim),
            method.as_ref(),
            &self.method.preset,
        );
        self.trials.validate(&mut v);
        v.into_problems()
    }
}
