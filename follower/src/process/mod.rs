//! The process around the controller: the [`robot`] port, implemented by the [`robot_port`]
//! over Zenoh (a simulated robot) and by the Go2 over DDS, the [`runtime`] that runs the control loop against it and the leader's link, the
//! [`cli`]'s shared parsing, and the model [`report`] other tools compare against. Only these
//! (and the MPC thread's failure dumps) touch the network, files or threads; the math in
//! `model/`, `estimation/`, `compliance/` and `locomotion/` imports no I/O.

pub mod cli;
pub mod go2;
pub mod report;
pub mod robot;
pub mod robot_port;
pub mod runtime;
