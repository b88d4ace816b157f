//! Acceleration-limited base reference generation (paper Section II-D, Eq. velocity_update, with
//! the acceleration of Eq. acc_admittance and the saturation of Section III).
//!
//! The reference velocity lives in the heading frame H (yaw only, the desired yaw), where the
//! leader's commands and the paper's limits are given: v_H = R(ψ_d)ᵀ ṙ_d. Each tick the
//! compliance stage hands over the commanded acceleration a′ = K_b ⊙ (v_cmd − v_H) + K_f F̂ in H
//! (its tracking part is [`BasePlanner::tracking_acceleration`]), already filtered by the CBF;
//! a′ is clamped per component to ±a_max (as the paper clamps) and integrated:
//!
//! - v_H,k = clamp(v_H,k−1 + a Δt, ±v_max) per component in H;
//! - r_d,k = r_d,k−1 + R(ψ_d,k−1) (v_H,k−1 Δt + ½ a Δt²) (the paper writes ṙ_d,k here, which
//!   counts the acceleration twice; this is the exact update for constant acceleration over the
//!   tick, to first order in the tick's turn);
//! - then v_H,k is saturated within ±δ_v of the estimated velocity in H per component (Section
//!   III), so a pushed robot's reference does not run away from it;
//! - ṙ_d,k = R(ψ_d,k) v_H,k, and the reference acceleration is R(ψ_d) (a + ψ̇_d ẑ × v_H).
//!
//! The paper plans in a fixed frame. While the robot turns, a velocity held in G falls behind the
//! heading: with K_b = 1 /s a steady turn at 0.5 rad/s leaves it atan(0.5 / K_b) ≈ 27° behind
//! the command, which a joystick user walking and turning meets at once. In H a steady command
//! is tracked exactly; without a turn both are the same. K_b = a_max / v_max is the paper's rule
//! per axis, so a push of |F|max settles at v_max on each axis (`planner.k_b` may set one gain
//! for both).
//!
//! Yaw follows the commanded yaw rate through the same rate limit with the x axis's K_b (the
//! paper plans x, y only).

use crate::config::{ConfigError, check, non_negative, positive};
use nalgebra::{Rotation2, Vector2};

/// Limits and gains of the planner: the follower configuration's `[planner]` table.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BasePlannerParams {
    /// Per-component acceleration limit a_max (x, y in B) [m/s²].
    pub max_acceleration_mps2: [f64; 2],
    /// Per-component velocity limit v_max (x, y in G) [m/s].
    pub max_velocity_mps: [f64; 2],
    /// Velocity-tracking gain K_b on both axes [1/s]; 0 takes the paper's a_max / v_max per axis
    /// ([`Self::k_b`]).
    pub k_b: f64,
    /// Half-width δ_v of the band around the estimated velocity [m/s].
    pub velocity_band_mps: f64,
    /// Yaw acceleration limit [rad/s²].
    pub max_yaw_acceleration_radps2: f64,
    /// Yaw rate limit [rad/s].
    pub max_yaw_rate_radps: f64,
}

impl Default for BasePlannerParams {
    fn default() -> Self {
        Self {
            max_acceleration_mps2: [1.0, 1.0],
            max_velocity_mps: [1.0, 0.6],
            k_b: 0.0,
            velocity_band_mps: 0.3,
            max_yaw_acceleration_radps2: 2.0,
            max_yaw_rate_radps: 1.5,
        }
    }
}

impl BasePlannerParams {
    /// a_max (x, y in B) [m/s²].
    pub fn max_acceleration(&self) -> Vector2<f64> {
        Vector2::from(self.max_acceleration_mps2)
    }

    /// v_max (x, y in G) [m/s].
    pub fn max_velocity(&self) -> Vector2<f64> {
        Vector2::from(self.max_velocity_mps)
    }

    /// The gains in force per axis (x, y in H): `k_b` on both when set, else the paper's
    /// K_b = a_max / v_max (Eq. after acc_admittance) per axis [1/s].
    pub fn k_b(&self) -> Vector2<f64> {
        if self.k_b > 0.0 {
            Vector2::repeat(self.k_b)
        } else {
            self.max_acceleration().component_div(&self.max_velocity())
        }
    }

    /// Checks the limits and gains, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            self.max_acceleration_mps2.iter().all(|&a| positive(a)),
            "planner.max_acceleration_mps2",
            "expected > 0",
        )?;
        check(
            self.max_velocity_mps.iter().all(|&v| positive(v)),
            "planner.max_velocity_mps",
            "expected > 0",
        )?;
        check(non_negative(self.k_b), "planner.k_b", "expected ≥ 0 (0: a_max / v_max)")?;
        check(positive(self.velocity_band_mps), "planner.velocity_band_mps", "expected > 0")?;
        check(
            positive(self.max_yaw_acceleration_radps2) && positive(self.max_yaw_rate_radps),
            "planner",
            "expected positive yaw limits",
        )
    }
}

/// What the planner is told each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerInput {
    /// The commanded acceleration a′ (x, y in H): tracking, admittance and the CBF's
    /// correction, before the clamp [m/s²].
    pub acceleration: Vector2<f64>,
    /// The commanded yaw rate [rad/s].
    pub yaw_rate_command: f64,
    /// The estimated base velocity (x, y in G) [m/s].
    pub estimated_velocity: Vector2<f64>,
}

/// The desired base motion in the horizontal plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseReference {
    /// r_d (G) [m].
    pub position: Vector2<f64>,
    /// ṙ_d (G) [m/s].
    pub velocity: Vector2<f64>,
    /// The acceleration applied this tick (G) [m/s²].
    pub acceleration: Vector2<f64>,
    /// Desired yaw [rad].
    pub yaw: f64,
    /// Desired yaw rate [rad/s].
    pub yaw_rate: f64,
}

/// The base planner.
#[derive(Debug, Clone, PartialEq)]
pub struct BasePlanner {
    params: BasePlannerParams,
    /// K_b in force per axis ([`BasePlannerParams::k_b`]).
    k_b: Vector2<f64>,
    /// v_H, the reference velocity in the heading frame [m/s].
    heading_velocity: Vector2<f64>,
    reference: BaseReference,
}

impl BasePlanner {
    /// A planner starting at rest at `position`, heading `yaw`.
    pub fn new(params: BasePlannerParams, position: Vector2<f64>, yaw: f64) -> Self {
        Self {
            params,
            k_b: params.k_b(),
            heading_velocity: Vector2::zeros(),
            reference: BaseReference {
                position,
                velocity: Vector2::zeros(),
                acceleration: Vector2::zeros(),
                yaw,
                yaw_rate: 0.0,
            },
        }
    }

    /// The current reference.
    pub fn reference(&self) -> &BaseReference {
        &self.reference
    }

    /// The reference velocity in the heading frame, v_H [m/s].
    pub fn heading_velocity(&self) -> Vector2<f64> {
        self.heading_velocity
    }

    /// Re-anchors the reference at a pose and a velocity in G (e.g. the estimate, after a fall
    /// or at start).
    pub fn reset(&mut self, position: Vector2<f64>, velocity: Vector2<f64>, yaw: f64) {
        self.heading_velocity = Rotation2::new(yaw).inverse() * velocity;
        self.reference = BaseReference {
            position,
            velocity,
            acceleration: Vector2::zeros(),
            yaw,
            yaw_rate: 0.0,
        };
    }

    /// The tracking part of the commanded acceleration, K_b ⊙ (v_cmd − v_H) in H: the caller
    /// adds the admittance term and filters the sum.
    pub fn tracking_acceleration(&self, velocity_command: &Vector2<f64>) -> Vector2<f64> {
        (velocity_command - self.heading_velocity).component_mul(&self.k_b)
    }

    /// One tick of `dt` seconds (module doc).
    pub fn step(&mut self, input: &PlannerInput, dt: f64) -> &BaseReference {
        let p = &self.params;
        let r = &mut self.reference;
        let heading = Rotation2::new(r.yaw);
        let a = input.acceleration.zip_map(&p.max_acceleration(), |a, m| a.clamp(-m, m));
        let previous = self.heading_velocity;
        let velocity = (previous + a * dt).zip_map(&p.max_velocity(), |v, m| v.clamp(-m, m));
        let estimated = heading.inverse() * input.estimated_velocity;
        let band = p.velocity_band_mps;
        let velocity = velocity.zip_map(&estimated, |v, e| v.clamp(e - band, e + band));
        r.position += heading * (previous * dt + a * (0.5 * dt * dt));
        let yaw_acceleration = ((input.yaw_rate_command - r.yaw_rate) * self.k_b.x)
            .clamp(-p.max_yaw_acceleration_radps2, p.max_yaw_acceleration_radps2);
        let previous_rate = r.yaw_rate;
        r.yaw_rate = (previous_rate + yaw_acceleration * dt)
            .clamp(-p.max_yaw_rate_radps, p.max_yaw_rate_radps);
        r.yaw += previous_rate * dt + 0.5 * yaw_acceleration * dt * dt;
        self.heading_velocity = velocity;
        let heading = Rotation2::new(r.yaw);
        r.velocity = heading * velocity;
        // d/dt R(ψ) v_H = R(ψ) (v̇_H + ψ̇ ẑ × v_H).
        r.acceleration = heading * (a + Vector2::new(-velocity.y, velocity.x) * r.yaw_rate);
        &self.reference
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> BasePlannerParams {
        BasePlannerParams {
            max_acceleration_mps2: [1.0, 0.8],
            max_velocity_mps: [1.0, 0.5],
            k_b: 0.0,
            velocity_band_mps: 10.0,
            max_yaw_acceleration_radps2: 2.0,
            max_yaw_rate_radps: 1.5,
        }
    }

    fn tracking(command: Vector2<f64>) -> Tracking {
        Tracking { command, yaw_rate_command: 0.0, extra: Vector2::zeros(), estimated: None }
    }

    /// A velocity command, held: each step tracks it with the planner's own K_b term.
    struct Tracking {
        command: Vector2<f64>,
        yaw_rate_command: f64,
        extra: Vector2<f64>,
        /// The estimated velocity; `None` follows the reference itself.
        estimated: Option<Vector2<f64>>,
    }

    impl Tracking {
        fn step<'a>(&self, planner: &'a mut BasePlanner, dt: f64) -> &'a BaseReference {
            let input = PlannerInput {
                acceleration: planner.tracking_acceleration(&self.command) + self.extra,
                yaw_rate_command: self.yaw_rate_command,
                estimated_velocity: self.estimated.unwrap_or(planner.reference().velocity),
            };
            planner.step(&input, dt)
        }
    }

    #[test]
    fn the_velocity_settles_on_the_command_as_a_first_order_system() {
        let mut planner = BasePlanner::new(params(), Vector2::zeros(), 0.0);
        let dt = 0.002;
        let input = tracking(Vector2::new(0.5, 0.0));
        for k in 0..2500 {
            input.step(&mut planner, dt);
            // Below the acceleration limit v = v_cmd (1 − e^{−K_b t}) (the paper's closed form).
            let t = (k + 1) as f64 * dt;
            let expected = 0.5 * (1.0 - (-t).exp());
            assert!(
                (planner.reference().velocity.x - expected).abs() < 2e-3,
                "{t}: {}",
                planner.reference().velocity.x
            );
        }
    }

    #[test]
    fn limits_hold_and_position_integrates_exactly() {
        let mut planner = BasePlanner::new(params(), Vector2::new(1.0, 2.0), 0.7);
        let dt = 0.002;
        let input = tracking(Vector2::new(5.0, -5.0));
        let mut expected_position = Vector2::new(1.0, 2.0);
        for _ in 0..3000 {
            let v0 = planner.reference().velocity;
            let r = *input.step(&mut planner, dt);
            let (a_h, v_h) = (Rotation2::new(-0.7) * r.acceleration, planner.heading_velocity());
            assert!(a_h.x.abs() <= 1.0 + 1e-12 && a_h.y.abs() <= 0.8 + 1e-12, "{a_h}");
            assert!(v_h.x.abs() <= 1.0 + 1e-12 && v_h.y.abs() <= 0.5 + 1e-12, "{v_h}");
            assert!((Rotation2::new(0.7) * v_h - r.velocity).norm() < 1e-12);
            expected_position += v0 * dt + r.acceleration * (0.5 * dt * dt);
            assert!((r.position - expected_position).norm() < 1e-12);
        }
    }

    #[test]
    fn a_body_frame_command_moves_along_the_heading() {
        let yaw = std::f64::consts::FRAC_PI_2;
        let mut planner = BasePlanner::new(params(), Vector2::zeros(), yaw);
        let input = tracking(Vector2::new(0.3, 0.0));
        for _ in 0..5000 {
            input.step(&mut planner, 0.002);
        }
        let v = planner.reference().velocity;
        assert!(
            v.x.abs() < 1e-6 && (v.y - 0.3).abs() < 1e-3,
            "forward in B is +y in G at 90°: {v}"
        );
    }

    #[test]
    fn a_steady_walk_and_turn_is_tracked_in_the_heading_frame_without_lag() {
        let mut planner = BasePlanner::new(params(), Vector2::zeros(), 0.0);
        let mut input = tracking(Vector2::new(0.4, 0.2));
        input.yaw_rate_command = 0.5;
        let dt = 0.002;
        for _ in 0..10_000 {
            input.step(&mut planner, dt);
        }
        let r = *planner.reference();
        assert!((r.yaw_rate - 0.5).abs() < 1e-6);
        // In H the command, exactly; in G the same velocity turned by the heading.
        assert!((planner.heading_velocity() - Vector2::new(0.4, 0.2)).norm() < 1e-9);
        let expected = Rotation2::new(r.yaw) * Vector2::new(0.4, 0.2);
        assert!((r.velocity - expected).norm() < 1e-9, "{} vs {expected}", r.velocity);
        // The acceleration is the centripetal one, ψ̇ ẑ × ṙ_d, perpendicular to the velocity (a
        // velocity held in G would have lagged the heading by atan(ψ̇ / K_b) = atan(0.5)).
        let centripetal = Vector2::new(-r.velocity.y, r.velocity.x) * r.yaw_rate;
        assert!((r.acceleration - centripetal).norm() < 1e-9, "{}", r.acceleration);
    }

    #[test]
    fn k_b_is_the_papers_rule_per_axis_unless_set() {
        let p = params();
        assert_eq!(p.k_b(), Vector2::new(1.0 / 1.0, 0.8 / 0.5));
        let set = BasePlannerParams { k_b: 2.0, ..p };
        assert_eq!(set.k_b(), Vector2::new(2.0, 2.0));
        // First order on each axis with its own gain: v_y(t) = v (1 − e^{−K_b,y t}).
        let mut planner = BasePlanner::new(p, Vector2::zeros(), 0.3);
        let input = tracking(Vector2::new(0.0, 0.1));
        for _ in 0..500 {
            input.step(&mut planner, 0.002);
        }
        let expected = 0.1 * (1.0 - (-1.6f64 * 1.0).exp());
        let v = planner.heading_velocity();
        assert!((v.y - expected).abs() < 2e-3 && v.x.abs() < 1e-12, "{v}");
    }

    #[test]
    fn the_reference_stays_within_the_band_around_the_estimate() {
        let mut p = params();
        p.velocity_band_mps = 0.1;
        let mut planner = BasePlanner::new(p, Vector2::zeros(), 0.0);
        let mut input = tracking(Vector2::new(1.0, 0.0));
        input.estimated = Some(Vector2::new(0.0, -0.4));
        for _ in 0..2000 {
            let r = input.step(&mut planner, 0.002);
            assert!(
                r.velocity.x <= 0.1 + 1e-12 && (r.velocity.y + 0.4).abs() <= 0.1 + 1e-12,
                "{}",
                r.velocity
            );
        }
    }

    #[test]
    fn the_commanded_acceleration_is_clamped_per_axis() {
        let mut planner = BasePlanner::new(params(), Vector2::zeros(), 0.0);
        let mut input = tracking(Vector2::zeros());
        input.extra = Vector2::new(3.0, 0.2);
        let r = input.step(&mut planner, 0.002);
        assert_eq!(r.acceleration, Vector2::new(1.0, 0.2));
    }

    #[test]
    fn yaw_follows_the_rate_command_within_its_limits() {
        let mut planner = BasePlanner::new(params(), Vector2::zeros(), 0.0);
        let mut input = tracking(Vector2::zeros());
        input.yaw_rate_command = 3.0;
        let mut last = 0.0;
        for _ in 0..3000 {
            let r = input.step(&mut planner, 0.002);
            assert!(r.yaw_rate <= 1.5 + 1e-12 && r.yaw_rate - last <= 2.0 * 0.002 + 1e-12);
            last = r.yaw_rate;
        }
        assert!((last - 1.5).abs() < 1e-9);
    }
}
