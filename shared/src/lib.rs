//! The contract between tandem processes.
//!
//! Everything two tandem programs must agree on lives here and nowhere else: how legs and joints
//! are named and ordered ([`robot`]), the leader's velocity command ([`command`]), the wire
//! format, which is ROS 2 CDR ([`cdr`]), the message types in it, laid out as ROS 2 Humble
//! defines them plus tandem's own `tandem_msgs` ([`msg`]), and the MCAP recorder that stores
//! them as rosbag2 would ([`recorder`]), the Zenoh key expressions ([`keys`]) and the leader
//! link's liveness and command rules ([`link`]), the Unitree Go2's low-level wire contract (its
//! topics, motor order, command CRC and remote, [`go2`]), and with the `zenoh` feature the
//! transport (`transport`), the team PKI for its mutual TLS (`pki`) and the flags the network
//! programs share (`cli`), and with the `dds` feature DDS to the Go2 (`dds`). This crate depends on nothing else in the workspace.

pub mod cdr;
#[cfg(feature = "zenoh")]
pub mod cli;
pub mod command;
#[cfg(feature = "dds")]
pub mod dds;
pub mod go2;
pub mod keys;
pub mod link;
#[cfg(feature = "live")]
pub mod live;
pub mod msg;
#[cfg(feature = "zenoh")]
pub mod pki;
#[cfg(feature = "recorder")]
pub mod recorder;
pub mod robot;
#[cfg(feature = "zenoh")]
pub mod transport;
