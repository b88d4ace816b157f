//! Worlds and checks the backend tests share.

pub(crate) mod conformance;

use nalgebra::Vector3;
use tandem_scenarios::sim::{RodEnd, RodSpec};

/// How far apart (along x) the two robots of a rod pair stand [m].
pub(crate) const ROD_PAIR_SPACING_M: f64 = 1.2;

/// A level 1 m rod of `mass` from the top of robot 0's trunk to the top of robot 1's, the robots
/// [`ROD_PAIR_SPACING_M`] apart.
pub(crate) fn level_rod(mass: f64) -> RodSpec {
    RodSpec {
        robot: 0,
        mount: Vector3::new(0.1, 0.0, 0.08),
        direction: Vector3::x(),
        length: 1.0,
        radius: 0.015,
        mass,
        end: RodEnd::Robot { robot: 1, mount: Vector3::new(-0.1, 0.0, 0.08) },
    }
}
