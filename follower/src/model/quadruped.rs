//! The Go2 as the kinematics and dynamics see it: a floating base and four legs of three hinges,
//! in fixed-size arrays built once from the typed [`RobotModel`].

use crate::model::mjcf::ModelError;
use crate::model::spatial::{RigidInertia, Transform};
use crate::model::{BodyJoint, RobotModel, Shape};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use tandem_shared::robot::{JOINT_COUNT, JOINT_NAMES, LEG_COUNT, Leg, LegJoint, joint_index};

/// A 12-vector of joint quantities in tandem's joint order.
pub type Vector12 = SVector<f64, 12>;
/// A generalized velocity ν = [v, ω, q̇] or a generalized force conjugate to it.
pub type Vector18 = SVector<f64, 18>;
/// An 18×18 matrix over generalized velocities (M(q), J(q)).
pub type Matrix18 = SMatrix<f64, 18, 18>;

/// Generalized coordinates q (docs/conventions.md, Generalized coordinates and velocities):
/// trunk-origin position in the world, orientation of the trunk (base to world) and the 12 joint
/// angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Configuration {
    /// Trunk origin in the world frame G [m].
    pub position: Vector3<f64>,
    /// Orientation of the base frame B in G.
    pub orientation: UnitQuaternion<f64>,
    /// Joint angles [rad].
    pub joints: Vector12,
}

impl Configuration {
    /// Base at the world origin with roll-pitch-yaw `rpy` (R = Rz·Ry·Rx) and the given joints.
    pub fn from_rpy(rpy: Vector3<f64>, joints: Vector12) -> Self {
        Self {
            position: Vector3::zeros(),
            orientation: UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
            joints,
        }
    }

    /// Base at the world origin, level, with the given joints.
    pub fn level(joints: Vector12) -> Self {
        Self::from_rpy(Vector3::zeros(), joints)
    }

    /// The three joint angles of one leg (hip, thigh, calf).
    pub fn leg_joints(&self, leg: Leg) -> Vector3<f64> {
        self.joints.fixed_rows::<3>(3 * leg.index()).into()
    }

    /// Base-to-world rotation matrix R.
    pub fn rotation(&self) -> Matrix3<f64> {
        *self.orientation.to_rotation_matrix().matrix()
    }

    /// Moves along a constant generalized velocity ν for `dt` seconds: the base by the exponential
    /// of its body twist (ω and v are in B), the joints linearly. `q ⊕ ν·dt`.
    pub fn integrate(&self, nu: &Vector18, dt: f64) -> Self {
        let v: Vector3<f64> = nu.fixed_rows::<3>(0).into();
        let w: Vector3<f64> = nu.fixed_rows::<3>(3).into();
        let joints = self.joints + nu.fixed_rows::<12>(6) * dt;
        // SE(3) exponential of the body twist: p += R·V(ω dt)·v dt, R ← R·exp(ω dt).
        let theta = w.norm() * dt;
        let wx = (w * dt).cross_matrix();
        let vmat = if theta < 1e-9 {
            Matrix3::identity() + wx * 0.5
        } else {
            Matrix3::identity()
                + wx * ((1.0 - theta.cos()) / (theta * theta))
                + wx * wx * ((theta - theta.sin()) / (theta * theta * theta))
        };
        Self {
            position: self.position + self.rotation() * (vmat * v * dt),
            orientation: self.orientation * UnitQuaternion::from_scaled_axis(w * dt),
            joints,
        }
    }
}

/// One leg link: the body moved by one hinge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// The link frame at zero joint angle, relative to the parent's frame.
    pub origin: Transform,
    /// Hinge axis (unit) in the link frame.
    pub axis: Vector3<f64>,
    /// Spatial inertia about the link origin, in the link frame.
    pub inertia: RigidInertia,
    /// Reflected rotor inertia of the joint [kg·m²].
    pub armature: f64,
    /// Viscous joint damping [N·m·s/rad] (passive: the motor must overcome it).
    pub damping: f64,
    /// Dry joint friction [N·m].
    pub friction_loss: f64,
}

impl Link {
    /// The link frame relative to its parent at joint angle `q`.
    pub fn transform(&self, q: f64) -> Transform {
        let rotation =
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(self.axis), q);
        Transform {
            rotation: self.origin.rotation * rotation.matrix(),
            translation: self.origin.translation,
        }
    }
}

/// A leg: hip, thigh and calf links, and the foot sphere on the calf.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegModel {
    /// Hip, thigh, calf.
    pub links: [Link; 3],
    /// Centre of the foot sphere in the calf frame (the foot point).
    pub foot_in_calf: Vector3<f64>,
}

/// Position, velocity and torque limits of one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit [rad].
    pub lower: f64,
    /// Upper position limit [rad].
    pub upper: f64,
    /// Velocity limit [rad/s].
    pub velocity: f64,
    /// Torque limit [N·m].
    pub torque: f64,
}

/// The floating-base quadruped: the form the kinematics and dynamics run on.
#[derive(Debug, Clone, PartialEq)]
pub struct Quadruped {
    /// Spatial inertia of the trunk about its origin, in B.
    pub base_inertia: RigidInertia,
    /// Legs in the paper's order FL, FR, RL, RR.
    pub legs: [LegModel; LEG_COUNT],
    /// Joint limits in tandem's joint order.
    pub limits: [JointLimits; JOINT_COUNT],
    /// Radius of the foot spheres [m].
    pub foot_radius: f64,
    /// Gravitational acceleration, along −z of the world [m/s²].
    pub gravity: f64,
}

impl Quadruped {
    /// The Go2, from the description shipped with tandem.
    pub fn go2() -> Self {
        Self::from_model(&RobotModel::go2()).expect("the built-in Go2 model is a quadruped")
    }

    /// Builds the quadruped from a robot description with tandem's naming: a root body with a
    /// free joint and, for each leg `P` in FL, FR, RL, RR, the chain `P_hip` → `P_thigh` →
    /// `P_calf` moved by `P_hip_joint`, `P_thigh_joint`, `P_calf_joint`, with a sphere geom named
    /// `P_foot` on the calf.
    pub fn from_model(model: &RobotModel) -> Result<Self, ModelError> {
        let fail = |problem: String| ModelError::Structure { origin: model.name.clone(), problem };
        if model.gravity.xy().norm() > 0.0 || model.gravity.z >= 0.0 {
            return Err(fail(format!("gravity must point along −z, got {:?}", model.gravity)));
        }
        let expected_bodies = 1 + 3 * LEG_COUNT;
        if model.bodies.len() != expected_bodies {
            return Err(fail(format!(
                "a quadruped has {expected_bodies} bodies (trunk and 4 × hip, thigh, calf), this model has {}",
                model.bodies.len()
            )));
        }
        let base = &model.bodies[0];
        let mut limits = [JointLimits { lower: 0.0, upper: 0.0, velocity: 0.0, torque: 0.0 }; 12];
        let mut foot_radius = None;
        let mut legs = Vec::with_capacity(LEG_COUNT);
        for leg in Leg::ALL {
            let mut parent = 0;
            let mut links = Vec::with_capacity(3);
            for joint in LegJoint::ALL {
                let name = format!("{}_{}", leg.prefix(), joint.suffix());
                let index = model
                    .body_index(&name)
                    .ok_or_else(|| fail(format!("no body named '{name}'")))?;
                let body = &model.bodies[index];
                if body.parent != Some(parent) {
                    let parent_name = &model.bodies[parent].name;
                    return Err(fail(format!("body '{name}' must be a child of '{parent_name}'")));
                }
                let joint_name = JOINT_NAMES[joint_index(leg, joint)];
                let hinge = match &body.joint {
                    BodyJoint::Hinge(j) if j.name == joint_name => j,
                    _ => {
                        return Err(fail(format!(
                            "body '{name}' must be moved by hinge '{joint_name}'"
                        )));
                    }
                };
                limits[joint_index(leg, joint)] = JointLimits {
                    lower: hinge.range.0,
                    upper: hinge.range.1,
                    velocity: hinge.velocity_limit,
                    torque: hinge.torque_limit,
                };
                links.push(Link {
                    origin: Transform {
                        rotation: *body.orientation.to_rotation_matrix().matrix(),
                        translation: body.position,
                    },
                    axis: hinge.axis.into_inner(),
                    inertia: RigidInertia::from_com(
                        body.inertial.mass,
                        body.inertial.com,
                        body.inertial.inertia,
                    ),
                    armature: hinge.armature,
                    damping: hinge.damping,
                    friction_loss: hinge.friction_loss,
                });
                parent = index;
            }
            let calf = &model.bodies[parent];
            let foot_name = format!("{}_foot", leg.prefix());
            let foot = calf.geoms.iter().find(|g| g.name == foot_name).ok_or_else(|| {
                fail(format!("body '{}' has no geom named '{foot_name}'", calf.name))
            })?;
            let Shape::Sphere { radius } = foot.shape else {
                return Err(fail(format!("geom '{foot_name}' must be a sphere")));
            };
            if foot_radius.is_some_and(|r: f64| (r - radius).abs() > 1e-12) {
                return Err(fail(format!(
                    "geom '{foot_name}' differs in radius from the other feet"
                )));
            }
            foot_radius = Some(radius);
            let links: [Link; 3] = links.try_into().expect("three links per leg");
            legs.push(LegModel { links, foot_in_calf: foot.position });
        }
        Ok(Self {
            base_inertia: RigidInertia::from_com(
                base.inertial.mass,
                base.inertial.com,
                base.inertial.inertia,
            ),
            legs: legs.try_into().expect("four legs"),
            limits,
            foot_radius: foot_radius.expect("four feet"),
            gravity: -model.gravity.z,
        })
    }

    /// Total mass [kg].
    pub fn total_mass(&self) -> f64 {
        self.base_inertia.mass
            + self.legs.iter().flat_map(|l| l.links.iter()).map(|l| l.inertia.mass).sum::<f64>()
    }

    /// Joint angles that break a position limit, with their index.
    pub fn limit_violation(&self, joints: &Vector12) -> Option<(usize, f64)> {
        (0..JOINT_COUNT)
            .map(|i| (i, joints[i]))
            .find(|&(i, q)| q < self.limits[i].lower || q > self.limits[i].upper)
    }
}
