//! One simulated trial from a scenario and a seed: draw the egg, build the scene and the band,
//! run the closed loop, judge the result.

use std::f64::consts::TAU;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use trepan_core::control::{ControlError, Controller, ToolGoal};
use trepan_core::kinematics::{CVR038_URDF, SerialChain, poses};
use trepan_core::outcome::{Cause, Outcome};
use trepan_core::planner::{Planner, PlannerError};
use trepan_core::scenario::{CameraConfig, Scenario};
use trepan_core::session::{
    CompletionEstimator, DrillingSession, Observer, SessionEnd, SessionTiming, reach,
};

use crate::band::{Band, BandError, BandParams};
use crate::egg::{Egg, EggParams};
use crate::platform::{MembraneLimits, Rupture, SimCamera, SimPlatform};
use crate::render::{DrillShape, Look, RenderError, Renderer};
use crate::scene::{Fixtures, Scene, SceneError, ServoParams};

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

/// Where the clamp holds the egg: under the drill at the arm's home pose, world frame.
pub const CLAMP_XY_M: [f64; 2] = [0.2262, -0.0445];
/// Height of the egg's centre in the clamp: a nominal 57 mm egg tops out at 58 mm.
pub const EGG_CENTRE_Z_M: f64 = 0.0295;

/// Why a trial could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrialError {
    /// Planner parameters.
    #[error("planner: {0}")]
    Planner(#[from] PlannerError),
    /// Controller parameters.
    #[error("controller: {0}")]
    Controller(#[from] ControlError),
    /// The band.
    #[error(transparent)]
    Band(#[from] BandError),
    /// The rapier scene.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The egg does not lie under the circle.
    #[error("the drawn egg does not lie under the whole circle (radius {radius_mm} mm)")]
    EggMissesCircle {
        /// Circle radius.
        radius_mm: f64,
    },
    /// The arm cannot reach the start of the path.
    #[error("the arm cannot reach the start of the path ({error_um:.1} µm short)")]
    Unreachable {
        /// Remaining error.
        error_um: f64,
    },
}

/// The drawn egg in the units of the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EggReport {
    /// Length, mm.
    pub length_mm: f64,
    /// Breadth, mm.
    pub breadth_mm: f64,
    /// Asymmetry.
    pub asymmetry: f64,
    /// Offset, mm.
    pub offset_x_mm: f64,
    /// Offset, mm.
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
}

impl From<&EggParams> for EggReport {
    fn from(p: &EggParams) -> Self {
        Self {
            length_mm: p.length_m * 1e3,
            breadth_mm: p.breadth_m * 1e3,
            asymmetry: p.asymmetry,
            offset_x_mm: p.offset_x_m * 1e3,
            offset_y_mm: p.offset_y_m * 1e3,
            tilt_x_deg: p.tilt_x_rad.to_degrees(),
            tilt_y_deg: p.tilt_y_rad.to_degrees(),
            tilt_deg: p.tilt_rad().to_degrees(),
            shell_thickness_mm: p.shell_thickness_m * 1e3,
            membrane_thickness_mm: p.membrane_thickness_m * 1e3,
        }
    }
}

/// Everything a trial produced, as written to results files.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// The egg drawn.
    pub egg: EggReport,
}

/// A trial, set up and ready to run.
pub struct Trial {
    seed: u64,
    egg: EggParams,
    /// The egg placed in the drilling frame, for the camera.
    placed_egg: Egg,
    camera: CameraConfig,
    platform: SimPlatform,
    planner: Planner,
    controller: Controller,
    timing: SessionTiming,
    residual_limit_m: f64,
    stop_completion: f64,
    burr_radius_m: f64,
}

impl Trial {
    /// Draws the egg of `seed` and builds the scene, the band and the loop.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self, TrialError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let egg_params = EggParams::draw(&scenario.egg, &mut rng);
        Self::with_egg(scenario, seed, egg_params)
    }

    /// Builds a trial around a given egg.
    pub fn with_egg(
        scenario: &Scenario,
        seed: u64,
        egg_params: EggParams,
    ) -> Result<Self, TrialError> {
        let sim = &scenario.sim;
        let params = scenario.planner.params()?;
        let chain = SerialChain::cvr038();
        let controller =
            Controller::new(chain.clone(), scenario.controller.clone(), params.period_s)?;
        let planner = Planner::new(params, scenario.planner.start_z_m())?;
        let radius = params.radius_m;

        // The egg in clamp coordinates (origin on the clamp axis at the egg centre's height).
        let mut egg = Egg::new(egg_params);
        // The drilling frame sits one burr radius above the highest point of the shell along
        // the circle: the planner's z is the burr centre, so at z = start_height the burr's
        // bottom clears the shell by start_height everywhere and touches the highest point
        // first (the paper: all points start at one height).
        let top = (0..720)
            .map(|k| {
                let a = TAU * k as f64 / 720.0;
                egg.surface(radius * a.cos(), radius * a.sin())
                    .map(|(z, _)| z)
            })
            .try_fold(f64::NEG_INFINITY, |m, z| z.map(|z| m.max(z)))
            .ok_or(TrialError::EggMissesCircle {
                radius_mm: radius * 1e3,
            })?
            + sim.burr_radius_mm * 1e-3;
        egg.lift(-top);
        let placed_egg = egg.clone();
        let frame = Isometry3::from_parts(
            Translation3::new(CLAMP_XY_M[0], CLAMP_XY_M[1], EGG_CENTRE_Z_M + top),
            UnitQuaternion::identity(),
        );

        let half_width = sim.band_half_width_mm * 1e-3;
        let band = Band::new(
            BandParams {
                voxel_m: sim.voxel_um * 1e-6,
                inner_radius_m: radius - half_width,
                outer_radius_m: radius + half_width,
                removal_rate_per_s: sim.removal_rate_per_s,
                contact_stiffness_n_per_m3: sim.contact_stiffness_n_per_mm3 * 1e9,
            },
            {
                // Columns come row by row: the last surface height is a good first guess.
                let mut last = None;
                move |x, y| {
                    let column = egg.column_near(x, y, last);
                    last = column.map(|c| c.outer_z);
                    column
                }
            },
        )?;

        // Bring the burr to the start of the path (the paper's operator did this by hand).
        let first = ToolGoal::from_target(&frame, &planner.target());
        let home = poses::radians(poses::HOME_DEG);
        let (q0, error) = reach(&controller, &home, first.position_m, first.axis, 3000);
        if error > 1e-6 {
            return Err(TrialError::Unreachable {
                error_um: error * 1e6,
            });
        }
        let substeps = (sim.substep_hz / scenario.planner.control_hz)
            .round()
            .max(1.0) as u32;
        let joint_names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
        let mut scene = Scene::new(
            CVR038_URDF,
            &joint_names,
            &q0,
            params.period_s / substeps as f64,
            ServoParams {
                stiffness_per_s2: sim.servo_stiffness_per_s2,
                damping_per_s: sim.servo_damping_per_s,
                integral_per_s: sim.servo_integral_per_s,
            },
            &Fixtures {
                clamp_xy_m: CLAMP_XY_M,
                egg_centre_z_m: EGG_CENTRE_Z_M,
                egg_half_m: [0.5 * egg_params.breadth_m, 0.5 * egg_params.length_m],
            },
        )?;
        // A real arm has settled before drilling starts.
        scene.settle(2.0);
        let angles = (0..params.n_points)
            .map(|i| planner.circle().angle(i))
            .collect();
        let platform = SimPlatform::new(
            scene,
            chain,
            band,
            frame,
            radius,
            angles,
            sim.burr_radius_mm * 1e-3,
            substeps,
            MembraneLimits {
                tolerance_m: sim.membrane_tolerance_um * 1e-6,
                rub_limit_s: sim.rub_limit_s,
            },
        );
        Ok(Self {
            seed,
            egg: egg_params,
            placed_egg,
            camera: scenario.camera.clone(),
            platform,
            planner,
            controller,
            timing: SessionTiming {
                perception_hz: scenario.perception.perception_hz,
                max_time_s: sim.max_time_min * 60.0,
            },
            residual_limit_m: sim.residual_shell_um * 1e-6,
            burr_radius_m: sim.burr_radius_mm * 1e-3,
            stop_completion: scenario.planner.stop_completion,
        })
    }

    /// Gives the platform the scenario's camera, looking down at the drilling frame's origin.
    /// The look is drawn from the trial seed when the scenario asks for it.
    pub fn attach_camera(&mut self) -> Result<(), RenderError> {
        let c = &self.camera;
        let model = c.model_in_drilling_frame().ok_or_else(|| {
            RenderError::Device("the camera looks along the image's down direction".into())
        })?;
        // A stream of its own, so that adding a camera changes nothing else in the trial.
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0xCA3E_7A00_5EED_0001);
        let look = if c.random_look {
            Look::random(&mut rng)
        } else {
            Look::nominal()
        };
        let egg = &self.placed_egg;
        let renderer = Renderer::new(
            model,
            |x, y| egg.surface(x, y),
            self.platform.band(),
            DrillShape::cvr038(self.burr_radius_m),
            look,
        )?;
        let noise_seed = rand::RngExt::random(&mut rng);
        self.platform
            .attach_camera(SimCamera::new(renderer, c.blur_px, c.noise_std, noise_seed));
        Ok(())
    }

    /// The platform, to record from it.
    pub fn platform_mut(&mut self) -> &mut SimPlatform {
        &mut self.platform
    }

    /// The drawn egg.
    pub fn egg(&self) -> &EggParams {
        &self.egg
    }

    /// The platform (its band, for drawing).
    pub fn platform(&self) -> &SimPlatform {
        &self.platform
    }

    /// The loop's parts, for driving the platform tick by tick (benches, tools): the planner,
    /// the controller, the platform and the loop timing.
    pub fn into_parts(self) -> (Planner, Controller, SimPlatform, SessionTiming) {
        (self.planner, self.controller, self.platform, self.timing)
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
        let mut session =
            DrillingSession::new(self.planner, &self.controller, estimator, self.timing);
        for observer in observers {
            session = session.observe_with(observer);
        }
        let report = session.run_watching(&mut self.platform, watch);
        let platform = self.platform;
        let band = platform.band();
        let worst_residual = (0..720)
            .map(|k| band.residual_at_angle(TAU * k as f64 / 720.0))
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, r)| (k as f64 * 0.5, r))
            .unwrap_or((0.0, f64::INFINITY));
        let (outcome, cause, detail) = match (&report.end, platform.rupture()) {
            (_, Some(r)) => (
                Outcome::Failure,
                Some(Cause::MembraneRuptured),
                format!(
                    "membrane ruptured by {} at {:.1}° (x {:.3} mm, y {:.3} mm) after {:.1} s: penetration {:.1} µm, rubbing {:.2} s",
                    match r.kind {
                        crate::platform::RuptureKind::Penetration => "penetration",
                        crate::platform::RuptureKind::Rubbing => "rubbing",
                    },
                    r.angle_deg,
                    r.x_m * 1e3,
                    r.y_m * 1e3,
                    r.time_s,
                    r.penetration_m * 1e6,
                    r.rub_s
                ),
            ),
            (SessionEnd::Error(e), None) | (SessionEnd::Halted(e), None) => {
                (Outcome::Failure, Some(Cause::Error), e.clone())
            }
            (SessionEnd::Timeout, None) => (
                Outcome::Failure,
                Some(Cause::Timeout),
                format!("stop rule not met after {:.0} s", report.drilling_time_s),
            ),
            (SessionEnd::StopRule, None) if worst_residual.1 > self.residual_limit_m => (
                Outcome::Failure,
                Some(Cause::PatchNotRemovable),
                format!(
                    "{:.0} µm of shell left at {:.1}° (limit {:.0} µm)",
                    worst_residual.1 * 1e6,
                    worst_residual.0,
                    self.residual_limit_m * 1e6
                ),
            ),
            (SessionEnd::StopRule, None) => (
                Outcome::Success,
                None,
                format!(
                    "patch free after {:.1} s; at most {:.0} µm of shell left along the circle",
                    report.drilling_time_s,
                    worst_residual.1 * 1e6
                ),
            ),
        };
        let stats = platform.stats();
        let trial = TrialReport {
            seed: self.seed,
            estimator: estimator_name.to_owned(),
            outcome,
            cause,
            detail,
            drilling_time_s: report.drilling_time_s,
            wall_time_s: started.elapsed().as_secs_f64(),
            max_membrane_penetration_um: stats.max_penetration_m * 1e6,
            max_force_mn: stats.max_force_n * 1e3,
            max_tracking_error_um: report.max_tracking_error_m * 1e6,
            max_servo_error_um: stats.max_servo_error_m * 1e6,
            max_residual_shell_um: worst_residual.1 * 1e6,
            completed_points: report
                .completion
                .iter()
                .filter(|&&c| c >= self.stop_completion)
                .count(),
            removed_volume_mm3: band.removed_volume_m3() * 1e9,
            rupture: platform.rupture().copied(),
            egg: EggReport::from(&self.egg),
        };
        (trial, platform)
    }
}
