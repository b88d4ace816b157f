//! Leg and joint naming shared by every process (docs/conventions.md, Legs and joints).
//!
//! Legs are in the paper's order FL, FR, RL, RR = 0, 1, 2, 3; within a leg the joints are hip
//! (abduction, about x), thigh (about y) and calf (knee, about y). The joint names are the MuJoCo
//! Menagerie's. The Go2 SDK's motor order (FR, FL, RR, RL) is not here on purpose: it exists only
//! in [`crate::go2`], which the hardware adapter and its simulated twin use at their boundary.

use std::fmt;

/// Number of legs.
pub const LEG_COUNT: usize = 4;
/// Number of actuated joints (three per leg).
pub const JOINT_COUNT: usize = 12;

/// A leg, in the paper's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Leg {
    /// Front left, index 0.
    FrontLeft,
    /// Front right, index 1.
    FrontRight,
    /// Rear left, index 2.
    RearLeft,
    /// Rear right, index 3.
    RearRight,
}

impl Leg {
    /// All legs in index order.
    pub const ALL: [Leg; LEG_COUNT] =
        [Leg::FrontLeft, Leg::FrontRight, Leg::RearLeft, Leg::RearRight];

    /// The leg's index (0-3).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The leg's prefix in joint and body names: `FL`, `FR`, `RL` or `RR`.
    pub const fn prefix(self) -> &'static str {
        match self {
            Leg::FrontLeft => "FL",
            Leg::FrontRight => "FR",
            Leg::RearLeft => "RL",
            Leg::RearRight => "RR",
        }
    }

    /// +1 for front legs, −1 for rear legs (the sign of the hip's x offset).
    pub const fn fore_aft_sign(self) -> f64 {
        match self {
            Leg::FrontLeft | Leg::FrontRight => 1.0,
            Leg::RearLeft | Leg::RearRight => -1.0,
        }
    }

    /// +1 for left legs, −1 for right legs (the sign of the hip's y offset).
    pub const fn side_sign(self) -> f64 {
        match self {
            Leg::FrontLeft | Leg::RearLeft => 1.0,
            Leg::FrontRight | Leg::RearRight => -1.0,
        }
    }
}

impl fmt::Display for Leg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.prefix())
    }
}

/// A joint's place within its leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LegJoint {
    /// Abduction/adduction about the trunk's x axis.
    Hip,
    /// Hip pitch about y.
    Thigh,
    /// Knee about y.
    Calf,
}

impl LegJoint {
    /// The three joints from the trunk outwards.
    pub const ALL: [LegJoint; 3] = [LegJoint::Hip, LegJoint::Thigh, LegJoint::Calf];

    /// The joint's suffix in names: `hip`, `thigh` or `calf`.
    pub const fn suffix(self) -> &'static str {
        match self {
            LegJoint::Hip => "hip",
            LegJoint::Thigh => "thigh",
            LegJoint::Calf => "calf",
        }
    }
}

/// The index of a joint in the 12-vector of joint quantities: `3 · leg + joint`.
pub const fn joint_index(leg: Leg, joint: LegJoint) -> usize {
    3 * leg.index() + joint as usize
}

/// The 12 joint names in tandem's order (FL, FR, RL, RR × hip, thigh, calf).
pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "FL_hip_joint",
    "FL_thigh_joint",
    "FL_calf_joint",
    "FR_hip_joint",
    "FR_thigh_joint",
    "FR_calf_joint",
    "RL_hip_joint",
    "RL_thigh_joint",
    "RL_calf_joint",
    "RR_hip_joint",
    "RR_thigh_joint",
    "RR_calf_joint",
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_names_follow_leg_and_joint_order() {
        for leg in Leg::ALL {
            for joint in LegJoint::ALL {
                let expected = format!("{}_{}_joint", leg.prefix(), joint.suffix());
                assert_eq!(JOINT_NAMES[joint_index(leg, joint)], expected);
            }
        }
    }

    #[test]
    fn leg_signs_match_prefixes() {
        for leg in Leg::ALL {
            let name = leg.prefix();
            assert_eq!(leg.fore_aft_sign() > 0.0, name.starts_with('F'));
            assert_eq!(leg.side_sign() > 0.0, name.ends_with('L'));
        }
    }
}
