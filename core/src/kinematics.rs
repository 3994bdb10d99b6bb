//! Serial-chain kinematics from a URDF: forward kinematics of every link on the chain, the
//! geometric Jacobian of the tip, and the joint limits.
//!
//! A [`SerialChain`] is the path of joints from a base link to a tip link. Fixed joints fold
//! into the transforms; revolute, continuous and prismatic joints are the degrees of freedom,
//! in order from the base. Everything is in the base link's frame, metres and radians.
//!
//! The chain is written here rather than taken from the `k` crate (openrr/k), which does the
//! same from a URDF: k's newest release, 0.32.0, is built on nalgebra 0.30, so it would compile
//! a second nalgebra beside the workspace's 0.35 whose types do not mix with ours (every pose
//! and Jacobian would be copied across), and it is slower here at both FK and the Jacobian,
//! which agree with ours to the last digit (see docs/experiments/README.md).

use std::path::Path;

use nalgebra::{Isometry3, Matrix6xX, Translation3, Unit, UnitQuaternion, Vector3};

/// The CVR038 (COBOTTA) with the micro drill, as shipped in `assets/cvr038.urdf`.
pub const CVR038_URDF: &str = include_str!("../../assets/cvr038.urdf");

/// The CVR038's base link.
pub const CVR038_BASE: &str = "base_link";
/// The CVR038's flange link.
pub const CVR038_FLANGE: &str = "J6";
/// The link at the centre of the drill's burr.
pub const CVR038_DRILL_TIP: &str = "drill_tip";

/// Why a chain could not be built or evaluated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// The URDF could not be read or parsed.
    #[error("cannot read URDF {origin}: {message}")]
    Urdf {
        /// File or description of the source.
        origin: String,
        /// The parser's message.
        message: String,
    },
    /// A link named by the caller is not in the URDF (or not on the chain).
    #[error("link {link:?} is not {context}")]
    UnknownLink {
        /// The link asked for.
        link: String,
        /// Where it was looked for.
        context: &'static str,
    },
    /// The tip is not below the base in the kinematic tree.
    #[error("no chain of joints leads from {base:?} down to {tip:?}")]
    NoChain {
        /// The base link.
        base: String,
        /// The tip link.
        tip: String,
    },
    /// A joint type the serial chain cannot represent.
    #[error("joint {joint:?} is of type {kind}, which a serial chain does not support")]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A joint's axis is zero or not finite, or its limits are inconsistent.
    #[error("joint {joint:?}: {problem}")]
    BadJoint {
        /// The joint.
        joint: String,
        /// What is wrong.
        problem: String,
    },
    /// A joint vector of the wrong length.
    #[error("expected {expected} joint values, got {got}")]
    WrongDof {
        /// Degrees of freedom of the chain.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis.
    Revolute,
    /// Translation along the axis.
    Prismatic,
}

/// One degree of freedom of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The URDF name.
    pub name: String,
    /// Rotation or translation.
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lowest position (rad or m); −∞ for a continuous joint.
    pub lower: f64,
    /// Highest position.
    pub upper: f64,
    /// Largest speed (rad/s or m/s).
    pub velocity_limit: f64,
}

/// One element of the chain: a fixed transform, then (maybe) a joint's motion, giving the pose
/// of `link` relative to the previous element's link.
#[derive(Debug, Clone, PartialEq)]
struct Step {
    origin: Isometry3<f64>,
    joint: Option<usize>,
    link: String,
}

/// The joints from a base link to a tip link.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialChain {
    base: String,
    steps: Vec<Step>,
    joints: Vec<Joint>,
}

impl SerialChain {
    /// The shipped CVR038 from its base to the drill tip.
    pub fn cvr038() -> Self {
        Self::from_urdf_str(CVR038_URDF, CVR038_BASE, CVR038_DRILL_TIP)
            .expect("the shipped URDF is valid (tested)")
    }

    /// Reads a URDF file and builds the chain from `base` to `tip`.
    pub fn from_urdf_file(path: &Path, base: &str, tip: &str) -> Result<Self, KinematicsError> {
        let text = std::fs::read_to_string(path).map_err(|e| KinematicsError::Urdf {
            origin: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_urdf_text(&text, &path.display().to_string(), base, tip)
    }

    /// Builds the chain from `base` to `tip` of URDF text.
    pub fn from_urdf_str(urdf: &str, base: &str, tip: &str) -> Result<Self, KinematicsError> {
        Self::from_urdf_text(urdf, "(text)", base, tip)
    }

    fn from_urdf_text(
        urdf: &str,
        origin: &str,
        base: &str,
        tip: &str,
    ) -> Result<Self, KinematicsError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| KinematicsError::Urdf {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        Self::from_robot(&robot, base, tip)
    }

    /// Builds the chain from `base` to `tip` of a parsed URDF.
    pub fn from_robot(
        robot: &urdf_rs::Robot,
        base: &str,
        tip: &str,
    ) -> Result<Self, KinematicsError> {
        for link in [base, tip] {
            if !robot.links.iter().any(|l| l.name == link) {
                return Err(KinematicsError::UnknownLink {
                    link: link.to_owned(),
                    context: "in the URDF",
                });
            }
        }
        // Walk up from the tip through each link's parent joint until the base.
        let mut path = Vec::new();
        let mut link = tip;
        while link != base {
            let joint = robot
                .joints
                .iter()
                .find(|j| j.child.link == link)
                .ok_or_else(|| KinematicsError::NoChain {
                    base: base.to_owned(),
                    tip: tip.to_owned(),
                })?;
            path.push(joint);
            link = &joint.parent.link;
            if path.len() > robot.joints.len() {
                return Err(KinematicsError::NoChain {
                    base: base.to_owned(),
                    tip: tip.to_owned(),
                });
            }
        }
        path.reverse();

        let mut steps = Vec::with_capacity(path.len());
        let mut joints = Vec::new();
        for j in path {
            let [x, y, z] = j.origin.xyz.0;
            let [roll, pitch, yaw] = j.origin.rpy.0;
            // URDF rpy: fixed-axis roll about x, then pitch about y, then yaw about z.
            let origin = Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            let bad = |problem: String| KinematicsError::BadJoint {
                joint: j.name.clone(),
                problem,
            };
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    Some(JointKind::Revolute)
                }
                urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
                ref other => {
                    return Err(KinematicsError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            let joint = match kind {
                None => None,
                Some(kind) => {
                    let axis = Vector3::from(j.axis.xyz.0);
                    let axis = Unit::try_new(axis, 1e-12)
                        .filter(|a| a.iter().all(|c| c.is_finite()))
                        .ok_or_else(|| bad(format!("axis {axis:?} is not a direction")))?;
                    let (lower, upper) = if j.joint_type == urdf_rs::JointType::Continuous {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    } else {
                        (j.limit.lower, j.limit.upper)
                    };
                    if lower.is_nan() || upper.is_nan() || lower > upper {
                        return Err(bad(format!("limits [{lower}, {upper}] are not a range")));
                    }
                    let velocity_limit = j.limit.velocity;
                    if !(velocity_limit.is_finite() && velocity_limit > 0.0) {
                        return Err(bad(format!(
                            "velocity limit {velocity_limit} must be finite and > 0"
                        )));
                    }
                    joints.push(Joint {
                        name: j.name.clone(),
                        kind,
                        axis,
                        lower,
                        upper,
                        velocity_limit,
                    });
                    Some(joints.len() - 1)
                }
            };
            steps.push(Step {
                origin,
                joint,
                link: j.child.link.clone(),
            });
        }
        Ok(Self {
            base: base.to_owned(),
            steps,
            joints,
        })
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The joints, from the base.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The base link.
    pub fn base_link(&self) -> &str {
        &self.base
    }

    /// The tip link.
    pub fn tip_link(&self) -> &str {
        self.steps.last().map_or(&self.base, |s| &s.link)
    }

    /// The links on the chain, from the base to the tip.
    pub fn links(&self) -> impl Iterator<Item = &str> {
        std::iter::once(self.base.as_str()).chain(self.steps.iter().map(|s| s.link.as_str()))
    }

    fn check_dof(&self, q: &[f64]) -> Result<(), KinematicsError> {
        if q.len() == self.dof() {
            Ok(())
        } else {
            Err(KinematicsError::WrongDof {
                expected: self.dof(),
                got: q.len(),
            })
        }
    }

    /// The motion of joint `j` at position `qj`.
    fn motion(&self, j: usize, qj: f64) -> Isometry3<f64> {
        let joint = &self.joints[j];
        match joint.kind {
            JointKind::Revolute => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&joint.axis, qj),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                (joint.axis.into_inner() * qj).into(),
                UnitQuaternion::identity(),
            ),
        }
    }

    /// Calls `visit(step, pose of that step's link)` along the chain and returns the tip pose.
    /// `q` must have `dof()` values.
    fn walk<'a>(
        &'a self,
        q: &[f64],
        mut visit: impl FnMut(&'a Step, &Isometry3<f64>),
    ) -> Isometry3<f64> {
        let mut pose = Isometry3::identity();
        for step in &self.steps {
            pose *= step.origin;
            if let Some(j) = step.joint {
                pose *= self.motion(j, q[j]);
            }
            visit(step, &pose);
        }
        pose
    }

    /// Pose of the tip link in the base frame.
    pub fn forward(&self, q: &[f64]) -> Result<Isometry3<f64>, KinematicsError> {
        self.check_dof(q)?;
        Ok(self.walk(q, |_, _| {}))
    }

    /// The tip's origin (the burr centre) in `frame` (a pose in the base frame) at joints `q`.
    pub fn tip_in_frame(
        &self,
        q: &[f64],
        frame: &Isometry3<f64>,
    ) -> Result<nalgebra::Point3<f64>, KinematicsError> {
        let tip = self.forward(q)?;
        Ok(frame.inverse_transform_point(&nalgebra::Point3::from(tip.translation.vector)))
    }

    /// Pose of any link on the chain in the base frame.
    pub fn link_pose(&self, q: &[f64], link: &str) -> Result<Isometry3<f64>, KinematicsError> {
        self.check_dof(q)?;
        if link == self.base {
            return Ok(Isometry3::identity());
        }
        let mut found = None;
        self.walk(q, |step, pose| {
            if step.link == link {
                found = Some(*pose);
            }
        });
        found.ok_or_else(|| KinematicsError::UnknownLink {
            link: link.to_owned(),
            context: "on the chain",
        })
    }

    /// Poses of every link on the chain after the base, in chain order (for drawing the arm).
    pub fn link_poses(&self, q: &[f64]) -> Result<Vec<(&str, Isometry3<f64>)>, KinematicsError> {
        self.check_dof(q)?;
        let mut poses = Vec::with_capacity(self.steps.len());
        self.walk(q, |step, pose| poses.push((step.link.as_str(), *pose)));
        Ok(poses)
    }

    /// Tip pose and the geometric Jacobian of the tip in the base frame: rows 0–2 map joint
    /// velocities to the tip's linear velocity, rows 3–5 to its angular velocity.
    pub fn jacobian(&self, q: &[f64]) -> Result<(Isometry3<f64>, Matrix6xX<f64>), KinematicsError> {
        self.check_dof(q)?;
        // Column j needs the tip position, known only at the end of the walk: park each joint's
        // origin in the linear rows and its world axis in the angular rows, then finish.
        let mut jac = Matrix6xX::zeros(self.dof());
        let tip = self.walk(q, |step, pose| {
            if let Some(j) = step.joint {
                let axis = pose.rotation * self.joints[j].axis.into_inner();
                jac.fixed_view_mut::<3, 1>(0, j)
                    .copy_from(&pose.translation.vector);
                jac.fixed_view_mut::<3, 1>(3, j).copy_from(&axis);
            }
        });
        let p_tip = tip.translation.vector;
        for (j, joint) in self.joints.iter().enumerate() {
            let origin: Vector3<f64> = jac.fixed_view::<3, 1>(0, j).into_owned();
            let axis: Vector3<f64> = jac.fixed_view::<3, 1>(3, j).into_owned();
            let (linear, angular) = match joint.kind {
                JointKind::Revolute => (axis.cross(&(p_tip - origin)), axis),
                JointKind::Prismatic => (axis, Vector3::zeros()),
            };
            jac.fixed_view_mut::<3, 1>(0, j).copy_from(&linear);
            jac.fixed_view_mut::<3, 1>(3, j).copy_from(&angular);
        }
        Ok((tip, jac))
    }

    /// Lower position limits.
    pub fn lower_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.lower).collect()
    }

    /// Upper position limits.
    pub fn upper_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.upper).collect()
    }

    /// Velocity limits.
    pub fn velocity_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.velocity_limit).collect()
    }

    /// Whether `q` lies within the position limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && self
                .joints
                .iter()
                .zip(q)
                .all(|(j, &x)| x >= j.lower && x <= j.upper)
    }
}

/// Named COBOTTA poses, degrees (`cobotta_common.h`).
pub mod poses {
    /// The controller's home pose: the flange points straight down.
    pub const HOME_DEG: [f64; 6] = [0.0, 30.0, 100.0, 0.0, 50.0, 0.0];

    /// A pose in radians from degrees.
    pub fn radians(deg: [f64; 6]) -> [f64; 6] {
        deg.map(f64::to_radians)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn flange_chain() -> SerialChain {
        SerialChain::from_urdf_str(CVR038_URDF, CVR038_BASE, CVR038_FLANGE).unwrap()
    }

    fn assert_close(a: Vector3<f64>, b: [f64; 3], tol: f64) {
        let b = Vector3::from(b);
        assert!((a - b).amax() <= tol, "{a:?} vs {b:?}");
    }

    #[test]
    fn flange_matches_the_facts_file() {
        let chain = flange_chain();
        assert_eq!(chain.dof(), 6);
        // Flange positions worked out by hand from the joint table of DENSO's COBOTTA URDF
        // (docs/hardware.md, "The arm"; given to 0.1 mm
        // or 10 µm there; the table itself is exact, so the exact values are checked to 1e-6).
        let cases = [
            (
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                [-0.0120, -0.0445, 0.5645],
                1.0,
            ),
            (poses::HOME_DEG, [0.226_19, -0.0445, 0.175_99], -1.0),
            (
                [0.0, 0.0, 90.0, 0.0, 90.0, 0.0],
                [0.1775, -0.0445, 0.3150],
                -1.0,
            ),
        ];
        for (deg, position, z_sign) in cases {
            let pose = chain.forward(&poses::radians(deg)).unwrap();
            // docs/hardware.md's table rounds HOME_POSE to 10 µm.
            let tol = if deg == poses::HOME_DEG { 5e-6 } else { 1e-6 };
            assert_close(pose.translation.vector, position, tol);
            let z = pose.rotation * Vector3::z();
            assert_close(z, [0.0, 0.0, z_sign], 1e-9);
        }
    }

    #[test]
    fn home_pose_flange_exactly() {
        // Hand-derived: planar chain in x–z for q1 = q4 = q6 = 0, angles summed about +y.
        let chain = flange_chain();
        let q = poses::radians(poses::HOME_DEG);
        let (s2, c2) = q[1].sin_cos();
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        let (s235, c235) = (q[1] + q[2] + q[4]).sin_cos();
        // Rotation about +y by θ maps (x, z) to (x cos θ + z sin θ, −x sin θ + z cos θ).
        let rot = |x: f64, z: f64, s: f64, c: f64| (x * c + z * s, -x * s + z * c);
        let mut p = (0.0, 0.180);
        let add = |p: &mut (f64, f64), d: (f64, f64)| {
            p.0 += d.0;
            p.1 += d.1
        };
        add(&mut p, rot(0.0, 0.165, s2, c2));
        add(&mut p, rot(-0.012, 0.088 + 0.0895, s23, c23));
        add(&mut p, rot(0.0, 0.042, s235, c235));
        let pose = chain.forward(&q).unwrap();
        assert_close(pose.translation.vector, [p.0, -0.0445, p.1], 1e-12);
    }

    #[test]
    fn drill_tip_is_115_mm_along_the_flange_axis() {
        let tip = SerialChain::cvr038();
        let flange = flange_chain();
        let q = poses::radians(poses::HOME_DEG);
        let t = tip.forward(&q).unwrap();
        let f = flange.forward(&q).unwrap();
        let along = f.rotation * Vector3::new(0.0, 0.0, 0.115);
        assert!((t.translation.vector - f.translation.vector - along).norm() < 1e-12);
        assert_eq!(tip.link_pose(&q, "J6").unwrap(), f);
        assert_eq!(tip.tip_link(), "drill_tip");
    }

    #[test]
    fn limits_come_from_the_urdf() {
        let chain = SerialChain::cvr038();
        let j3 = &chain.joints()[2];
        assert_eq!(j3.name, "joint_3");
        assert_eq!((j3.lower, j3.upper), (0.3141593, 2.443461));
        assert_eq!(j3.velocity_limit, 0.725707902979242);
        assert!(
            !chain.within_limits(&[0.0; 6]),
            "q3 = 0 is outside the J3 limit"
        );
        assert!(chain.within_limits(&poses::radians(poses::HOME_DEG)));
    }

    #[test]
    fn errors_name_what_is_wrong() {
        let e = SerialChain::from_urdf_str(CVR038_URDF, "base_link", "nope").unwrap_err();
        assert!(e.to_string().contains("\"nope\""), "{e}");
        let e = SerialChain::from_urdf_str(CVR038_URDF, "J6", "J2").unwrap_err();
        assert!(matches!(e, KinematicsError::NoChain { .. }), "{e}");
        let e = SerialChain::from_urdf_str("<robot", "a", "b").unwrap_err();
        assert!(matches!(e, KinematicsError::Urdf { .. }), "{e}");
        let chain = SerialChain::cvr038();
        assert!(matches!(
            chain.forward(&[0.0; 5]),
            Err(KinematicsError::WrongDof {
                expected: 6,
                got: 5
            })
        ));
        assert!(matches!(
            chain.link_pose(&[0.0; 6], "world"),
            Err(KinematicsError::UnknownLink { link, .. }) if link == "world"
        ));
        let bad_axis = CVR038_URDF.replacen("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 0 0\"/>", 1);
        let e = SerialChain::from_urdf_str(&bad_axis, CVR038_BASE, CVR038_DRILL_TIP).unwrap_err();
        assert!(e.to_string().contains("joint_1"), "{e}");
    }

    /// Angular velocity that takes rotation `a` to `b` in unit time (small angles).
    fn rotation_delta(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> Vector3<f64> {
        (b * a.inverse()).scaled_axis()
    }

    fn within_limits() -> impl Strategy<Value = [f64; 6]> {
        let chain = SerialChain::cvr038();
        let ranges: Vec<_> = chain.joints().iter().map(|j| j.lower..j.upper).collect();
        (
            ranges[0].clone(),
            ranges[1].clone(),
            ranges[2].clone(),
            ranges[3].clone(),
            ranges[4].clone(),
            ranges[5].clone(),
        )
            .prop_map(|(a, b, c, d, e, f)| [a, b, c, d, e, f])
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(100))]

        #[test]
        fn jacobian_equals_central_differences(q in within_limits()) {
            let chain = SerialChain::cvr038();
            let (pose, jac) = chain.jacobian(&q).unwrap();
            prop_assert_eq!(pose, chain.forward(&q).unwrap());
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            for j in 0..6 {
                let (mut plus, mut minus) = (q, q);
                plus[j] += h;
                minus[j] -= h;
                let (a, b) = (chain.forward(&plus).unwrap(), chain.forward(&minus).unwrap());
                let linear = (a.translation.vector - b.translation.vector) / (2.0 * h);
                let angular = rotation_delta(&b.rotation, &a.rotation) / (2.0 * h);
                worst = worst
                    .max((linear - jac.fixed_view::<3, 1>(0, j)).amax())
                    .max((angular - jac.fixed_view::<3, 1>(3, j)).amax());
            }
            prop_assert!(worst <= 1e-6, "max abs error {}", worst);
        }
    }
}
