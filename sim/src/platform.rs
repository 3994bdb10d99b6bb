//! The simulated platform: the rapier arm, the voxel band, the burr's compliance, the
//! membrane's damage model and the force sensor, advanced together in substeps.

use std::f64::consts::TAU;

use crate::settings::STANDARD_GRAVITY;
use nalgebra::{Isometry3, Vector3};
use trepan_core::arm::{Arm, Guarded, VelocityArm};
use trepan_core::envelope::Envelope;
use trepan_core::force::{ForceSummary, Wrench};
use trepan_core::kinematics::SerialChain;
use trepan_core::outcome::{Rupture, RuptureCause, RuptureKind};
use trepan_core::session::{Observation, Platform, PlatformError};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trepan_core::camera::{Camera, CameraError, Frame};

use crate::band::{Band, BurrContact, MembraneContact};
use crate::compliance::Compliance;
use crate::force_sensor::ForceSensor;
use crate::render::{PixelNoise, RenderError, Rendered, Renderer, box_blur};
use crate::scene::Scene;

/// The simulated camera: the renderer and the noise of its sensor.
pub struct SimCamera {
    renderer: Renderer,
    noise: Option<PixelNoise>,
    blur_px: u32,
    rng: ChaCha8Rng,
}

impl SimCamera {
    /// A camera rendering with `renderer`, blurring by `blur_px` and adding noise of
    /// `noise_std` (fraction of full scale) drawn from `seed`.
    pub fn new(renderer: Renderer, blur_px: u32, noise_std: f64, seed: u64) -> Self {
        Self {
            renderer,
            noise: PixelNoise::new(noise_std),
            blur_px,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The adapter it renders with.
    pub fn adapter(&self) -> &str {
        self.renderer.adapter()
    }
}

/// Where recorded frames go, with the exact completion at the planner's points.
pub type FrameSink = Box<dyn FnMut(Rendered, &[f64]) -> Result<(), String>>;

struct Recording {
    every_s: f64,
    next_s: f64,
    sink: FrameSink,
}

/// Limits of the membrane's damage model, as shares of its thickness where the burr is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MembraneLimits {
    /// It tears when pressed deeper than this share of its thickness below its top.
    pub penetration_fraction: f64,
    /// It wears through when this share of its thickness is worn away.
    pub wear_fraction: f64,
}

impl MembraneLimits {
    /// Whether a contact broke the membrane, and how (penetration decides first).
    pub fn rupture(&self, contact: &BurrContact) -> Option<(RuptureKind, MembraneContact)> {
        if let Some(d) = contact.deepest_membrane
            && d.penetration_m > self.penetration_fraction * d.thickness_m
        {
            return Some((RuptureKind::Penetration, d));
        }
        if let Some(w) = contact.most_worn
            && w.wear_m >= self.wear_fraction * w.thickness_m
        {
            return Some((RuptureKind::Rubbing, w));
        }
        None
    }
}

/// The drill as the material sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrillParams {
    /// The round burr's radius, metres.
    pub burr_radius_m: f64,
    /// Spindle speed, rad/s.
    pub spindle_rad_per_s: f64,
    /// Cutting (tangential) force per normal force.
    pub cutting_force_ratio: f64,
    /// From the sensor to the burr centre along the drill axis, metres.
    pub tool_length_m: f64,
    /// The handpiece's mass, kg.
    pub handpiece_mass_kg: f64,
    /// From the sensor to the handpiece's centre of mass, metres.
    pub handpiece_com_m: f64,
    /// Mean shell thickness around the groove, metres (for the shell's stiffness).
    pub shell_thickness_m: f64,
}

/// Running figures of a trial.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactStats {
    /// Deepest reach below the membrane's top, metres.
    pub max_penetration_m: f64,
    /// Largest normal contact force, newtons.
    pub max_force_n: f64,
    /// The last substep's contact.
    pub last: BurrContact,
    /// The last substep's cutting force on the burr, drilling frame, newtons.
    pub last_cutting_n: Vector3<f64>,
    /// Largest distance between the simulated arm's burr and where an ideal arm following the
    /// same commands would have it, metres.
    pub max_servo_error_m: f64,
    /// The force figures for the report.
    pub force: ForceSummary,
}

/// The simulated arm, egg and band.
pub struct SimPlatform {
    scene: Scene,
    /// The arm as the loop sees it: the measured joints of the rapier multibody and the command
    /// applied during the next tick, under the same safety envelope as the real arm.
    arm: Guarded<VelocityArm>,
    chain: SerialChain,
    band: Band,
    frame: Isometry3<f64>,
    radius_m: f64,
    angles: Vec<f64>,
    completion_half_width_m: f64,
    drill: DrillParams,
    compliance: Compliance,
    substeps: u32,
    limits: MembraneLimits,
    time_s: f64,
    rupture: Option<Rupture>,
    stats: ContactStats,
    sensor: Option<ForceSensor>,
    first_sensed: Option<Vector3<f64>>,
    camera: Option<SimCamera>,
    frames_in_observations: bool,
    recording: Option<Recording>,
}

impl SimPlatform {
    /// Assembles a platform. `frame` is the drilling frame in the arm's base frame; the band
    /// lives in drilling-frame coordinates; `angles` are the planner's point angles on a circle
    /// of `radius_m`; every command, held for the control period `period_s`, is checked against
    /// `envelope`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scene: Scene,
        chain: SerialChain,
        band: Band,
        frame: Isometry3<f64>,
        radius_m: f64,
        angles: Vec<f64>,
        drill: DrillParams,
        compliance: Compliance,
        substeps: u32,
        limits: MembraneLimits,
        envelope: Envelope,
        period_s: f64,
    ) -> Self {
        let arm = VelocityArm::new(scene.joint_positions(), &chain.velocity_limits());
        Self {
            arm: Guarded::new(arm, envelope, period_s),
            scene,
            chain,
            band,
            frame,
            radius_m,
            angles,
            // Across the groove, the oracle reads the deepest cut within a fifth of the burr
            // radius of the circle: where the burr's bottom passes.
            completion_half_width_m: 0.2 * drill.burr_radius_m,
            drill,
            compliance,
            substeps,
            limits,
            time_s: 0.0,
            rupture: None,
            stats: ContactStats::default(),
            sensor: None,
            first_sensed: None,
            camera: None,
            frames_in_observations: false,
            recording: None,
        }
    }

    /// Mounts a force/torque sensor between the flange and the handpiece; its samples go into
    /// every observation.
    pub fn attach_force_sensor(&mut self, sensor: ForceSensor) {
        self.sensor = Some(sensor);
    }

    /// The arm under its safety envelope (and what the envelope refused, if anything).
    pub fn guarded_arm(&self) -> &Guarded<VelocityArm> {
        &self.arm
    }

    /// How far above its command the burr is now (the compliance), metres.
    pub fn lag_m(&self) -> f64 {
        self.compliance.lag_m()
    }

    /// Gives the platform a camera.
    pub fn attach_camera(&mut self, camera: SimCamera) {
        self.camera = Some(camera);
    }

    /// The camera, if attached.
    pub fn camera(&self) -> Option<&SimCamera> {
        self.camera.as_ref()
    }

    /// Renders what the camera sees now, with its labels. The frame's camera model is in the
    /// arm's base frame.
    pub fn render(&mut self) -> Result<Rendered, RenderError> {
        let (tip, time_s) = (self.tip_in_frame()?, self.time_s);
        let (renderer, band) = self.synced_renderer()?;
        let mut out = renderer.render(band, &tip, time_s)?;
        self.finish_frame(&mut out.frame);
        Ok(out)
    }

    /// What the camera sees now, without the labels (cheaper; the same image as
    /// [`render`](Self::render) gives).
    pub fn render_image(&mut self) -> Result<Frame, RenderError> {
        let (tip, time_s) = (self.tip_in_frame()?, self.time_s);
        let (renderer, band) = self.synced_renderer()?;
        let mut frame = renderer.render_image(band, &tip, time_s)?;
        self.finish_frame(&mut frame);
        Ok(frame)
    }

    /// The camera's renderer with its copy of the band's completion brought up to date by the
    /// columns changed since the last render, and the band to draw.
    fn synced_renderer(&mut self) -> Result<(&mut Renderer, &Band), RenderError> {
        let camera = self.camera.as_mut().ok_or_else(no_camera)?;
        let changes = self.band.take_changed();
        camera.renderer.sync_completion(&self.band, &changes);
        Ok((&mut camera.renderer, &self.band))
    }

    fn tip_in_frame(&self) -> Result<Isometry3<f64>, RenderError> {
        let tip = self
            .chain
            .forward(self.arm.inner().joints())
            .map_err(|e| RenderError::Pose(e.to_string()))?;
        Ok(self.frame.inverse() * tip)
    }

    /// The camera's defocus and noise, and the pose in the arm's base frame.
    fn finish_frame(&mut self, frame: &mut Frame) {
        let camera = self.camera.as_mut().expect("rendered with a camera");
        box_blur(&mut frame.rgb, frame.width, frame.height, camera.blur_px);
        if let Some(noise) = &mut camera.noise {
            noise.apply(&mut frame.rgb, &mut camera.rng);
        }
        frame.camera.pose = self.frame * frame.camera.pose;
    }

    /// Puts a rendered camera image into every observation (for estimators that read images);
    /// needs a camera ([`attach_camera`](Self::attach_camera)).
    pub fn observe_frames(&mut self, on: bool) {
        self.frames_in_observations = on;
    }

    /// Renders a frame every `every_s` seconds of sim time, from now on, into `sink`.
    pub fn record_every(&mut self, every_s: f64, sink: FrameSink) {
        self.recording = Some(Recording {
            every_s,
            next_s: self.time_s,
            sink,
        });
    }

    fn record_if_due(&mut self) -> Result<(), PlatformError> {
        let due = self
            .recording
            .as_ref()
            .is_some_and(|r| self.time_s + 1e-9 >= r.next_s);
        if !due {
            return Ok(());
        }
        let rendered = self
            .render()
            .map_err(|e| PlatformError::Camera(Box::new(e)))?;
        let points = self.true_completion();
        let recording = self.recording.as_mut().expect("checked above");
        recording.next_s += recording.every_s;
        (recording.sink)(rendered, &points).map_err(PlatformError::Other)
    }

    /// The band.
    pub fn band(&self) -> &Band {
        &self.band
    }

    /// How the membrane broke, if it did.
    pub fn rupture(&self) -> Option<&Rupture> {
        self.rupture.as_ref()
    }

    /// Running contact figures.
    pub fn stats(&self) -> &ContactStats {
        &self.stats
    }

    /// The burr centre in the drilling frame at joint positions `q`.
    fn burr_in_frame(&self, q: &[f64]) -> Result<Vector3<f64>, PlatformError> {
        self.chain
            .tip_in_frame(q, &self.frame)
            .map(|p| p.coords)
            .map_err(|e| PlatformError::Other(e.to_string()))
    }

    /// The exact completion at every planner point.
    pub fn true_completion(&self) -> Vec<f64> {
        self.angles
            .iter()
            .map(|&a| {
                self.band
                    .completion_at_angle(self.radius_m, a, self.completion_half_width_m)
            })
            .collect()
    }

    fn record_membrane(&mut self, contact: &BurrContact) {
        self.stats.max_penetration_m = self.stats.max_penetration_m.max(contact.max_penetration_m);
        let summary = &mut self.stats.force;
        if let Some(w) = contact.most_worn {
            summary.max_membrane_wear_um = summary.max_membrane_wear_um.max(w.wear_m * 1e6);
        }
        if self.rupture.is_some() {
            return;
        }
        let Some((kind, worst)) = self.limits.rupture(contact) else {
            return;
        };
        self.rupture = Some(Rupture {
            kind,
            time_s: self.time_s,
            x_m: worst.x_m,
            y_m: worst.y_m,
            angle_deg: worst.y_m.atan2(worst.x_m).rem_euclid(TAU).to_degrees(),
            penetration_m: worst.penetration_m,
            rub_s: worst.rub_s,
            wear_m: Some(worst.wear_m),
            deepest_press_m: Some(worst.deepest_press_m),
            cause: Some(RuptureCause::of(
                worst.deepest_press_m,
                self.band.params().membrane.gap_m,
            )),
        });
    }

    /// One substep of the burr against the material at joint positions `q`: where the
    /// compliance puts it, what it cuts and presses, the forces, the sensor.
    fn contact_step(&mut self, q: &[f64], dt: f64) -> Result<(), PlatformError> {
        let tip = self
            .chain
            .forward(q)
            .map(|tip| self.frame.inverse() * tip)
            .map_err(|e| PlatformError::Other(e.to_string()))?;
        let axis = tip.rotation * Vector3::z();
        let up = Vector3::z();
        let burr = tip.translation.vector + up * self.compliance.lag_m();
        // The burr's lowest point slides at ω·r·sin(angle between the spin axis and the
        // vertical): a vertical drill would rub with its still pole.
        let sin_lean = axis.cross(&up).norm();
        let d = self.drill;
        let surface_speed = d.spindle_rad_per_s * d.burr_radius_m * sin_lean;
        let contact = self
            .band
            .apply_burr(burr, d.burr_radius_m, dt, surface_speed);
        self.compliance.settle(&contact, d.shell_thickness_m);
        // The spinning burr drags on the material it cuts: a tangential force along the
        // surface's motion, opposite on the burr.
        let normal = contact.force_n;
        let slide = axis.cross(&normal);
        let cutting = if slide.norm() > 0.0 && contact.touches_shell {
            slide.normalize() * d.cutting_force_ratio * normal.norm()
        } else {
            Vector3::zeros()
        };
        let s = &mut self.stats;
        s.max_force_n = s.max_force_n.max(normal.norm());
        s.force.max_thrust_mn = s.force.max_thrust_mn.max(-normal.dot(&axis) * 1e3);
        s.force.max_cutting_mn = s.force.max_cutting_mn.max(cutting.norm() * 1e3);
        s.force.max_lag_um = s.force.max_lag_um.max(self.compliance.lag_m() * 1e6);
        s.force.max_shell_deflection_um = s
            .force
            .max_shell_deflection_um
            .max(self.compliance.shell_deflection_m() * 1e6);
        s.last_cutting_n = cutting;
        if let Some(sensor) = self.sensor.as_mut() {
            // The sensor frame: the tool's axes, its origin on the axis `tool_length` behind
            // the burr centre. The drilling frame's z is the world's vertical.
            let to_sensor = tip.rotation.inverse();
            let burr_in_sensor = Vector3::new(0.0, 0.0, d.tool_length_m);
            let contact_point = burr_in_sensor
                + to_sensor
                    * (-normal.try_normalize(0.0).unwrap_or_else(Vector3::zeros))
                    * d.burr_radius_m;
            let weight =
                to_sensor * Vector3::new(0.0, 0.0, -STANDARD_GRAVITY * d.handpiece_mass_kg);
            let wrench = Wrench::of_force_at(to_sensor * normal, burr_in_sensor)
                .plus(&Wrench::of_force_at(to_sensor * cutting, contact_point))
                .plus(&Wrench::of_force_at(
                    weight,
                    Vector3::new(0.0, 0.0, d.handpiece_com_m),
                ));
            sensor.step(self.time_s, &wrench, true);
            s.force.samples = sensor.produced();
        }
        self.record_membrane(&contact);
        self.stats.last = contact;
        Ok(())
    }
}

impl Platform for SimPlatform {
    fn observe(&mut self) -> Result<Observation, PlatformError> {
        self.record_if_due()?;
        let frame = if self.frames_in_observations {
            let frame = self
                .render_image()
                .map_err(|e| PlatformError::Camera(Box::new(e)))?;
            Some(frame)
        } else {
            None
        };
        let force = self
            .sensor
            .as_mut()
            .map(ForceSensor::take)
            .unwrap_or_default();
        for sample in &force {
            let sensed = sample.wrench.force();
            let first = *self.first_sensed.get_or_insert(sensed);
            let change = &mut self.stats.force.max_sensed_change_mn;
            *change = change.max((sensed - first).norm() * 1e3);
        }
        Ok(Observation {
            time_s: self.time_s,
            frame,
            drilling_frame: self.frame,
            force,
        })
    }

    fn tick(&mut self, period_s: f64) -> Result<(), PlatformError> {
        let dt = period_s / self.substeps as f64;
        let u = self.arm.inner().velocity().to_vec();
        for _ in 0..self.substeps {
            self.scene.step(&u);
            self.time_s += dt;
            let q = self.scene.joint_positions().to_vec();
            if q.iter().any(|x| !x.is_finite()) {
                return Err(PlatformError::Other(
                    "physics produced non-finite joint positions".into(),
                ));
            }
            self.contact_step(&q, dt)?;
            self.arm.inner_mut().set_joint_positions(&q);
        }
        let ideal = self.burr_in_frame(self.scene.servo_targets())?;
        let actual = self.burr_in_frame(self.arm.inner().joints())?;
        self.stats.max_servo_error_m = self.stats.max_servo_error_m.max((ideal - actual).norm());
        Ok(())
    }

    fn arm(&mut self) -> &mut dyn Arm {
        &mut self.arm
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn halted(&self) -> Option<String> {
        self.rupture.map(|r| {
            format!(
                "membrane ruptured by {:?} at {:.1}° after {:.1} s",
                r.kind, r.angle_deg, r.time_s
            )
        })
    }

    fn truth(&self) -> Option<Vec<f64>> {
        Some(self.true_completion())
    }
}

fn no_camera() -> RenderError {
    RenderError::NoCamera
}

impl Camera for SimPlatform {
    fn capture(&mut self) -> Result<Frame, CameraError> {
        self.render_image().map_err(|e| match e {
            e @ (RenderError::NoAdapter(_) | RenderError::NoCamera) => {
                CameraError::Unavailable(e.to_string())
            }
            other => CameraError::Capture(other.to_string()),
        })
    }
}
