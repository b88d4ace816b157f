//! Scenarios: simulated worlds for tandem's robots and the runner that scores them.

pub mod criterion;
pub mod rapier_backend;
pub mod sim;
