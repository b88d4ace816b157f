//! Compliance (paper Sections II-D to II-F): the [`admittance`] law and its overload guard, the
//! [`cbf`] collision-avoidance filter (the nearest LiDAR point ahead, the 1-D leader-follower
//! barrier and its closed-form QP) and the acceleration-limited [`base_planner`].

pub mod admittance;
pub mod base_planner;
pub mod cbf;
