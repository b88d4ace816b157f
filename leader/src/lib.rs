//! The leader: what guides a follower. A velocity source (a timed script, [`script`]) drives
//! [`run`], which keeps the link to the follower ([`link`]): heartbeats, stamped commands, the
//! round trip and the follower's status. Joystick sources and the vendor-controlled leader
//! robot come with their issues.

pub mod link;
pub mod run;
pub mod script;
