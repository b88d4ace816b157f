//! The follower: everything that runs on the follower robot.
//!
//! So far: the Go2 [`model`] (tandem's MJCF description and its parser), the fixed-size
//! [`Quadruped`] built from it, its [`kinematics`] (feet, leg Jacobians and the paper's
//! operational-space Jacobian J(q), Eq. 3-4) and [`dynamics`] (M(q) by CRBA, η(q, ν) and inverse
//! dynamics by RNEA), over the [`spatial`] algebra they share; and the first locomotion modules:
//! joint-signal [`filters`], the [`gait`] scheduler, [`swing`] trajectories, the [`footstep`]
//! rule and the acceleration-limited [`base_planner`].

pub mod base_planner;
pub mod cli;
pub mod dynamics;
pub mod filters;
pub mod footstep;
pub mod gait;
pub mod kinematics;
pub mod model;
pub mod mpc;
mod quadruped;
pub mod reactive_qp;
pub mod report;
pub mod spatial;
pub mod swing;

pub use quadruped::{Configuration, Matrix18, Quadruped, Vector12, Vector18};
