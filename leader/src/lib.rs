//! The leader: what guides a follower. So far the scripted leader ([`script`]), a timed list of
//! velocity commands for repeatable trials; joystick and vendor-controlled robot leaders and the
//! Zenoh link to the follower come with their issues.

pub mod script;
