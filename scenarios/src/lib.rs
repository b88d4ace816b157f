//! Scenarios: simulated worlds for tandem's robots and the runner that scores them.
//!
//! [`sim`] is the simulator port and [`rapier_backend`] its default backend; [`scenario`] reads
//! scenario files; the runner drives robots through [`controller`]s, [`sensors`], the
//! [`latency`] model, scripted [`forces`] and a [`hand`], scores them with [`metrics`] and [`tracking`] against
//! [`criterion`]s, and writes summaries, MCAP logs and [`plots`]. [`closed_loop`] drives one follower by hand,
//! for tests and benchmarks.

pub mod admittance_response;
pub mod catalog;
pub mod clearance;
pub mod closed_loop;
pub mod compare;
pub mod controller;
pub mod criterion;
pub mod distributed;
pub mod figures;
pub mod forces;
pub mod geometry;
pub mod hand;
pub mod latency;
pub mod metrics;
pub mod mjcf_world;
#[cfg(feature = "mujoco")]
pub mod mujoco_backend;
pub mod overrides;
pub mod plots;
pub mod random;
pub mod rapier_backend;
pub mod recording;
pub mod remote;
pub mod replay;
pub mod runner;
pub mod scenario;
pub mod scene;
pub mod sensors;
pub mod sim;
pub mod sim_robot;
pub mod summary;
pub mod sweep;
pub mod team;
pub mod tracking;
pub mod twin;
