//! The follower: everything that runs on the follower robot, grouped by the stage of the
//! control tick it belongs to.
//!
//! - [`model`]: the Go2 (tandem's MJCF description and its parser), the fixed-size
//!   [`Quadruped`] built from it, its kinematics and dynamics.
//! - [`estimation`]: joint filters, the wrench estimator, contact detection and the Kalman
//!   filter: from the sensors to an estimate of the base.
//! - [`compliance`]: the admittance law, the CBF and the base planner: from the leader's
//!   command and the estimated force to a base reference.
//! - [`locomotion`]: gait and TAPS, footsteps, swing, ConvexMPC, the reactive QP and leg
//!   control: from the base reference to the joint command.
//! - The [`controller`] composing them into the control tick behind the robot and leader
//!   [`port`]s, with every parameter in one [`config`]; the MPC runs in lock-step or on its own
//!   thread with [`mpc_worker`].
//! - [`process`]: the edges of the follower process (robot port, runtime, CLI).

pub mod compliance;
pub mod config;
pub mod controller;
pub mod estimation;
pub mod locomotion;
pub mod model;
pub mod mpc_worker;
pub mod port;
pub mod process;

pub use model::quadruped::{Configuration, Matrix18, Quadruped, Vector12, Vector18};
