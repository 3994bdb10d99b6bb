//! The simulator's settings: `[sim]` (physics, voxels, the drill's material law, the burr's
//! compliance, the membrane, the force sensor, the judge), `[egg]`, and `[specimen]` with
//! `[skull]` ([`specimen`]). Each section checks itself beside its type (`validate`); the
//! binary's scenario composes them with the drilling loop's sections into a [`SimScenario`].

pub mod specimen;
mod validate;

use serde::{Deserialize, Serialize};
use trepan_core::scenario::{Dist, Drilling, paper_section};

pub use specimen::{SKULL_HALF_WIDTH_MM, SkullConfig, SpecimenConfig, SpecimenKind};
pub use validate::validate_specimen;

/// Standard gravity, m/s² (the simulated sensor's weight and the scene use the same).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// What a simulated trial reads of a scenario: the drilling loop's settings and the
/// simulator's own sections.
#[derive(Debug, Clone, PartialEq)]
pub struct SimScenario {
    /// The planner, method, controller, perception and camera, and the session's limits.
    pub drilling: Drilling,
    /// `[sim]`.
    pub sim: SimConfig,
    /// `[egg]`.
    pub egg: EggConfig,
    /// `[specimen]`.
    pub specimen: SpecimenConfig,
    /// `[skull]`, for `specimen.kind = "mouse_skull"`.
    pub skull: Option<SkullConfig>,
}

impl SimScenario {
    /// The paper scenario's settings as its file gives them (relative paths unresolved).
    pub fn paper() -> Self {
        let sim: SimConfig = paper_section("sim").unwrap_or_default();
        Self {
            drilling: Drilling::paper(sim.max_time_s(), Some(sim.tool_weight_n())),
            egg: EggConfig::default(),
            specimen: paper_section("specimen").unwrap_or_default(),
            skull: paper_section("skull"),
            sim,
        }
    }

    /// The skull's distributions: `[skull]`, or the adult C57BL/6 default.
    pub fn skull_config(&self) -> SkullConfig {
        self.skull.unwrap_or_default()
    }
}

/// `[egg]`: the distributions each trial's egg is drawn from. Lengths in millimetres, angles in
/// degrees. The egg stands upright in the clamp and is drilled around its top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EggConfig {
    /// Length L of the egg (long axis).
    pub length_mm: Dist,
    /// Breadth B of the egg (largest diameter); never more than the length.
    pub breadth_mm: Dist,
    /// Shape asymmetry in [0, 0.5): 0 is an ellipsoid; larger moves the widest section toward
    /// the blunt end.
    pub asymmetry: Dist,
    /// The operator's placement error: the clamp's axis from the circle's centre, along x.
    pub offset_x_mm: Dist,
    /// Along y.
    pub offset_y_mm: Dist,
    /// Tilt of the egg in the clamp about the x axis, about its pivot.
    pub tilt_x_deg: Dist,
    /// Tilt about the y axis.
    pub tilt_y_deg: Dist,
    /// The clamp holds the egg this far above its lower (sharp) pole, on its axis; the egg
    /// tilts about that point.
    pub clamp_height_mm: f64,
    /// Mean shell thickness of an egg.
    pub shell_thickness_mm: Dist,
    /// Standard deviation of the smooth thickness field around that mean, within one egg.
    pub shell_thickness_variation_mm: f64,
    /// Correlation length of the thickness field along the shell surface.
    pub shell_correlation_length_mm: f64,
    /// Thickness of the membrane under the shell.
    pub membrane_thickness_mm: Dist,
}

/// `[sim]`: the simulated platform: physics, voxels, the drill's material law, the burr's
/// compliance, the membrane's damage model, the force sensor and the judge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics and material-removal steps per second (whole multiples of the control rate).
    pub substep_hz: f64,
    /// Voxel edge.
    pub voxel_um: f64,
    /// The band reaches this far inside and outside the planned circle.
    pub band_half_width_mm: f64,
    /// Radius of the spherical burr.
    pub burr_radius_mm: f64,
    /// Spindle speed of the drill.
    pub spindle_rpm: f64,
    /// Archard removal: shell volume removed per newton of normal force per metre the burr's
    /// surface slides.
    pub removal_mm3_per_n_m: f64,
    /// Contact force per volume of shell inside the burr (the voxel contact's penalty).
    pub contact_stiffness_n_per_mm3: f64,
    /// Cutting (tangential) force of the spinning burr per normal force.
    pub cutting_force_ratio: f64,
    /// Stiffness of the arm and handpiece at the burr, along the vertical.
    pub arm_stiffness_n_per_mm: f64,
    /// Young's modulus of the shell.
    pub shell_modulus_gpa: f64,
    /// Poisson's ratio of the shell.
    pub shell_poisson: f64,
    /// Young's modulus of the membrane, pressed as an elastic foundation.
    pub membrane_modulus_mpa: f64,
    /// Archard wear of the membrane: depth worn per MPa of pressure per metre slid.
    pub membrane_wear_um_per_mpa_m: f64,
    /// The burr touches the membrane from this far above it (run-out and servo error).
    pub contact_gap_um: f64,
    /// The membrane tears when pressed deeper than this share of its thickness.
    pub membrane_penetration_limit: f64,
    /// ... or wears through when this share of its thickness is worn away.
    pub membrane_wear_limit: f64,
    /// The judge: the patch lifts out when, at every angle, the thinnest shell left across
    /// the groove is at most this.
    pub residual_shell_um: f64,
    /// A trial that has not stopped by then is a timeout.
    pub max_time_min: f64,
    /// Joint servo stiffness per effective inertia.
    pub servo_stiffness_per_s2: f64,
    /// Joint servo damping per effective inertia.
    pub servo_damping_per_s: f64,
    /// Joint servo integral gain (removes the sag under gravity).
    pub servo_integral_per_s: f64,
    /// The force/torque sensor between the flange and the handpiece.
    pub force_sensor: ForceSensorConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substep_hz: 240.0,
            voxel_um: 20.0,
            band_half_width_mm: 0.6,
            burr_radius_mm: 0.25,
            spindle_rpm: 30_000.0,
            removal_mm3_per_n_m: 1.5,
            contact_stiffness_n_per_mm3: 50.0,
            cutting_force_ratio: 0.5,
            arm_stiffness_n_per_mm: 1.0,
            shell_modulus_gpa: 39.9,
            shell_poisson: 0.345,
            membrane_modulus_mpa: 10.0,
            membrane_wear_um_per_mpa_m: 72.0,
            contact_gap_um: 10.0,
            membrane_penetration_limit: 0.35,
            membrane_wear_limit: 0.5,
            residual_shell_um: 100.0,
            max_time_min: 60.0,
            servo_stiffness_per_s2: 1e6,
            servo_damping_per_s: 2e3,
            servo_integral_per_s: 50.0,
            force_sensor: ForceSensorConfig::default(),
        }
    }
}

/// `[sim.force_sensor]`: the simulated 6-axis force/torque sensor between the flange and the
/// handpiece (docs/simulator.md, "Force sensor").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceSensorConfig {
    /// Samples per second; a whole divisor of `sim.substep_hz`.
    pub sample_hz: f64,
    /// Cut-off of its first-order output filter.
    pub filter_hz: f64,
    /// Output noise per force axis (standard deviation).
    pub force_noise_mn: f64,
    /// Output noise per torque axis.
    pub torque_noise_n_mm: f64,
    /// The spindle's vibration left after the filter, per force axis.
    pub vibration_mn: f64,
    /// Spread of the bias per force axis, drawn per trial.
    pub force_bias_mn: f64,
    /// Random-walk drift per force axis.
    pub force_drift_mn_per_sqrt_s: f64,
    /// Force resolution (one count).
    pub force_resolution_mn: f64,
    /// Torque resolution.
    pub torque_resolution_n_mm: f64,
    /// The handpiece's mass, hung on the sensor.
    pub handpiece_mass_g: f64,
    /// From the sensor to the handpiece's centre of mass along the drill axis.
    pub handpiece_com_mm: f64,
    /// From the sensor to the burr centre along the drill axis.
    pub tool_length_mm: f64,
}

impl Default for ForceSensorConfig {
    fn default() -> Self {
        Self {
            sample_hz: 240.0,
            filter_hz: 35.0,
            force_noise_mn: 3.0,
            torque_noise_n_mm: 0.016,
            vibration_mn: 5.0,
            force_bias_mn: 50.0,
            force_drift_mn_per_sqrt_s: 0.1,
            force_resolution_mn: 3.125,
            torque_resolution_n_mm: 0.015625,
            handpiece_mass_g: 120.0,
            handpiece_com_mm: 47.5,
            tool_length_mm: 115.0,
        }
    }
}

impl Default for EggConfig {
    /// The paper scenario's eggs.
    fn default() -> Self {
        paper_section("egg").expect("the paper scenario has an [egg] section (tested)")
    }
}

impl SimConfig {
    /// The simulator's time limit for one session, seconds.
    pub fn max_time_s(&self) -> f64 {
        self.max_time_min * 60.0
    }

    /// The handpiece's weight hung on the force sensor, newtons.
    pub fn tool_weight_n(&self) -> f64 {
        self.force_sensor.handpiece_mass_g * 1e-3 * STANDARD_GRAVITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_sections_parse_and_the_egg_default_is_the_papers() {
        let paper = SimScenario::paper();
        assert_eq!(paper.egg, EggConfig::default());
        assert_eq!(paper.specimen.kind, SpecimenKind::Egg);
        assert_eq!(paper.drilling.max_time_s, paper.sim.max_time_min * 60.0);
        // 120 g on the sensor.
        let weight = paper.drilling.tool_weight_n.unwrap();
        assert!(
            (weight - 0.120 * STANDARD_GRAVITY).abs() < 1e-12,
            "{weight}"
        );
    }
}
