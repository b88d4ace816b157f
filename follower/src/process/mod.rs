//! The process around the controller: the [`robot_port`] that talks to the robot or the
//! simulator, the [`runtime`] that runs the control loop against it and the leader's link, the
//! [`cli`]'s shared parsing, and the model [`report`] other tools compare against. Only these
//! (and the MPC thread's failure dumps) touch the network, files or threads; the math in
//! `model/`, `estimation/`, `compliance/` and `locomotion/` imports no I/O.

pub mod cli;
pub mod report;
pub mod robot_port;
pub mod runtime;
