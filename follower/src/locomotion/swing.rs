//! Swing-foot trajectories: from the liftoff point to the touchdown target over the swing
//! duration, with a configurable apex.
//!
//! With u = t / T the swing progress and s(u) = 3u² − 2u³, the foot moves
//! p(u) = p₀ + (p₁ − p₀) s(u) + h · 16u²(1 − u)² ẑ: it starts and lands with zero velocity, and
//! rises h above the straight line at mid-swing. Velocity and acceleration are the exact
//! derivatives, for the swing leg's feed-forward.

use crate::config::{ConfigError, check, non_negative};
use nalgebra::Vector3;

/// The follower configuration's `[swing]` table: the apex and the Cartesian gains of a swing
/// leg.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwingParams {
    /// Apex above the straight liftoff-touchdown line [m].
    pub apex_m: f64,
    /// Cartesian stiffness (world frame) [N/m].
    pub kp: f64,
    /// Cartesian damping [N·s/m].
    pub kd: f64,
}

impl Default for SwingParams {
    fn default() -> Self {
        Self { apex_m: 0.07, kp: 500.0, kd: 15.0 }
    }
}

impl SwingParams {
    /// Checks the apex and gains, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(non_negative(self.apex_m) && self.apex_m < 0.2, "swing.apex_m", "expected 0-0.2 m")?;
        check(non_negative(self.kp) && non_negative(self.kd), "swing", "expected kp, kd ≥ 0")
    }
}

/// A foot's desired position, velocity and acceleration (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootTarget {
    /// Position [m].
    pub position: Vector3<f64>,
    /// Velocity [m/s].
    pub velocity: Vector3<f64>,
    /// Acceleration [m/s²].
    pub acceleration: Vector3<f64>,
}

/// One swing from `start` to `end` lasting `duration_s` with apex height `apex_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingTrajectory {
    /// Liftoff point.
    pub start: Vector3<f64>,
    /// Touchdown target.
    pub end: Vector3<f64>,
    /// Swing duration T [s].
    pub duration_s: f64,
    /// Apex height h above the straight line [m].
    pub apex_m: f64,
}

impl SwingTrajectory {
    /// The target at swing progress `u` ∈ [0, 1] (clamped).
    pub fn at(&self, u: f64) -> FootTarget {
        let u = u.clamp(0.0, 1.0);
        let t = self.duration_s;
        let (s, ds, dds) = (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u), 6.0 - 12.0 * u);
        // Bump b(u) = 16 u² (1 − u)².
        let b = 16.0 * u * u * (1.0 - u) * (1.0 - u);
        let db = 32.0 * u * (1.0 - u) * (1.0 - 2.0 * u);
        let ddb = 32.0 * (1.0 - 6.0 * u + 6.0 * u * u);
        let delta = self.end - self.start;
        let up = Vector3::z() * self.apex_m;
        FootTarget {
            position: self.start + delta * s + up * b,
            velocity: (delta * ds + up * db) / t,
            acceleration: (delta * dds + up * ddb) / (t * t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn swing() -> SwingTrajectory {
        SwingTrajectory {
            start: Vector3::new(0.1, 0.2, 0.0),
            end: Vector3::new(0.25, 0.15, 0.01),
            duration_s: 0.15,
            apex_m: 0.07,
        }
    }

    #[test]
    fn starts_and_lands_at_rest_on_its_end_points() {
        let s = swing();
        let (a, b) = (s.at(0.0), s.at(1.0));
        assert!((a.position - s.start).norm() < 1e-15 && (b.position - s.end).norm() < 1e-15);
        assert!(a.velocity.norm() < 1e-15 && b.velocity.norm() < 1e-15);
        let mid = s.at(0.5);
        let line = 0.5 * (s.start + s.end);
        assert!(
            (mid.position - line - Vector3::new(0.0, 0.0, 0.07)).norm() < 1e-15,
            "apex above the line"
        );
    }

    #[test]
    fn velocity_and_acceleration_are_the_derivatives() {
        let s = swing();
        let h = 1e-6;
        for k in 1..20 {
            let u = k as f64 / 20.0;
            let dt = h * s.duration_s;
            let fd_v = (s.at(u + h).position - s.at(u - h).position) / (2.0 * dt);
            let fd_a = (s.at(u + h).velocity - s.at(u - h).velocity) / (2.0 * dt);
            assert!((fd_v - s.at(u).velocity).norm() < 1e-6, "{u}");
            assert!((fd_a - s.at(u).acceleration).norm() < 1e-3, "{u}");
        }
    }
}
