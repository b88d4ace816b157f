//! The contract between tandem processes.
//!
//! Everything two tandem programs must agree on lives here and nowhere else: how legs and joints
//! are named and ordered ([`robot`]), the leader's velocity command ([`command`]), and, as the project grows, the message types and their CDR
//! codec, key expressions, the clock, the MCAP recorder and the Zenoh transport. This crate
//! depends on nothing else in the workspace.

pub mod command;
pub mod robot;
