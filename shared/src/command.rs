//! The leader's command to its follower (paper Section II-D): a velocity in the follower's
//! base frame, v_cmd = [v_x, v_y, ω_z].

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
