//! The leader's command to its follower (paper Section II-D): a velocity in the follower's
//! base frame, v_cmd = [v_x, v_y, ω_z].

use crate::msg::builtin_interfaces::Time;
use crate::msg::geometry_msgs::{Twist, TwistStamped, Vector3};
use crate::msg::std_msgs::Header;

/// A planar velocity command in the base frame B.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VelocityCommand {
    /// Forward velocity [m/s].
    pub vx: f64,
    /// Leftward velocity [m/s].
    pub vy: f64,
    /// Yaw rate, counter-clockwise seen from above [rad/s].
    pub yaw_rate: f64,
}

impl VelocityCommand {
    /// Standing still.
    pub const STOP: Self = Self { vx: 0.0, vy: 0.0, yaw_rate: 0.0 };

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.vx.is_finite() && self.vy.is_finite() && self.yaw_rate.is_finite()
    }

    /// The command on the wire: `geometry_msgs/TwistStamped` in frame `base`, stamped
    /// `time_s` on the sender's clock.
    pub fn stamped(&self, time_s: f64) -> TwistStamped {
        TwistStamped {
            header: Header::new(Time::from_seconds(time_s), "base"),
            twist: Twist {
                linear: Vector3 { x: self.vx, y: self.vy, z: 0.0 },
                angular: Vector3 { x: 0.0, y: 0.0, z: self.yaw_rate },
            },
        }
    }

    /// The planar part of a twist (linear x, y and angular z; the rest is not a command).
    pub fn from_twist(twist: &Twist) -> Self {
        Self { vx: twist.linear.x, vy: twist.linear.y, yaw_rate: twist.angular.z }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_comes_back_from_its_stamped_twist() {
        let command = VelocityCommand { vx: 0.4, vy: -0.2, yaw_rate: 0.7 };
        let stamped = command.stamped(12.25);
        assert_eq!(VelocityCommand::from_twist(&stamped.twist), command);
        assert_eq!(stamped.header.stamp.to_seconds(), 12.25);
        assert_eq!(stamped.header.frame_id, "base");
    }
}

/// Joint-level commands for the 12 motors, with the Go2's low-level semantics: each motor
/// applies τ = effort + kp (position − q) + kd (velocity − q̇), then its torque limit.
/// Joint order is [`crate::robot::JOINT_NAMES`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointCommand {
    /// Target angles, rad.
    pub position: [f64; 12],
    /// Target rates [rad/s].
    pub velocity: [f64; 12],
    /// Feed-forward torques [N·m].
    pub effort: [f64; 12],
    /// Position gains [N·m/rad].
    pub kp: [f64; 12],
    /// Velocity gains [N·m·s/rad].
    pub kd: [f64; 12],
}

impl JointCommand {
    /// All motors off: no torque.
    pub const OFF: Self = Self {
        position: [0.0; 12],
        velocity: [0.0; 12],
        effort: [0.0; 12],
        kp: [0.0; 12],
        kd: [0.0; 12],
    };

    /// The torque each motor asks for at joint angles `q` and rates `qd` (before limits).
    pub fn torques(&self, q: &[f64; 12], qd: &[f64; 12]) -> [f64; 12] {
        std::array::from_fn(|i| {
            self.effort[i]
                + self.kp[i] * (self.position[i] - q[i])
                + self.kd[i] * (self.velocity[i] - qd[i])
        })
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        [&self.position, &self.velocity, &self.effort, &self.kp, &self.kd]
            .iter()
            .all(|a| a.iter().all(|v| v.is_finite()))
    }
}
