//! Base estimation (paper Section II-C and the state estimator it runs on): joint-signal
//! [`filters`], the [`wrench`] estimator, probabilistic [`contact`] detection (Bledt et al.,
//! ICRA 2018) and the Cheetah-3 Kalman filter [`estimator`] of the trunk position, velocity and
//! feet.

pub mod contact;
pub mod estimator;
pub mod filters;
pub mod wrench;
