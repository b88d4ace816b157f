//! Locomotion (paper Sections II-A, II-B and II-G): the [`gait`] scheduler and [`taps`] gait and
//! height adaptation, the [`footstep`] rule and [`swing`] trajectories, ConvexMPC ([`mpc`]), the
//! [`reactive_qp`] and [`leg_control`].

pub mod footstep;
pub mod gait;
pub mod leg_control;
pub mod mpc;
pub mod reactive_qp;
pub mod swing;
pub mod taps;
