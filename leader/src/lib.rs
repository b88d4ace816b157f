//! The leader: what guides a follower. A velocity source drives [`run`], which keeps the link to
//! the follower ([`link`]): heartbeats, stamped commands, the round trip and the follower's
//! status. The sources: a timed script ([`script`]), a joystick behind the leader's own trait
//! ([`joystick`], with a gamepad read from Linux's evdev devices in [`gamepad`]), and the
//! keyboard of a terminal ([`keyboard`]).
//!
//! The leader may walk a robot of its own under its vendor's controller, carrying the rod's
//! other end, while the follower is sent standing commands and follows by the rod alone
//! ([`run::LeaderRobot`]): a simulated one over Zenoh (`run --drive ROBOT`), or its own Go2
//! through the robot's sport service over DDS, whose pose goes to the follower on the leader's
//! `pose` key ([`go2`], `run --go2 --iface IFACE`).

#[cfg(target_os = "linux")]
pub mod gamepad;
pub mod go2;
pub mod joystick;
pub mod keyboard;
pub mod link;
pub mod run;
pub mod script;
