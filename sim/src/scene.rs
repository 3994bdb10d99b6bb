//! The rapier scene: table, clamp, egg and the CVR038 loaded from its URDF as a multibody whose
//! joint motors track the commanded joint velocities under gravity.
//!
//! rapier works in f32 and metres here; nothing sub-millimetre lives in it. The drill–shell
//! interaction is the voxel band's own (f64, drilling-frame coordinates), so rapier carries
//! only the arm's dynamics; the arm's colliders touch nothing (their contacts with the egg
//! would stop the burr instead of letting the material law decide).

use std::path::Path;

use crate::settings::STANDARD_GRAVITY;
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

/// Why the scene could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// rapier3d-urdf refused the URDF.
    #[error("cannot load the arm's URDF into rapier: {0}")]
    Urdf(String),
    /// A joint of the kinematic chain is missing from the multibody.
    #[error("joint {0:?} is not in the rapier multibody")]
    MissingJoint(String),
}

/// Servo model of each joint: a stiff implicit spring-damper toward the integrated command,
/// with the commanded velocity fed forward and integral action on the position error (the real
/// arm in slave mode likewise tracks position targets, without a steady sag under gravity).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoParams {
    /// Stiffness per effective inertia, 1/s².
    pub stiffness_per_s2: f64,
    /// Damping per effective inertia, 1/s.
    pub damping_per_s: f64,
    /// Integral gain: the position error is integrated into the spring's target at this rate.
    pub integral_per_s: f64,
}

/// Static geometry around the arm, world frame (the arm's base), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixtures {
    /// Where the clamp's axis meets the table.
    pub clamp_xy_m: [f64; 2],
    /// Height of the egg's centre in the clamp.
    pub egg_centre_z_m: f64,
    /// The egg's semi-axes for its (decorative) collider: breadth/2, length/2.
    pub egg_half_m: [f64; 2],
}

/// The physics world with the arm.
pub struct Scene {
    gravity: Vector,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    /// The multibody joint of each chain joint, in chain order.
    joints: Vec<MultibodyJointHandle>,
    /// Joint positions after the last step, chain order.
    q: Vec<f64>,
    /// Integrated position targets of the joint servos.
    targets: Vec<f64>,
    /// The servos' integral terms, radians.
    integral: Vec<f64>,
    servo: ServoParams,
}

impl Scene {
    /// Builds the scene with the arm at joint positions `q0` (chain order, radians).
    pub fn new(
        urdf: &str,
        joint_names: &[&str],
        q0: &[f64],
        substep_s: f64,
        servo: ServoParams,
        fixtures: &Fixtures,
    ) -> Result<Self, SceneError> {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let options = UrdfLoaderOptions {
            make_roots_fixed: true,
            // Keep one rapier joint per URDF joint so indices match.
            squeeze_empty_fixed_links: false,
            // No arm colliders: they would meet nothing (see above) and cost broad-phase work;
            // masses come from the URDF's inertials.
            create_colliders_from_collision_shapes: false,
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..Default::default()
        };
        let (robot, description) = UrdfRobot::from_str(urdf, options, Path::new("."))
            .map_err(|e| SceneError::Urdf(format!("{e:#}")))?;
        let handles = robot.insert_using_multibody_joints(
            &mut bodies,
            &mut colliders,
            &mut multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let joints = joint_names
            .iter()
            .map(|name| {
                description
                    .joints
                    .iter()
                    .position(|j| j.name == *name)
                    .and_then(|k| handles.joints.get(k))
                    .and_then(|h| h.joint)
                    .ok_or_else(|| SceneError::MissingJoint(name.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;

        // Fixtures: a table, the clamp's post and the egg, all fixed; they meet nothing.
        let [cx, cy] = fixtures.clamp_xy_m.map(|v| v as f32);
        let table = bodies.insert(RigidBodyBuilder::fixed());
        let none = InteractionGroups::none();
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(0.4, 0.4, 0.01)
                .translation(Vector::new(0.1, 0.0, -0.01))
                .collision_groups(none),
            table,
            &mut bodies,
        );
        let egg_z = fixtures.egg_centre_z_m as f32;
        colliders.insert_with_parent(
            ColliderBuilder::cylinder(0.5 * egg_z, 0.012)
                .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
                .translation(Vector::new(cx, cy, 0.5 * egg_z))
                .collision_groups(none),
            table,
            &mut bodies,
        );
        let [b, l] = fixtures.egg_half_m.map(|v| v as f32);
        colliders.insert_with_parent(
            ColliderBuilder::capsule_z((l - b).max(0.0), b)
                .translation(Vector::new(cx, cy, egg_z))
                .collision_groups(none),
            table,
            &mut bodies,
        );

        let params = IntegrationParameters {
            dt: substep_s as f32,
            // One solver pass per step: the physics step already is the substep (≥ 240 Hz), the
            // servos are implicit, and rapier rebuilds the multibody mass matrix every pass.
            num_solver_iterations: 1,
            ..Default::default()
        };
        let mut scene = Self {
            gravity: Vector::new(0.0, 0.0, -STANDARD_GRAVITY as Real),
            params,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints,
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            joints,
            q: q0.to_vec(),
            targets: q0.to_vec(),
            integral: vec![0.0; q0.len()],
            servo,
        };
        scene.set_joint_positions(q0);
        scene.drive(&vec![0.0; q0.len()]);
        Ok(scene)
    }

    /// Holds the arm still for `seconds` so the servos' integral terms take up gravity, as a
    /// real arm has settled before drilling starts.
    pub fn settle(&mut self, seconds: f64) {
        let zero = vec![0.0; self.joints.len()];
        let steps = (seconds / self.params.dt as f64).ceil() as usize;
        for _ in 0..steps {
            self.step(&zero);
        }
    }

    /// Puts the arm at `q` at rest (before the trial starts).
    fn set_joint_positions(&mut self, q: &[f64]) {
        let ids: Vec<usize> = self
            .joints
            .iter()
            .filter_map(|&h| self.multibody_joints.get(h).map(|(_, id)| id))
            .collect();
        let Some((multibody, _)) = self.multibody_joints.get_mut(self.joints[0]) else {
            return;
        };
        // The root's free coordinates disappear at the first forward kinematics.
        multibody.forward_kinematics(&self.bodies, true);
        let mut displacement = vec![0.0; multibody.ndofs()];
        for (&id, &qi) in ids.iter().zip(q) {
            if let Some(link) = multibody.link(id) {
                displacement[link.assembly_id()] = qi as Real - link.joint().coords()[3];
            }
        }
        multibody.apply_displacements(&displacement);
        multibody.forward_kinematics(&self.bodies, true);
        multibody.update_rigid_bodies(&mut self.bodies, true);
        self.targets = q.to_vec();
        self.q = self.read_joint_positions();
    }

    /// Sets every servo to the current target (plus its integral term) with velocity `u` fed
    /// forward.
    fn drive(&mut self, u: &[f64]) {
        let ServoParams {
            stiffness_per_s2: k,
            damping_per_s: c,
            ..
        } = self.servo;
        for (((&handle, &target), &integral), &velocity) in self
            .joints
            .iter()
            .zip(&self.targets)
            .zip(&self.integral)
            .zip(u)
        {
            let target = target + integral;
            if let Some((multibody, id)) = self.multibody_joints.get_mut(handle)
                && let Some(link) = multibody.link_mut(id)
            {
                link.joint.data.set_motor(
                    JointAxis::AngX,
                    target as Real,
                    velocity as Real,
                    k as Real,
                    c as Real,
                );
            }
        }
    }

    /// One physics step of `dt` (the substep) with joint velocity command `u`.
    pub fn step(&mut self, u: &[f64]) {
        let dt = self.params.dt as f64;
        let ki = self.servo.integral_per_s;
        for (((target, integral), &velocity), &qi) in self
            .targets
            .iter_mut()
            .zip(&mut self.integral)
            .zip(u)
            .zip(&self.q)
        {
            *integral += ki * (*target - qi) * dt;
            *target += velocity * dt;
        }
        self.drive(u);
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
        self.q = self.read_joint_positions();
    }

    /// The joint positions after the last step, radians, chain order.
    pub fn joint_positions(&self) -> &[f64] {
        &self.q
    }

    /// Reads the joint positions back from the multibody.
    fn read_joint_positions(&self) -> Vec<f64> {
        self.joints
            .iter()
            .map(|&handle| {
                self.multibody_joints
                    .get(handle)
                    .and_then(|(multibody, id)| multibody.link(id))
                    .map_or(f64::NAN, |link| link.joint().coords()[3] as f64)
            })
            .collect()
    }

    /// The integrated servo targets (what an ideal arm would be at).
    pub fn servo_targets(&self) -> &[f64] {
        &self.targets
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trepan_core::kinematics::{CVR038_URDF, SerialChain, poses};

    fn scene(servo: ServoParams) -> (Scene, SerialChain, Vec<f64>) {
        let chain = SerialChain::cvr038();
        let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
        let q0 = poses::radians(poses::HOME_DEG).to_vec();
        let fixtures = Fixtures {
            clamp_xy_m: [0.2262, -0.0445],
            egg_centre_z_m: 0.0295,
            egg_half_m: [0.0215, 0.0285],
        };
        let scene = Scene::new(CVR038_URDF, &names, &q0, 1.0 / 240.0, servo, &fixtures).unwrap();
        (scene, chain, q0)
    }

    #[test]
    fn servos_hold_the_arm_against_gravity() {
        for (k, c, ki) in [(1e6, 2e3, 0.0), (1e6, 2e3, 50.0)] {
            let (mut s, chain, q0) = scene(ServoParams {
                stiffness_per_s2: k,
                damping_per_s: c,
                integral_per_s: ki,
            });
            assert_eq!(s.joint_positions().len(), 6);
            let start = chain.forward(&q0).unwrap().translation.vector;
            if ki > 0.0 {
                s.settle(2.0);
            }
            let mut worst: f64 = 0.0;
            let mut last = 0.0;
            for _ in 0..480 {
                s.step(&[0.0; 6]);
                let tip = chain
                    .forward(s.joint_positions())
                    .unwrap()
                    .translation
                    .vector;
                last = (tip - start).norm();
                worst = worst.max(last);
            }
            println!(
                "k {k:e} ki {ki}: worst sag {:.2} µm, after 2 s {:.3} µm",
                worst * 1e6,
                last * 1e6
            );
            if ki > 0.0 {
                assert!(worst < 1e-6, "a settled arm holds still: {worst}");
            }
        }
    }
}
