//! The typed robot model: what tandem's MJCF robot description says, as plain Rust values.
//!
//! One file (`follower/model/go2.xml`, embedded in the binary) describes the Go2 for the
//! controller and for both simulators; [`mjcf`] parses it. The model is a tree of [`Body`]s, the
//! root carrying a free joint and every other body a hinge, with inertials, collision primitives
//! with their contact parameters, sites (IMU, LiDAR), joint limits and joint dynamics (armature,
//! damping, friction loss). [`crate::Quadruped`] turns it into the fixed-size form that the
//! kinematics and dynamics run on.
//!
//! Over it, the robot's mechanics: the fixed-size [`Quadruped`](crate::Quadruped), its
//! [`kinematics`] (feet, leg Jacobians and the paper's operational-space Jacobian J(q), Eq. 3-4)
//! and [`dynamics`] (M(q) by CRBA, η(q, ν) and inverse dynamics by RNEA), over the [`spatial`]
//! algebra they share.

pub mod dynamics;
pub mod kinematics;
pub mod mjcf;
pub(crate) mod quadruped;
pub mod spatial;

use nalgebra::{Matrix3, Unit, UnitQuaternion, Vector3};
use std::path::Path;

/// A payload fixed on the trunk, the follower configuration's `[payload]` table: it enters m, I
/// and η instead of being read as a push.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadParams {
    /// Mass [kg]; 0: none.
    pub mass_kg: f64,
    /// Its centre in the trunk frame [m].
    pub position_m: [f64; 3],
    /// Half extents of its box, for its inertia [m].
    pub half_extents_m: [f64; 3],
}

impl Default for PayloadParams {
    fn default() -> Self {
        Self { mass_kg: 0.0, position_m: [0.0; 3], half_extents_m: [0.1, 0.1, 0.05] }
    }
}

impl PayloadParams {
    /// Checks the mass, centre and box, naming the table.
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        use crate::config::{check, non_negative, positive};
        check(
            non_negative(self.mass_kg)
                && self.position_m.iter().all(|x| x.is_finite())
                && self.half_extents_m.iter().all(|&h| positive(h)),
            "payload",
            "expected mass_kg ≥ 0, a finite position_m and half_extents_m > 0",
        )
    }

    /// The payload as a solid box of uniform density about the trunk origin, in B:
    /// I_c = m/3 · diag(b² + c², a² + c², a² + b²) for half extents a, b, c, shifted to its centre.
    pub fn inertia(&self) -> spatial::RigidInertia {
        let [a, b, c] = self.half_extents_m;
        let m = self.mass_kg;
        let inertia = Matrix3::from_diagonal(&Vector3::new(
            m / 3.0 * (b * b + c * c),
            m / 3.0 * (a * a + c * c),
            m / 3.0 * (a * a + b * b),
        ));
        spatial::RigidInertia::from_com(m, Vector3::from(self.position_m), inertia)
    }
}

/// The Go2 description shipped with tandem.
pub const GO2_MJCF: &str = include_str!("../../model/go2.xml");

/// A robot description.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// The model's name (`<mujoco model=…>`).
    pub name: String,
    /// Gravity in the world frame [m/s²] (`<option gravity>`).
    pub gravity: Vector3<f64>,
    /// Bodies, parents before children; index 0 is the root.
    pub bodies: Vec<Body>,
    /// Named joint-space poses (`<keyframe>`).
    pub keyframes: Vec<Keyframe>,
}

/// One rigid body of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Unique name.
    pub name: String,
    /// Index of the parent body; `None` for the root.
    pub parent: Option<usize>,
    /// Origin in the parent's frame (for the root: the initial position in the world).
    pub position: Vector3<f64>,
    /// Orientation relative to the parent's frame.
    pub orientation: UnitQuaternion<f64>,
    /// Mass properties.
    pub inertial: Inertial,
    /// How the body moves relative to its parent.
    pub joint: BodyJoint,
    /// Collision primitives, in the body frame.
    pub geoms: Vec<Geom>,
    /// Named frames fixed to the body (sensors).
    pub sites: Vec<Site>,
}

/// Mass, centre of mass and rotational inertia about the centre of mass, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// Mass [kg].
    pub mass: f64,
    /// Centre of mass in the body frame [m].
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, body axes [kg·m²].
    pub inertia: Matrix3<f64>,
}

/// The joint between a body and its parent.
#[derive(Debug, Clone, PartialEq)]
pub enum BodyJoint {
    /// Six degrees of freedom (the floating base).
    Free,
    /// A revolute joint through the body origin.
    Hinge(Joint),
}

/// A revolute joint with its limits and dynamics.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Unique name.
    pub name: String,
    /// Rotation axis in the child body's frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position range [rad].
    pub range: (f64, f64),
    /// Velocity limit [rad/s].
    pub velocity_limit: f64,
    /// Motor torque limit [N·m] (the actuator's `ctrlrange`, symmetric).
    pub torque_limit: f64,
    /// Reflected rotor inertia added to the joint's diagonal of M [kg·m²].
    pub armature: f64,
    /// Viscous damping [N·m·s/rad].
    pub damping: f64,
    /// Dry (Coulomb) friction [N·m].
    pub friction_loss: f64,
}

/// A collision primitive.
#[derive(Debug, Clone, PartialEq)]
pub struct Geom {
    /// Name (may be empty).
    pub name: String,
    /// Shape and size.
    pub shape: Shape,
    /// Centre in the body frame.
    pub position: Vector3<f64>,
    /// Orientation in the body frame (a cylinder's axis is its local z).
    pub orientation: UnitQuaternion<f64>,
    /// Contact parameters.
    pub contact: Contact,
}

/// Collision shapes, with MuJoCo's size conventions (half sizes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A box.
    Box {
        /// Half extents along the local axes.
        half_extents: Vector3<f64>,
    },
    /// A cylinder along local z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half the length.
        half_length: f64,
    },
    /// A capsule along local z.
    Capsule {
        /// Radius.
        radius: f64,
        /// Half the length of the cylindrical part.
        half_length: f64,
    },
}

/// Contact parameters, with MuJoCo's meanings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Sliding, torsional and rolling friction coefficients.
    pub friction: [f64; 3],
    /// Contact dimensionality: 1 frictionless, 3 sliding, 4 + torsional, 6 + rolling.
    pub condim: u8,
    /// Priority: the higher-priority geom's friction wins in a contact pair.
    pub priority: i32,
    /// Impedance (d0, d_width, width, midpoint, power); `None` for the simulator's default.
    pub solimp: Option<[f64; 5]>,
    /// Distance at which contacts become active [m].
    pub margin: f64,
}

/// A named frame fixed to a body.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// Name (`imu`, `lidar`).
    pub name: String,
    /// Origin in the body frame.
    pub position: Vector3<f64>,
    /// Orientation in the body frame.
    pub orientation: UnitQuaternion<f64>,
}

/// A named pose: MuJoCo `qpos` order (free joint xyz and quaternion w x y z, then hinges in
/// body order).
#[derive(Debug, Clone, PartialEq)]
pub struct Keyframe {
    /// Name.
    pub name: String,
    /// Generalized positions.
    pub qpos: Vec<f64>,
}

impl RobotModel {
    /// The Go2 description shipped with tandem.
    pub fn go2() -> Self {
        mjcf::parse(GO2_MJCF, "go2.xml (built in)").expect("the built-in Go2 model is valid")
    }

    /// Reads and parses an MJCF file.
    pub fn from_file(path: &Path) -> Result<Self, mjcf::ModelError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| mjcf::ModelError::Io { path: path.display().to_string(), source })?;
        mjcf::parse(&text, &path.display().to_string())
    }

    /// Index of the body with this name.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// Hinge joints in body order, with the index of the body each moves.
    pub fn hinges(&self) -> impl Iterator<Item = (usize, &Joint)> {
        self.bodies.iter().enumerate().filter_map(|(i, b)| match &b.joint {
            BodyJoint::Hinge(j) => Some((i, j)),
            BodyJoint::Free => None,
        })
    }

    /// Total mass [kg].
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertial.mass).sum()
    }

    /// The site with this name and the index of its body.
    pub fn site(&self, name: &str) -> Option<(usize, &Site)> {
        self.bodies
            .iter()
            .enumerate()
            .find_map(|(i, b)| b.sites.iter().find(|s| s.name == name).map(|s| (i, s)))
    }

    /// The keyframe with this name.
    pub fn keyframe(&self, name: &str) -> Option<&Keyframe> {
        self.keyframes.iter().find(|k| k.name == name)
    }
}
