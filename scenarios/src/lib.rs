//! Scenarios: simulated worlds for tandem's robots and the runner that scores them.
//!
//! So far the pass criteria a scenario states ([`criterion`]); the simulator backends, the
//! scenario files and the runner come with the simulator issue.

pub mod criterion;
