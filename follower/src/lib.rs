//! The follower: everything that runs on the follower robot.
//!
//! - The robot: the Go2 [`model`] (tandem's MJCF description and its parser), the fixed-size
//!   [`Quadruped`] built from it, its [`kinematics`] (feet, leg Jacobians and the paper's
//!   operational-space Jacobian J(q), Eq. 3-4) and [`dynamics`] (M(q) by CRBA, η(q, ν) and
//!   inverse dynamics by RNEA), over the [`spatial`] algebra they share.
//! - Estimation: joint-signal [`filters`], the [`wrench`] estimator (paper Section II-C),
//!   probabilistic [`contact`] detection (Bledt et al., ICRA 2018) and the Cheetah-3 Kalman
//!   filter [`estimator`] of the trunk position, velocity and feet.
//! - Locomotion: the [`gait`] scheduler, [`swing`] trajectories, the [`footstep`] rule, the
//!   acceleration-limited [`base_planner`], ConvexMPC ([`mpc`], in lock-step or on its own thread
//!   with [`mpc_worker`]), the [`reactive_qp`] and
//!   [`leg_control`].
//! - Compliance: the [`cbf`] collision-avoidance filter (paper Section II-F: the nearest LiDAR
//!   point ahead, the 1-D leader-follower barrier and its closed-form QP).
//! - The [`controller`] composing them into the control tick behind the robot and leader
//!   [`port`]s, with every parameter in one [`config`].

pub mod admittance;
pub mod base_planner;
pub mod cbf;
pub mod cli;
pub mod config;
pub mod contact;
pub mod controller;
pub mod dynamics;
pub mod estimator;
pub mod filters;
pub mod footstep;
pub mod gait;
pub mod kinematics;
pub mod leg_control;
pub mod model;
pub mod mpc;
pub mod mpc_worker;
pub mod port;
mod quadruped;
pub mod reactive_qp;
pub mod report;
pub mod robot_port;
pub mod runtime;
pub mod spatial;
pub mod swing;
pub mod taps;
pub mod wrench;

pub use quadruped::{Configuration, Matrix18, Quadruped, Vector12, Vector18};
