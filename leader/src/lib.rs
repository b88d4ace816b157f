//! The leader: what guides a follower. A velocity source drives [`run`], which keeps the link to
//! the follower ([`link`]): heartbeats, stamped commands, the round trip and the follower's
//! status. The sources: a timed script ([`script`]), a joystick behind the leader's own trait
//! ([`joystick`], with a gamepad read from Linux's evdev devices in [`gamepad`]), and the
//! keyboard of a terminal ([`keyboard`]). The vendor-controlled leader robot comes with its
//! issue.

#[cfg(target_os = "linux")]
pub mod gamepad;
pub mod joystick;
pub mod keyboard;
pub mod link;
pub mod run;
pub mod script;
