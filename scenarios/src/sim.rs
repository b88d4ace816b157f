//! The simulator port: what a physics backend offers the scenario runner.
//!
//! A backend builds a world from a [`WorldSpec`] (robots from tandem's typed model, ground with
//! the scenario's friction, static boxes, payloads, a rod) and steps it under joint torques and
//! scripted external forces. Everything it reports follows tandem's conventions
//! (docs/conventions.md, Generalized coordinates and velocities): robot state as
//! q = [trunk origin, orientation, joints] and ν = [v, ω, q̇] with v and ω in B, forces in the
//! world frame.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use std::sync::Arc;
use tandem_follower::model::RobotModel;
use tandem_follower::{Configuration, Vector12, Vector18};

/// One robot to place in the world.
#[derive(Debug, Clone)]
pub struct RobotSpec {
    /// Name used in metric prefixes and logs.
    pub name: String,
    /// The robot description.
    pub model: Arc<RobotModel>,
    /// Initial pose and joint angles (the trunk origin's height included).
    pub initial: Configuration,
    /// Payloads rigidly fixed to the trunk.
    pub payloads: Vec<PayloadSpec>,
}

/// A payload fixed on a trunk: a solid box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadSpec {
    /// Mass [kg].
    pub mass: f64,
    /// Centre in the trunk frame [m].
    pub position: Vector3<f64>,
    /// Half extents of the box [m].
    pub half_extents: Vector3<f64>,
}

/// A static box (an obstacle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxSpec {
    /// Centre in the world [m].
    pub position: Vector3<f64>,
    /// Rotation about the world z axis [rad].
    pub yaw: f64,
    /// Half extents [m].
    pub half_extents: Vector3<f64>,
}

/// Where the far end of the rod is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RodEnd {
    /// A spherical joint to another robot's trunk at this point of its trunk frame.
    Robot {
        /// Robot index.
        robot: usize,
        /// Mount point in that trunk's frame [m].
        mount: Vector3<f64>,
    },
    /// Free end, held by a hand the runner drives through a spring-damper force.
    Hand,
}

/// A rigid rod from a mount point on a trunk to a second robot or a hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodSpec {
    /// The robot whose trunk carries the first end.
    pub robot: usize,
    /// Mount point in that trunk's frame [m].
    pub mount: Vector3<f64>,
    /// Where the rod points from the mount, in the world, at the start (unit length not needed).
    pub direction: Vector3<f64>,
    /// Length between the two joint centres [m].
    pub length: f64,
    /// Radius of the rod's collider [m].
    pub radius: f64,
    /// Mass, including anything hung on it [kg].
    pub mass: f64,
    /// The far end.
    pub end: RodEnd,
}

/// Everything a backend builds.
#[derive(Debug, Clone)]
pub struct WorldSpec {
    /// Physics time step [s].
    pub dt: f64,
    /// Contact and joint solver iterations per step.
    pub solver_iterations: usize,
    /// Effective foot-ground friction coefficient μ.
    pub friction: f64,
    /// Gravity along world −z [m/s²].
    pub gravity: f64,
    /// Robots.
    pub robots: Vec<RobotSpec>,
    /// Static boxes.
    pub boxes: Vec<BoxSpec>,
    /// Optional rod.
    pub rod: Option<RodSpec>,
}

/// A body that forces can be applied to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyRef {
    /// A robot's trunk.
    Trunk(usize),
    /// The rod.
    Rod,
}

/// A robot's state in tandem's conventions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Generalized coordinates q.
    pub config: Configuration,
    /// Generalized velocity ν = [v, ω, q̇], v and ω of the trunk origin in B.
    pub velocity: Vector18,
}

impl RobotState {
    /// The state from the trunk pose, the trunk origin's linear velocity in the world, the
    /// trunk's angular velocity in B, and the joints: what each backend reads from its own
    /// free joint, put in tandem's convention.
    pub fn from_trunk(
        pose: &Isometry3<f64>,
        origin_velocity_world: &Vector3<f64>,
        angular_velocity_body: &Vector3<f64>,
        joints: Vector12,
        rates: &Vector12,
    ) -> Self {
        let mut velocity = Vector18::zeros();
        velocity
            .fixed_rows_mut::<3>(0)
            .copy_from(&(pose.rotation.inverse() * origin_velocity_world));
        velocity.fixed_rows_mut::<3>(3).copy_from(angular_velocity_body);
        velocity.fixed_rows_mut::<12>(6).copy_from(rates);
        Self {
            config: Configuration {
                position: pose.translation.vector,
                orientation: pose.rotation,
                joints,
            },
            velocity,
        }
    }

    /// The trunk origin's linear velocity in the world.
    pub fn world_linear_velocity(&self) -> Vector3<f64> {
        self.config.orientation * Vector3::from(self.velocity.fixed_rows::<3>(0))
    }

    /// The trunk's angular velocity in the world.
    pub fn world_angular_velocity(&self) -> Vector3<f64> {
        self.config.orientation * Vector3::from(self.velocity.fixed_rows::<3>(3))
    }
}

/// Contacts of one robot's feet with the ground.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FootContacts {
    /// Whether each foot (FL, FR, RL, RR) touches the ground.
    pub in_contact: [bool; 4],
    /// Normal ground reaction on each foot, in the world [N].
    pub force: [Vector3<f64>; 4],
}

/// What went wrong inside a backend.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The world cannot be built from this description.
    #[error("cannot build the world: {0}")]
    Build(String),
    /// The state became non-finite (the simulation blew up).
    #[error("the simulation diverged at t = {time:.3} s: {what}")]
    Diverged {
        /// Simulated time.
        time: f64,
        /// What was non-finite.
        what: String,
    },
}

/// A physics backend.
pub trait Simulator {
    /// Backend name (`rapier`, `mujoco`).
    fn backend(&self) -> &'static str;
    /// Backend library version.
    fn version(&self) -> String;
    /// Time step [s].
    fn dt(&self) -> f64;
    /// Simulated time [s].
    fn time(&self) -> f64;
    /// Number of robots.
    fn robot_count(&self) -> usize;
    /// A robot's state.
    fn robot_state(&self, robot: usize) -> RobotState;
    /// A robot's foot contacts after the last step.
    fn foot_contacts(&self, robot: usize) -> FootContacts;
    /// Whether any body of the robot other than a foot touches the ground.
    fn non_foot_ground_contact(&self, robot: usize) -> bool;
    /// Sets the motor torques for the next steps; the backend clamps them to the model's
    /// torque limits and returns what it will apply.
    fn set_joint_torques(&mut self, robot: usize, torques: &Vector12) -> Vector12;
    /// Adds a force at a world point for the next step only.
    fn add_force(&mut self, body: BodyRef, force: Vector3<f64>, point: Vector3<f64>);
    /// A body's pose in the world.
    fn body_pose(&self, body: BodyRef) -> Isometry3<f64>;
    /// Velocity in the world of the body point currently at `point`.
    fn point_velocity(&self, body: BodyRef, point: Vector3<f64>) -> Vector3<f64>;
    /// Distance to the first collider hit along each ray (`f64::INFINITY` when nothing is hit
    /// within `max_range`); directions are unit vectors in the world.
    fn cast_rays(
        &self,
        origin: Vector3<f64>,
        directions: &[Vector3<f64>],
        max_range: f64,
        hits: &mut Vec<f64>,
    );
    /// The separation of each spherical joint of the rod (mount end, then far end when it is
    /// joined to a robot) [m].
    fn rod_joint_gaps(&self) -> Vec<f64>;
    /// World positions of the rod's two joint centres (mount end, far end).
    fn rod_ends(&self) -> Option<(Vector3<f64>, Vector3<f64>)>;
    /// The force the rod's mount joint exerted on the mount robot's trunk in the last step
    /// (world frame) [N]; `None` without a rod or where the backend cannot tell.
    fn rod_mount_force(&self) -> Option<Vector3<f64>> {
        None
    }
    /// Advances one step.
    fn step(&mut self) -> Result<(), SimError>;
}

/// Orientation from yaw only.
pub fn yaw_rotation(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
}
