//! Footstep placement (paper Section III): where a swing foot lands relative to its hip.
//!
//! d_i = ½ ṙ_hi φ_st t_g + k_cp √(z_hi / ‖g‖) (ṙ_b − ṙ_b,d), in the horizontal plane, with ṙ_hi
//! the estimated hip velocity, ṙ_b and ṙ_b,d the estimated and desired base velocities and z_hi
//! the desired hip height; the touchdown target is r_pi = r_hi,d + d_i, r_hi,d the desired hip
//! position at the next touchdown. The first term is Raibert's heuristic on the hip's actual
//! velocity, the second the capture point scaled by k_cp. The offset is clamped to the leg's
//! horizontal reach, and the clamp is reported: Algorithm 1 slows the gait when it binds.

use crate::config::{ConfigError, check, non_negative, positive};
use nalgebra::{Vector2, Vector3};

/// A touchdown target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footstep {
    /// Target position in the world; z is the ground height given.
    pub position: Vector3<f64>,
    /// The horizontal offset d_i from the hip actually used (after the reach clamp).
    pub offset: Vector2<f64>,
    /// Whether the reach limit clamped the offset (Algorithm 1's d_limit).
    pub reach_limited: bool,
}

/// The paper's capture-point term k_cp √(z / g) (ṙ_b − ṙ_b,d).
pub fn capture_point_offset(
    k_cp: f64,
    hip_height: f64,
    gravity: f64,
    base_velocity: Vector2<f64>,
    desired_velocity: Vector2<f64>,
) -> Vector2<f64> {
    (base_velocity - desired_velocity) * (k_cp * (hip_height.max(0.0) / gravity).sqrt())
}

/// Inputs of the footstep rule for one leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootstepInput {
    /// Desired hip position at the next touchdown (world).
    pub hip_at_touchdown: Vector3<f64>,
    /// Estimated hip velocity, horizontal (world).
    pub hip_velocity: Vector2<f64>,
    /// Estimated base velocity, horizontal (world).
    pub base_velocity: Vector2<f64>,
    /// Desired base velocity, horizontal (world).
    pub desired_velocity: Vector2<f64>,
    /// Stance fraction φ_st.
    pub stance_fraction: f64,
    /// Gait period t_g [s].
    pub period_s: f64,
    /// Ground height under the hip [m].
    pub ground_height: f64,
}

/// Parameters of the footstep rule: the follower configuration's `[footstep]` table.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootstepParams {
    /// Capture-point gain k_cp.
    pub k_cp: f64,
    /// Largest horizontal offset from the hip the leg can reach [m].
    pub reach_m: f64,
}

impl Default for FootstepParams {
    fn default() -> Self {
        Self { k_cp: 1.0, reach_m: 0.28 }
    }
}

impl FootstepParams {
    /// Checks the gain and reach, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(non_negative(self.k_cp), "footstep.k_cp", "expected ≥ 0")?;
        check(positive(self.reach_m), "footstep.reach_m", "expected > 0")
    }
}

/// The touchdown target of the paper's footstep rule under gravity ‖g‖ = `gravity` [m/s²].
pub fn plan(input: &FootstepInput, params: &FootstepParams, gravity: f64) -> Footstep {
    let hip_height = input.hip_at_touchdown.z - input.ground_height;
    let raibert = input.hip_velocity * (0.5 * input.stance_fraction * input.period_s);
    let capture = capture_point_offset(
        params.k_cp,
        hip_height,
        gravity,
        input.base_velocity,
        input.desired_velocity,
    );
    let mut offset = raibert + capture;
    let length = offset.norm();
    let reach_limited = length > params.reach_m;
    if reach_limited {
        offset *= params.reach_m / length;
    }
    Footstep {
        position: Vector3::new(
            input.hip_at_touchdown.x + offset.x,
            input.hip_at_touchdown.y + offset.y,
            input.ground_height,
        ),
        offset,
        reach_limited,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(v: Vector2<f64>, v_des: Vector2<f64>) -> FootstepInput {
        FootstepInput {
            hip_at_touchdown: Vector3::new(1.0, 0.5, 0.28),
            hip_velocity: v,
            base_velocity: v,
            desired_velocity: v_des,
            stance_fraction: 0.5,
            period_s: 0.4,
            ground_height: 0.0,
        }
    }

    const PARAMS: FootstepParams = FootstepParams { k_cp: 0.5, reach_m: 0.15 };

    #[test]
    fn at_the_desired_speed_it_is_raibert_stepping() {
        let v = Vector2::new(0.4, -0.1);
        let step = plan(&input(v, v), &PARAMS, 9.81);
        // Symmetric stepping: half the distance the hip travels during one stance.
        assert!((step.offset - v * 0.5 * 0.5 * 0.4).norm() < 1e-15);
        assert_eq!(step.position.z, 0.0);
        assert!(!step.reach_limited);
    }

    #[test]
    fn running_faster_than_desired_steps_further_out_by_the_capture_point() {
        let v = Vector2::new(0.6, 0.0);
        let slow = plan(&input(v, v), &PARAMS, 9.81);
        let fast = plan(&input(v, Vector2::new(0.2, 0.0)), &PARAMS, 9.81);
        let extra = fast.offset - slow.offset;
        let expected = 0.5 * (0.28f64 / 9.81).sqrt() * 0.4;
        assert!((extra.x - expected).abs() < 1e-15 && extra.y.abs() < 1e-15);
    }

    #[test]
    fn the_reach_clamp_keeps_the_direction_and_says_so() {
        let v = Vector2::new(3.0, 4.0);
        let step = plan(&input(v, Vector2::zeros()), &PARAMS, 9.81);
        assert!(step.reach_limited);
        assert!((step.offset.norm() - 0.15).abs() < 1e-15);
        assert!((step.offset.normalize() - v.normalize()).norm() < 1e-12);
    }
}
