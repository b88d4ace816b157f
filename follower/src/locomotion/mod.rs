//! Locomotion (paper Sections III and IV): the [`gait`] scheduler and [`taps`] gait and
//! height adaptation, the [`footstep`] rule and [`swing`] trajectories, ConvexMPC ([`mpc`]), the
//! [`reactive_qp`] and [`leg_control`]; composed into two stages of the tick, [`gait_planning`]
//! (from the base reference to the legs' tasks) and [`whole_body`] (from the tasks to the joint
//! command).

pub mod footstep;
pub mod gait;
pub mod gait_planning;
pub mod leg_control;
pub mod mpc;
pub mod reactive_qp;
pub mod swing;
pub mod taps;
pub mod whole_body;
