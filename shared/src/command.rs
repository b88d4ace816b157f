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
