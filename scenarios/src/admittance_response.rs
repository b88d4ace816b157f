//! `admittance_response_error`: how far a follower's true motion under a scripted force on its
//! trunk is from the paper's admittance law (Section II-E, Eq. acc_admittance), integrated here
//! on its own from that force: written again from the equation rather than by calling the
//! follower's `AdmittanceLaw` and `BasePlanner`, so that a fault there cannot score itself.
//!
//! The law, for a robot told to stand, is per axis of the yaw-only heading frame
//! v̇ = K_f F − K_b v, within ±a_max and ±v_max, with K_f = a_max / (μ N) and K_b = a_max / v_max
//! (or the configured K_b), F the horizontal force less the dead band (F (1 − d/|F|) beyond
//! d, else 0), N the robot's weight less the force's vertical part: the follower's own
//! configuration gives a_max, v_max, K_b, d and μ. Its response v_law is integrated at every
//! physics step.
//!
//! The robot's true velocity is more than the law's: the force also pushes the trunk against the
//! locomotion's own finite stiffness and damping (the feedback wrench's PD on the reference), and
//! under a force that keeps changing that part is as large as the law's (in `paper-push-pull`
//! with the admittance off, the trunk still sways at 0.08 m/s forward and 0.14 m/s sideways). A
//! single-frequency force, the paper's push-pull or its circular force, cannot tell the two
//! apart: a least-squares fit of v̄ on v_law, F and Ḟ there gave the law's gain as 0.3 with the
//! admittance on and −0.9 with it off. Once a force has been held for [`SETTLED_S`], the
//! stiffness holds its share still and only the law moves the robot; so the metric is scored
//! on windows of constant force:
//!
//! ‖v̄ − v̄_law‖ / ‖v̄_law‖ (RMS over the samples at least [`SETTLED_S`] into a window of constant
//! force beyond the dead band, from `tracking_after_s`),
//!
//! with v̄ the true trunk-origin velocity in the heading frame and both averaged over the same
//! gait period. A follower that ignores the force scores 1, one that moves against it 2, a
//! faithful one its steady-state error. Absent without such a window.

use crate::metrics::{Metrics, WindowMean};
use nalgebra::{Rotation2, Vector2, Vector3};
use tandem_follower::config::FollowerConfig;

/// The law's figures, from a follower configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmittanceLawFigures {
    /// a_max per heading axis [m/s²].
    pub max_acceleration: Vector2<f64>,
    /// v_max per heading axis [m/s].
    pub max_velocity: Vector2<f64>,
    /// K_b per heading axis [1/s].
    pub k_b: Vector2<f64>,
    /// The dead band d [N].
    pub dead_band_n: f64,
    /// μ.
    pub friction: f64,
    /// The floor of |F|max [N].
    pub min_max_force_n: f64,
}

impl AdmittanceLawFigures {
    /// The figures `config` gives (whether or not its admittance is enabled: the law is what
    /// the follower is scored against).
    pub fn of(config: &FollowerConfig) -> Self {
        Self {
            max_acceleration: config.planner.max_acceleration(),
            max_velocity: config.planner.max_velocity(),
            k_b: config.planner.k_b(),
            dead_band_n: config.admittance.dead_band_n,
            friction: config.ground.friction,
            min_max_force_n: config.admittance.min_max_force_n,
        }
    }

    /// v̇ of the law at velocity `v` under the horizontal force `force` (both in the heading
    /// frame) with the normal force `normal_n`.
    pub fn acceleration(
        &self,
        v: &Vector2<f64>,
        force: &Vector2<f64>,
        normal_n: f64,
    ) -> Vector2<f64> {
        let magnitude = force.norm();
        let banded = if magnitude > self.dead_band_n {
            force * (1.0 - self.dead_band_n / magnitude)
        } else {
            Vector2::zeros()
        };
        let max_force = (self.friction * normal_n.max(0.0)).max(self.min_max_force_n);
        let k_f = self.max_acceleration / max_force;
        let a = k_f.component_mul(&banded) - self.k_b.component_mul(v);
        a.zip_map(&self.max_acceleration, |a, limit| a.clamp(-limit, limit))
    }
}

/// How long a force must have been constant before the response is scored: five time constants
/// 1/K_b of the law with the default K_b = 1 /s along x (99 % of its step response) [s].
pub const SETTLED_S: f64 = 5.0;

/// The accumulator.
#[derive(Debug, Clone)]
pub struct AdmittanceResponse {
    law: AdmittanceLawFigures,
    weight_n: f64,
    after_s: f64,
    last_s: Option<f64>,
    velocity: Vector2<f64>,
    truth: WindowMean<Vector2<f64>>,
    modelled: WindowMean<Vector2<f64>>,
    /// The force in the last step and since when it has been that.
    force: Option<(Vector3<f64>, f64)>,
    error_squares: f64,
    law_squares: f64,
}

impl AdmittanceResponse {
    /// The response of a robot of weight `weight_n` to `law`, scored from `after_s`, both
    /// velocities averaged over `averaging_s`.
    pub fn new(law: AdmittanceLawFigures, weight_n: f64, after_s: f64, averaging_s: f64) -> Self {
        Self {
            law,
            weight_n,
            after_s,
            last_s: None,
            velocity: Vector2::zeros(),
            truth: WindowMean::new(averaging_s, Vector2::zeros()),
            modelled: WindowMean::new(averaging_s, Vector2::zeros()),
            force: None,
            error_squares: 0.0,
            law_squares: 0.0,
        }
    }

    /// One physics step ending at `time_s`: the scripted force on the trunk during it (world),
    /// and the true heading and trunk-origin velocity (world) at its end.
    pub fn sample(&mut self, time_s: f64, force: &Vector3<f64>, yaw: f64, velocity: &Vector3<f64>) {
        let to_heading = Rotation2::new(-yaw);
        let dt = time_s - self.last_s.unwrap_or(time_s);
        self.last_s = Some(time_s);
        let heading_force = to_heading * force.xy();
        let a = self.law.acceleration(&self.velocity, &heading_force, self.weight_n - force.z);
        self.velocity = (self.velocity + a * dt)
            .zip_map(&self.law.max_velocity, |v, limit| v.clamp(-limit, limit));
        let truth = self.truth.add(time_s, to_heading * velocity.xy());
        let modelled = self.modelled.add(time_s, self.velocity);
        let since = match self.force {
            Some((last, since)) if last == *force => since,
            _ => time_s,
        };
        self.force = Some((*force, since));
        let settled = time_s - since >= SETTLED_S && force.xy().norm() > self.law.dead_band_n;
        if settled && time_s >= self.after_s {
            self.error_squares += (truth - modelled).norm_squared();
            self.law_squares += modelled.norm_squared();
        }
    }

    /// Writes `admittance_response_error` after `prefix`.
    pub fn write(&self, prefix: &str, metrics: &mut Metrics) {
        if self.law_squares > 0.0 {
            metrics.set(
                format!("{prefix}admittance_response_error"),
                Some((self.error_squares / self.law_squares).sqrt()),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> AdmittanceLawFigures {
        AdmittanceLawFigures::of(&FollowerConfig::default())
    }

    /// A constant push of F beyond the dead band settles at K_f (F − d) / K_b per axis, which
    /// is v_max · (F − d) / |F|max: the paper's steady state.
    #[test]
    fn the_law_settles_where_the_paper_puts_it() {
        let law = law();
        let weight = 150.0;
        let force = Vector2::new(30.0, 0.0);
        let mut v = Vector2::zeros();
        for _ in 0..20_000 {
            v += law.acceleration(&v, &force, weight) * 1e-3;
        }
        let max_force = law.friction * weight;
        let steady = law.max_velocity.x * (30.0 - law.dead_band_n) / max_force;
        assert!((v.x - steady).abs() < 1e-6, "{v} vs {steady}");
        assert!(v.y.abs() < 1e-12);
        // Within the dead band nothing moves.
        let still = law.acceleration(&Vector2::zeros(), &Vector2::new(2.0, 0.0), weight);
        assert_eq!(still.norm(), 0.0);
    }

    /// A robot whose velocity is `follow` times the law's plus `stiffness` times the force's
    /// rate (a spring: it gives way while the force changes), under force steps held 6 s.
    fn score(follow: f64, stiffness: f64) -> Option<f64> {
        let law = law();
        let mut response = AdmittanceResponse::new(law, 150.0, 2.0, 0.3);
        let mut model = Vector2::zeros();
        let mut last = Vector3::zeros();
        for k in 1..=24_000 {
            let t = k as f64 * 1e-3;
            let force = match (t / 6.0) as u32 {
                0 => Vector3::new(20.0, 0.0, 0.0),
                1 => Vector3::new(0.0, -15.0, 0.0),
                2 => Vector3::zeros(),
                _ => Vector3::new(-12.0, 12.0, 0.0),
            };
            model += law.acceleration(&model, &force.xy(), 150.0) * 1e-3;
            let v = Vector3::new(follow * model.x, follow * model.y, 0.0)
                + (force - last) / 1e-3 * stiffness;
            last = force;
            response.sample(t, &force, 0.0, &v);
        }
        let mut m = Metrics::default();
        response.write("", &mut m);
        m.get("admittance_response_error").flatten()
    }

    /// A faithful follower scores 0, one that ignores the force 1, one that moves against it 2,
    /// however soft its locomotion; a force never held long enough scores nothing.
    #[test]
    fn faithful_ignoring_and_flipped_followers_score_apart() {
        for stiffness in [0.0, 1e-3] {
            let score = |follow| score(follow, stiffness).unwrap();
            assert!(score(1.0) < 1e-4, "{}", score(1.0));
            assert!((score(0.0) - 1.0).abs() < 1e-9);
            assert!((score(-1.0) - 2.0).abs() < 1e-4);
            assert!((score(0.8) - 0.2).abs() < 1e-4);
        }
        let mut response = AdmittanceResponse::new(law(), 150.0, 0.0, 0.3);
        for k in 1..=20_000 {
            let t = k as f64 * 1e-3;
            let force = Vector3::new(20.0 * (0.5 * t).sin(), 0.0, 0.0);
            response.sample(t, &force, 0.0, &Vector3::zeros());
        }
        let mut m = Metrics::default();
        response.write("", &mut m);
        assert_eq!(m.get("admittance_response_error"), None);
    }

    /// The law lives in the heading frame: a robot facing +y pushed along world y moves forward
    /// in its own frame, and scores the same as one facing +x pushed along x.
    #[test]
    fn the_response_is_scored_in_the_heading_frame() {
        let law = law();
        let run = |yaw: f64| {
            let mut response = AdmittanceResponse::new(law, 150.0, 0.0, 0.3);
            let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
            for k in 1..=8000 {
                let t = k as f64 * 1e-3;
                // Half the law's response, forward and to the left in the robot's frame.
                let v = turn * Vector3::new(0.05 * (1.0 - (-t).exp()), 0.02, 0.0);
                response.sample(t, &(turn * Vector3::new(25.0, 10.0, 0.0)), yaw, &v);
            }
            let mut m = Metrics::default();
            response.write("", &mut m);
            m.get("admittance_response_error").flatten().unwrap()
        };
        assert!((run(0.0) - run(std::f64::consts::FRAC_PI_2)).abs() < 1e-9);
    }
}
