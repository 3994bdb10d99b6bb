//! One simulated trial from a scenario and a seed: draw the specimen (an egg or a mouse
//! skull, [`crate::specimen`]), build the scene and the band
//! around the loop's parts, run the closed loop, and have the [judge](crate::judge) say how it
//! went.

use std::f64::consts::TAU;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::RngExt;
use trepan_core::envelope::{DEFAULT_CLEARANCE_M, DEFAULT_WORKSPACE_MARGIN_M, Envelope};
use trepan_core::force::ForceSummary;
use trepan_core::kinematics::CVR038_URDF;
use trepan_core::method::{MethodRules, REPORTED_COMPLETION};
use trepan_core::outcome::{HeldTruth, TrialReport};
use trepan_core::scenario::CameraConfig;
use trepan_core::session::{
    CompletionEstimator, DrillingSession, ForceEstimator, LoopParts, LoopSetupError, Observer,
};

use crate::band::{Band, BandError, BandParams, MembraneLaw};
use crate::compliance::{Compliance, ShellFlex};
use crate::egg::EggParams;
use crate::force_sensor::{ForceSensor, SensorSpec};
use crate::judge::Judge;
use crate::platform::{DrillParams, MembraneLimits, SimCamera, SimPlatform};
use crate::render::{DrillShape, Look, RenderError, Renderer};
use crate::scene::{Fixtures, Scene, SceneError, ServoParams};
use crate::settings::SimScenario;
use crate::specimen::{Placement, Specimen, SpecimenParams};
use crate::streams::{Purpose, Streams};

/// The seed of trial `k` of a batch whose scenario seed is `scenario_seed` (SplitMix64 of the
/// pair: neighbouring k give unrelated streams, and the map never changes between versions).
pub fn trial_seed(scenario_seed: u64, k: u64) -> u64 {
    let mut z = scenario_seed
        ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0x6A09_E667_F3BC_C909);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of trial `k` of a dataset (`trepan dataset`) under `scenario_seed`: not the batch's
/// trial `k`, so that a dataset's frames and a batch's specimens coincide only when asked.
pub fn dataset_trial_seed(scenario_seed: u64, k: u64) -> u64 {
    // "dataset\0" in ASCII: any fixed constant would do; this one names its use.
    trial_seed(scenario_seed, k) ^ 0x6461_7461_7365_7400
}

/// Where the clamp holds the egg: under the drill at the arm's home pose, world frame.
pub const CLAMP_XY_M: [f64; 2] = [0.2262, -0.0445];
/// Height of the egg's centre in the clamp: a nominal 57 mm egg tops out at 58 mm.
pub const EGG_CENTRE_Z_M: f64 = 0.0295;

/// Why a trial could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrialError {
    /// The loop's parts (planner, controller, the start of the path).
    #[error(transparent)]
    Loop(#[from] LoopSetupError),
    /// The band.
    #[error(transparent)]
    Band(#[from] BandError),
    /// The rapier scene.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The specimen does not lie under the circle.
    #[error("the drawn {specimen} does not lie under the whole circle (radius {radius_mm} mm)")]
    SpecimenMissesCircle {
        /// `egg` or `mouse skull`.
        specimen: &'static str,
        /// Circle radius.
        radius_mm: f64,
    },
}

/// The safety envelope's depth limit for the burr centre under a placed specimen: the soft
/// layer's underside at its deepest under the groove (the circle, and either edge of the band),
/// less the burr's radius. The burr centre there has the burr through the soft layer wherever
/// it is on the circle, so a trial stopped by it had already failed; the limit is the
/// simulator's counterpart of the depth limit an operator sets for the real arm from the
/// measured specimen.
fn depth_limit_m(
    placed: &dyn Specimen,
    radius_m: f64,
    half_width_m: f64,
    burr_radius_m: f64,
) -> f64 {
    const SAMPLES: usize = 720;
    let mut deepest = f64::INFINITY;
    for r in [radius_m - half_width_m, radius_m, radius_m + half_width_m] {
        let mut last = None;
        for k in 0..SAMPLES {
            let a = TAU * k as f64 / SAMPLES as f64;
            if let Some(c) = placed.column_near(r * a.cos(), r * a.sin(), last) {
                last = Some(c.outer_z);
                deepest = deepest.min(c.membrane_bottom_z);
            }
        }
    }
    -(deepest + burr_radius_m)
}

/// The hard layer's material: how the burr wears it and how it bends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardLayerLaw {
    /// Archard removal coefficient, m²/N.
    pub removal_m2_per_n: f64,
    /// The same where the layer is a suture, m²/N.
    pub suture_removal_m2_per_n: f64,
    /// Young's modulus, Pa.
    pub modulus_pa: f64,
    /// Poisson's ratio.
    pub poisson: f64,
}

impl HardLayerLaw {
    /// The egg's shell as `[sim]` gives it, or the skull's bone from `[skull]`, its removal
    /// relative to the shell's (docs/specimens.md).
    pub fn of(scenario: &SimScenario, specimen: &SpecimenParams) -> Self {
        let sim = &scenario.sim;
        // mm³/(N·m) → m³/(N·m).
        let shell_removal = sim.removal_mm3_per_n_m * 1e-9;
        match specimen {
            SpecimenParams::Egg(_) => Self {
                removal_m2_per_n: shell_removal,
                suture_removal_m2_per_n: shell_removal,
                modulus_pa: sim.shell_modulus_gpa * 1e9,
                poisson: sim.shell_poisson,
            },
            SpecimenParams::Skull(_) => {
                let s = scenario.skull_config();
                let bone = shell_removal * s.bone_removal_vs_shell;
                Self {
                    removal_m2_per_n: bone,
                    suture_removal_m2_per_n: bone * s.suture_removal_vs_bone,
                    modulus_pa: s.bone_modulus_gpa * 1e9,
                    poisson: s.bone_poisson,
                }
            }
        }
    }
}

/// The soft layer under the hard one (the egg's membrane, the skull's dura): how the burr
/// presses and wears it, and when it breaks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftLayerLaw {
    /// Contact and wear.
    pub law: MembraneLaw,
    /// Tearing and wearing through.
    pub limits: MembraneLimits,
}

impl SoftLayerLaw {
    /// The egg membrane's from `[sim]`, or the dura's from `[skull]` (docs/specimens.md).
    pub fn of(scenario: &SimScenario, specimen: &SpecimenParams) -> Self {
        let sim = &scenario.sim;
        match specimen {
            SpecimenParams::Egg(_) => Self {
                law: MembraneLaw::of(sim),
                limits: MembraneLimits {
                    penetration_fraction: sim.membrane_penetration_limit,
                    wear_fraction: sim.membrane_wear_limit,
                },
            },
            SpecimenParams::Skull(_) => {
                let s = scenario.skull_config();
                Self {
                    law: MembraneLaw::dura(sim, &s),
                    limits: MembraneLimits {
                        penetration_fraction: s.dura_penetration_limit,
                        wear_fraction: s.dura_wear_limit,
                    },
                }
            }
        }
    }
}

/// A trial, set up and ready to run.
pub struct Trial {
    streams: Streams,
    specimen: SpecimenParams,
    placement: Placement,
    /// The specimen placed in the drilling frame, for the camera.
    placed: Box<dyn Specimen>,
    camera: CameraConfig,
    platform: SimPlatform,
    parts: LoopParts,
    judge: Judge,
    burr_radius_m: f64,
    /// Reads each pass's force window (the trepan method's force model).
    force_estimator: Option<Box<dyn ForceEstimator>>,
}

impl Trial {
    /// Reads each pass's force window with `estimator` ([`DrillingSession::with_force_estimator`]).
    pub fn with_force_estimator(mut self, estimator: Box<dyn ForceEstimator>) -> Self {
        self.force_estimator = Some(estimator);
        self
    }

    /// Drills by `method` instead of the scenario's `[method]` (a composition no preset
    /// names); before [`run`](Self::run), while the planner is fresh.
    pub fn with_method(mut self, method: MethodRules) -> Result<Self, TrialError> {
        self.parts.planner = self
            .parts
            .planner
            .with_method(method)
            .map_err(LoopSetupError::from)?;
        Ok(self)
    }

    /// Draws the specimen of `seed` ([`Streams`]) and builds the scene, the band and the loop.
    pub fn new(scenario: &SimScenario, seed: u64) -> Result<Self, TrialError> {
        let streams = Streams::of(scenario, seed);
        let specimen = SpecimenParams::draw(scenario, &streams);
        Self::with_streams(scenario, streams, specimen)
    }

    /// Builds a trial around a given egg.
    pub fn with_egg(
        scenario: &SimScenario,
        seed: u64,
        egg_params: EggParams,
    ) -> Result<Self, TrialError> {
        Self::with_specimen(scenario, seed, SpecimenParams::Egg(egg_params))
    }

    /// Builds a trial around a given specimen.
    pub fn with_specimen(
        scenario: &SimScenario,
        seed: u64,
        params: SpecimenParams,
    ) -> Result<Self, TrialError> {
        Self::with_streams(scenario, Streams::of(scenario, seed), params)
    }

    /// Builds a trial around `params`, its other draws from `streams`.
    fn with_streams(
        scenario: &SimScenario,
        streams: Streams,
        params: SpecimenParams,
    ) -> Result<Self, TrialError> {
        let sim = &scenario.sim;
        let radius = scenario.drilling.planner.radius_mm * 1e-3;

        // The specimen under the circle (an egg: the origin on the clamp axis at the egg
        // centre's height).
        let mut specimen = params.place();
        // The drilling frame sits one burr radius above the highest point of the shell along
        // the circle: the planner's z is the burr centre, so at z = start_height the burr's
        // bottom clears the shell by start_height everywhere and touches the highest point
        // first (the paper: all points start at one height).
        let placement =
            Placement::of(specimen.as_ref(), radius).ok_or(TrialError::SpecimenMissesCircle {
                specimen: params.name(),
                radius_mm: radius * 1e3,
            })?;
        let top = placement.highest_m + sim.burr_radius_mm * 1e-3;
        specimen.lift(-top);
        let placed = specimen.boxed_clone();
        let frame = Isometry3::from_parts(
            Translation3::new(CLAMP_XY_M[0], CLAMP_XY_M[1], EGG_CENTRE_Z_M + top),
            UnitQuaternion::identity(),
        );
        let parts = LoopParts::new(&scenario.drilling, frame)?;

        let hard = HardLayerLaw::of(scenario, &params);
        let soft = SoftLayerLaw::of(scenario, &params);
        let half_width = sim.band_half_width_mm * 1e-3;
        let band = Band::new(
            BandParams {
                voxel_m: sim.voxel_um * 1e-6,
                inner_radius_m: radius - half_width,
                outer_radius_m: radius + half_width,
                removal_m2_per_n: hard.removal_m2_per_n,
                suture_removal_m2_per_n: hard.suture_removal_m2_per_n,
                contact_stiffness_n_per_m3: sim.contact_stiffness_n_per_mm3 * 1e9,
                membrane: soft.law,
            },
            {
                // Columns come row by row: the last surface height is a good first guess.
                let mut last = None;
                move |x, y| {
                    let column = specimen.column_near(x, y, last);
                    last = column.map(|c| c.outer_z);
                    column
                }
            },
        )?;

        // Bring the burr to the start of the path (the paper's operator did this by hand).
        let q0 = parts.start_pose()?;
        let period_s = parts.planner.params().period_s;
        let substeps = (sim.substep_hz / scenario.drilling.planner.control_hz)
            .round()
            .max(1.0) as u32;
        let chain = parts.chain().clone();
        let joint_names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
        let mut scene = Scene::new(
            CVR038_URDF,
            &joint_names,
            &q0,
            period_s / substeps as f64,
            ServoParams {
                stiffness_per_s2: sim.servo_stiffness_per_s2,
                damping_per_s: sim.servo_damping_per_s,
                integral_per_s: sim.servo_integral_per_s,
            },
            &Fixtures {
                clamp_xy_m: CLAMP_XY_M,
                egg_centre_z_m: EGG_CENTRE_Z_M,
                egg_half_m: placed.collider_half_m(),
            },
        )?;
        // A real arm has settled before drilling starts.
        scene.settle(2.0);
        let circle = parts.planner.circle();
        let angles = (0..circle.len()).map(|i| circle.angle(i)).collect();
        let burr_radius_m = sim.burr_radius_mm * 1e-3;
        let fs = &sim.force_sensor;
        let drill = DrillParams {
            burr_radius_m,
            spindle_rad_per_s: sim.spindle_rpm * TAU / 60.0,
            cutting_force_ratio: sim.cutting_force_ratio,
            tool_length_m: fs.tool_length_mm * 1e-3,
            handpiece_mass_kg: fs.handpiece_mass_g * 1e-3,
            handpiece_com_m: fs.handpiece_com_mm * 1e-3,
            shell_thickness_m: placed.hard_layer_thickness_m(),
        };
        let compliance = Compliance::new(
            sim.arm_stiffness_n_per_mm * 1e3,
            ShellFlex {
                modulus_pa: hard.modulus_pa,
                poisson: hard.poisson,
                curvature_radius_m: placed.curvature_radius_m(),
                burr_radius_m,
            },
        );
        let envelope = Envelope::new(
            chain.clone(),
            frame,
            radius + DEFAULT_WORKSPACE_MARGIN_M,
            DEFAULT_CLEARANCE_M,
            depth_limit_m(placed.as_ref(), radius, half_width, burr_radius_m),
        );
        let mut platform = SimPlatform::new(
            scene,
            chain,
            band,
            frame,
            radius,
            angles,
            drill,
            compliance,
            substeps,
            soft.limits,
            envelope,
            period_s,
        );
        let substep_s = period_s / substeps as f64;
        // A stream of its own, so that the sensor changes nothing else in the trial.
        let sensor_seed = streams.rng(Purpose::SensorNoise).random();
        platform.attach_force_sensor(ForceSensor::new(
            SensorSpec::of(fs),
            substep_s,
            (sim.substep_hz / fs.sample_hz).round().max(1.0) as u32,
            sensor_seed,
        ));
        Ok(Self {
            streams,
            specimen: params,
            placement,
            placed,
            camera: scenario.drilling.camera.clone(),
            platform,
            parts,
            judge: Judge {
                residual_limit_m: sim.residual_shell_um * 1e-6,
            },
            burr_radius_m: sim.burr_radius_mm * 1e-3,
            force_estimator: None,
        })
    }

    /// The specimen as placed, in the drilling frame.
    pub fn placed_specimen(&self) -> &dyn Specimen {
        self.placed.as_ref()
    }

    /// Gives the platform the scenario's camera, looking down at the drilling frame's origin.
    /// The look is drawn from the trial seed when the scenario asks for it.
    pub fn attach_camera(&mut self) -> Result<(), RenderError> {
        let c = &self.camera;
        let model = c.model_in_drilling_frame().ok_or_else(|| {
            RenderError::Device("the camera looks along the image's down direction".into())
        })?;
        // Streams of their own, so that adding a camera changes nothing else in the trial.
        let mut rng = self.streams.rng(Purpose::Look);
        let look = match (&self.specimen, c.random_look) {
            (SpecimenParams::Egg(_), true) => Look::random(&mut rng),
            (SpecimenParams::Egg(_), false) => Look::nominal(),
            (SpecimenParams::Skull(_), true) => Look::random_skull(&mut rng),
            (SpecimenParams::Skull(_), false) => Look::mouse_skull(),
        };
        let specimen = self.placed.as_ref();
        let sutures = |x, y| specimen.column(x, y).is_some_and(|c| c.suture);
        let renderer = Renderer::new(
            model,
            |x, y| specimen.surface(x, y),
            specimen
                .has_sutures()
                .then_some(&sutures as &dyn Fn(f64, f64) -> bool),
            self.platform.band(),
            DrillShape::cvr038(self.burr_radius_m),
            look,
        )?;
        let noise_seed = self.streams.rng(Purpose::CameraNoise).random();
        self.platform
            .attach_camera(SimCamera::new(renderer, c.blur_px, c.noise_std, noise_seed));
        Ok(())
    }

    /// The platform, to record from it.
    pub fn platform_mut(&mut self) -> &mut SimPlatform {
        &mut self.platform
    }

    /// The drawn specimen.
    pub fn specimen(&self) -> &SpecimenParams {
        &self.specimen
    }

    /// Where the specimen lies under the circle.
    pub fn placement(&self) -> &Placement {
        &self.placement
    }

    /// The platform (its band, for drawing).
    pub fn platform(&self) -> &SimPlatform {
        &self.platform
    }

    /// The drilling frame in the arm's base frame.
    pub fn drilling_frame(&self) -> Isometry3<f64> {
        self.parts.drilling_frame
    }

    /// The loop's parts and the platform, for driving the platform tick by tick (benches,
    /// tools).
    pub fn into_parts(self) -> (LoopParts, SimPlatform) {
        (self.parts, self.platform)
    }

    /// Runs the trial to its end and judges it.
    pub fn run(
        self,
        estimator_name: &str,
        estimator: &mut dyn CompletionEstimator,
        observers: Vec<&mut dyn Observer>,
    ) -> (TrialReport, SimPlatform) {
        self.run_watching(estimator_name, estimator, observers, |_| {})
    }

    /// [`run`](Self::run), showing `watch` the platform after every tick (to record its band,
    /// say); `watch` only reads, so the trial is the same with or without it.
    pub fn run_watching(
        mut self,
        estimator_name: &str,
        estimator: &mut dyn CompletionEstimator,
        observers: Vec<&mut dyn Observer>,
        watch: impl FnMut(&SimPlatform),
    ) -> (TrialReport, SimPlatform) {
        let started = Instant::now();
        let mut force = self.force_estimator.take();
        let mut session = DrillingSession::new(self.parts, estimator);
        if let Some(force) = force.as_deref_mut() {
            session = session.with_force_estimator(force);
        }
        for observer in observers {
            session = session.observe_with(observer);
        }
        let report = session.run_watching(&mut self.platform, watch);
        let platform = self.platform;
        let band = platform.band();
        let verdict = self.judge.judge(
            &report.end,
            report.drilling_time_s,
            band,
            platform.rupture(),
        );
        let stats = platform.stats();
        let (egg, skull) = self.specimen.report(&self.placement, self.placed.as_ref());
        let trial = TrialReport {
            seed: self.streams.trial_seed(),
            estimator: estimator_name.to_owned(),
            outcome: verdict.outcome,
            cause: verdict.cause,
            detail: verdict.detail,
            drilling_time_s: report.drilling_time_s,
            wall_time_s: started.elapsed().as_secs_f64(),
            max_membrane_penetration_um: stats.max_penetration_m * 1e6,
            max_force_mn: stats.max_force_n * 1e3,
            max_tracking_error_um: report.max_tracking_error_m * 1e6,
            max_servo_error_um: stats.max_servo_error_m * 1e6,
            max_residual_shell_um: verdict.max_residual_shell_m * 1e6,
            completed_points: report
                .completion
                .iter()
                .filter(|&&c| c >= REPORTED_COMPLETION)
                .count(),
            removed_volume_mm3: band.removed_volume_m3() * 1e9,
            rupture: platform.rupture().copied(),
            egg,
            skull,
            force: Some(ForceSummary {
                breakthroughs_detected: report.breakthroughs_s.len() as u32,
                ..stats.force
            }),
            held: HeldTruth::of(&report.held_truth),
            pass_windows: report.pass_windows,
        };
        (trial, platform)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skull::SkullParams;

    #[test]
    fn the_hard_layer_is_the_shell_of_sim_or_the_bone_of_skull() {
        let scenario = SimScenario::paper();
        let egg = HardLayerLaw::of(&scenario, &SpecimenParams::Egg(EggParams::nominal()));
        let sim = &scenario.sim;
        assert_eq!(egg.removal_m2_per_n, sim.removal_mm3_per_n_m * 1e-9);
        assert_eq!(egg.suture_removal_m2_per_n, egg.removal_m2_per_n);
        assert_eq!(egg.modulus_pa, sim.shell_modulus_gpa * 1e9);
        let skull = HardLayerLaw::of(&scenario, &SpecimenParams::Skull(SkullParams::nominal()));
        let s = scenario.skull_config();
        let bone = egg.removal_m2_per_n * s.bone_removal_vs_shell;
        assert!((skull.removal_m2_per_n - bone).abs() <= 1e-12 * bone);
        assert!(
            (skull.suture_removal_m2_per_n - bone * s.suture_removal_vs_bone).abs() <= 1e-12 * bone
        );
        assert_eq!(skull.modulus_pa, s.bone_modulus_gpa * 1e9);
        assert_eq!(skull.poisson, s.bone_poisson);
    }

    #[test]
    fn the_soft_layer_is_the_membrane_of_sim_or_the_dura_of_skull() {
        let mut scenario = SimScenario::paper();
        let egg = SpecimenParams::Egg(EggParams::nominal());
        let skull = SpecimenParams::Skull(SkullParams::nominal());
        scenario.sim.membrane_wear_um_per_mpa_m = 50.0;
        scenario.sim.membrane_penetration_limit = 0.2;
        scenario.skull = Some(crate::settings::SkullConfig {
            dura_modulus_mpa: 4.0,
            dura_wear_um_per_mpa_m: 150.0,
            dura_penetration_limit: 0.6,
            dura_wear_limit: 0.25,
            ..Default::default()
        });
        let membrane = SoftLayerLaw::of(&scenario, &egg);
        assert_eq!(membrane.law, MembraneLaw::of(&scenario.sim));
        assert_eq!(membrane.law.wear_per_pa, 50.0e-12);
        assert_eq!(membrane.limits.penetration_fraction, 0.2);
        assert_eq!(
            membrane.limits.wear_fraction,
            scenario.sim.membrane_wear_limit
        );
        let dura = SoftLayerLaw::of(&scenario, &skull);
        assert_eq!(dura.law.modulus_pa, 4.0e6);
        assert!((dura.law.wear_per_pa - 150.0e-12).abs() < 1e-24);
        // The gap is the arm's (run-out, servo error), the same over either tissue.
        assert_eq!(dura.law.gap_m, membrane.law.gap_m);
        assert_eq!(
            (dura.limits.penetration_fraction, dura.limits.wear_fraction),
            (0.6, 0.25)
        );
    }
}
