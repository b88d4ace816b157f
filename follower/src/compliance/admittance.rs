//! The admittance law on the base (paper Section II-E, Eq. acc_admittance):
//! a′ = K_b (v_cmd − ṙ_d) + K_f F̂_b^{x,y}, in the heading frame.
//!
//! The gains follow the paper's derivation: for a pure push the planner's velocity obeys
//! v̇ + K_b v = K_f F, so v(t) → K_f F / K_b; asking that the largest force the robot can take,
//! |F|max, give exactly a_max at rest and v_max in steady state gives K_f = a_max / |F|max and
//! K_b = a_max / v_max. |F|max is the largest horizontal force the feet can resist, μ times the
//! estimated total normal force (the paper's "maximum value constraints"), so a loaded robot is
//! stiffer in proportion. A dead band (subtracted, so the law stays continuous) keeps a standing
//! robot from creeping on the estimator's noise.
//!
//! [`AdmittanceLaw::acceleration`] is the K_f term; the K_b term is the base planner's.
//!
//! [`OverloadGuard`] is the controlled stop for a force the feet cannot resist.

use crate::config::{ConfigError, check, non_negative, positive};
use nalgebra::Vector2;

/// Parameters of the law and of its overload guard: the follower configuration's
/// `[admittance]` table. a_max is the planner's and μ the ground's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdmittanceParams {
    /// Move with the estimated external force.
    pub enabled: bool,
    /// Forces below this are ignored, and this much is taken off larger ones [N].
    pub dead_band_n: f64,
    /// |F|max never drops below this (a robot lifted off the ground) [N].
    pub min_max_force_n: f64,
    /// |F̂_xy| > |F|max this long switches to the controlled stop [s].
    pub overload_after_s: f64,
    /// |F̂_xy| ≤ |F|max this long ends the controlled stop [s].
    pub overload_release_s: f64,
}

impl Default for AdmittanceParams {
    fn default() -> Self {
        Self {
            enabled: true,
            dead_band_n: 3.0,
            min_max_force_n: 10.0,
            overload_after_s: 0.3,
            overload_release_s: 2.0,
        }
    }
}

impl AdmittanceParams {
    /// Checks the band, the floor and the guard's delays, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(non_negative(self.dead_band_n), "admittance.dead_band_n", "expected ≥ 0")?;
        check(positive(self.min_max_force_n), "admittance.min_max_force_n", "expected > 0")?;
        check(positive(self.overload_after_s), "admittance.overload_after_s", "expected > 0")?;
        check(
            non_negative(self.overload_release_s),
            "admittance.overload_release_s",
            "expected ≥ 0",
        )
    }
}

/// The law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmittanceLaw {
    params: AdmittanceParams,
    max_acceleration: Vector2<f64>,
    friction: f64,
}

impl AdmittanceLaw {
    /// The law of `params` with the planner's a_max (x, y of the base) [m/s²] and the
    /// ground's μ.
    pub fn new(params: AdmittanceParams, max_acceleration: Vector2<f64>, friction: f64) -> Self {
        Self { params, max_acceleration, friction }
    }

    /// Its parameters.
    pub fn params(&self) -> &AdmittanceParams {
        &self.params
    }

    /// |F|max = μ N for a total normal force N [N].
    pub fn max_force(&self, total_normal_force_n: f64) -> f64 {
        (self.friction * total_normal_force_n.max(0.0)).max(self.params.min_max_force_n)
    }

    /// K_f = a_max / |F|max per axis [m/s² per N].
    pub fn k_f(&self, total_normal_force_n: f64) -> Vector2<f64> {
        self.max_acceleration / self.max_force(total_normal_force_n)
    }

    /// The force after the dead band (same direction, |F| − band, zero inside it).
    pub fn dead_banded(&self, force: &Vector2<f64>) -> Vector2<f64> {
        let magnitude = force.norm();
        if magnitude <= self.params.dead_band_n || !magnitude.is_finite() {
            Vector2::zeros()
        } else {
            force * ((magnitude - self.params.dead_band_n) / magnitude)
        }
    }

    /// K_f F̂_b (the force in the heading frame), with the dead band.
    pub fn acceleration(&self, force: &Vector2<f64>, total_normal_force_n: f64) -> Vector2<f64> {
        self.k_f(total_normal_force_n).component_mul(&self.dead_banded(force))
    }
}

/// The controlled stop for an estimated force beyond what the feet can resist, |F̂_xy| > |F|max
/// (say the leader fell onto the rod). Following such a force would saturate the admittance at
/// v_max and run with it, so instead the robot drops the leader's command and the admittance
/// term: the planner brings the velocity to zero within its acceleration limits and the robot
/// resists, as hard as its feet allow, stepping in place.
///
/// The force must stay beyond |F|max for `overload_after_s` (a push-recovery impulse passes through the
/// estimator's low-pass in well under 0.3 s) and back within it for `overload_release_s` before the
/// robot follows again, so a leader leaning on the rod does not make it lurch on and off. A
/// non-finite force counts as beyond |F|max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverloadGuard {
    after_s: f64,
    release_s: f64,
    over_s: f64,
    within_s: f64,
    stopped: bool,
}

impl OverloadGuard {
    /// A guard with the delays of `params` that has seen no overload.
    pub fn new(params: &AdmittanceParams) -> Self {
        Self {
            after_s: params.overload_after_s,
            release_s: params.overload_release_s,
            over_s: 0.0,
            within_s: 0.0,
            stopped: false,
        }
    }

    /// Takes one tick of `dt` [s] with the horizontal force magnitude `force_n` and the limit
    /// `max_force_n` (|F|max); returns whether the robot is in the controlled stop.
    pub fn update(&mut self, force_n: f64, max_force_n: f64, dt: f64) -> bool {
        if force_n.is_finite() && force_n <= max_force_n {
            self.over_s = 0.0;
            self.within_s += dt;
            if self.stopped && self.within_s >= self.release_s {
                self.stopped = false;
            }
        } else {
            self.within_s = 0.0;
            self.over_s += dt;
            if self.over_s >= self.after_s {
                self.stopped = true;
            }
        }
        self.stopped
    }

    /// Whether the robot is in the controlled stop.
    pub fn stopped(&self) -> bool {
        self.stopped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compliance::base_planner::{BasePlanner, BasePlannerParams, PlannerInput};
    use proptest::prelude::*;

    fn law() -> AdmittanceLaw {
        let params =
            AdmittanceParams { dead_band_n: 3.0, min_max_force_n: 10.0, ..Default::default() };
        AdmittanceLaw::new(params, Vector2::new(1.0, 1.0), 0.4)
    }

    fn planner(v_max: Vector2<f64>) -> BasePlanner {
        BasePlanner::new(
            BasePlannerParams {
                max_acceleration_mps2: [1.0, 1.0],
                max_velocity_mps: v_max.into(),
                k_b: 0.0,
                velocity_band_mps: 100.0,
                max_yaw_acceleration_radps2: 1.0,
                max_yaw_rate_radps: 1.0,
            },
            Vector2::zeros(),
            0.0,
        )
    }

    /// Runs the planner with the admittance term for `seconds` under a constant force.
    fn settle(force: Vector2<f64>, normal: f64, v_max: Vector2<f64>, seconds: f64) -> Vector2<f64> {
        let law = law();
        let mut planner = planner(v_max);
        let dt = 0.002;
        let mut peak = Vector2::<f64>::zeros();
        for _ in 0..(seconds / dt) as usize {
            let acceleration =
                planner.tracking_acceleration(&Vector2::zeros()) + law.acceleration(&force, normal);
            let r = planner.step(
                &PlannerInput {
                    acceleration,
                    yaw_rate_command: 0.0,
                    estimated_velocity: planner.reference().velocity,
                },
                dt,
            );
            peak = peak.zip_map(&r.velocity, |p, v| p.max(v.abs()));
        }
        assert!(peak.x <= v_max.x + 1e-12 && peak.y <= v_max.y + 1e-12, "{peak}");
        planner.reference().velocity
    }

    #[test]
    fn the_steady_state_is_k_f_f_over_k_b() {
        let (normal, v_max) = (150.0, Vector2::new(1.0, 1.0));
        let force = Vector2::new(20.0, -12.0);
        let v = settle(force, normal, v_max, 20.0);
        let law = law();
        let expected = law.k_f(normal).component_mul(&law.dead_banded(&force)) / (1.0 / v_max.x);
        assert!((v - expected).norm() < 1e-6, "{v} vs {expected}");
    }

    #[test]
    fn the_largest_resistible_force_gives_a_max_and_v_max() {
        let law = law();
        let normal = 150.0;
        let f_max = law.max_force(normal);
        assert!((f_max - 60.0).abs() < 1e-12);
        let push = Vector2::new(f_max + law.params().dead_band_n, 0.0);
        assert!((law.acceleration(&push, normal).x - 1.0).abs() < 1e-12, "a_max at rest");
        let v = settle(push, normal, Vector2::new(1.0, 1.0), 30.0);
        assert!((v.x - 1.0).abs() < 1e-6, "v_max in steady state: {v}");
        // Per axis: with v_max,y = 0.6 (the default), K_b,y = a_max / 0.6 and the same push
        // sideways settles at exactly v_max,y, not at a_max / K_b,x = 1 m/s clamped.
        let sideways = Vector2::new(0.0, f_max + law.params().dead_band_n);
        let v = settle(sideways, normal, Vector2::new(1.0, 0.6), 30.0);
        assert!((v.y - 0.6).abs() < 1e-6 && v.x.abs() < 1e-12, "v_max,y in steady state: {v}");
    }

    #[test]
    fn a_force_inside_the_dead_band_does_not_move_the_robot() {
        let v = settle(Vector2::new(2.0, -2.0), 150.0, Vector2::new(1.0, 1.0), 5.0);
        assert_eq!(v, Vector2::zeros());
        // Continuity at the band's edge.
        let law = law();
        assert!(law.dead_banded(&Vector2::new(3.0 + 1e-9, 0.0)).norm() < 1e-8);
    }

    fn guard() -> OverloadGuard {
        let params = AdmittanceParams {
            overload_after_s: 0.3,
            overload_release_s: 2.0,
            ..Default::default()
        };
        OverloadGuard::new(&params)
    }

    /// Ticks until the guard's state flips, returning the time taken (None within 10 s).
    fn time_to_flip(guard: &mut OverloadGuard, force: f64, dt: f64) -> Option<f64> {
        let before = guard.stopped();
        (1..=(10.0 / dt) as usize)
            .find(|_| guard.update(force, 60.0, dt) != before)
            .map(|k| k as f64 * dt)
    }

    #[test]
    fn a_sustained_overload_stops_after_its_delay_and_releases_after_its_hold() {
        let dt = 0.002;
        let mut g = guard();
        let stop = time_to_flip(&mut g, 61.0, dt).unwrap();
        assert!((stop - 0.3).abs() <= dt + 1e-9, "{stop}");
        assert!(g.stopped());
        let release = time_to_flip(&mut g, 59.0, dt).unwrap();
        assert!((release - 2.0).abs() <= dt + 1e-9, "{release}");
    }

    #[test]
    fn a_short_overload_does_not_stop_and_a_short_lull_does_not_release() {
        let dt = 0.002;
        let mut g = guard();
        // 0.25 s over, a tick within, 0.25 s over: the count restarts, no stop.
        for _ in 0..125 {
            assert!(!g.update(500.0, 60.0, dt));
        }
        assert!(!g.update(10.0, 60.0, dt));
        for _ in 0..125 {
            assert!(!g.update(500.0, 60.0, dt));
        }
        // Stopped; 1.9 s within then over again keeps it stopped.
        time_to_flip(&mut g, 500.0, dt).unwrap();
        for _ in 0..950 {
            assert!(g.update(10.0, 60.0, dt));
        }
        assert!(g.update(500.0, 60.0, dt));
        assert!(g.update(f64::NAN, 60.0, dt), "a non-finite force counts as over");
    }

    proptest! {
        #[test]
        fn the_velocity_never_exceeds_v_max(fx in -500.0..500.0f64, fy in -500.0..500.0f64,
                                            normal in 0.0..400.0f64) {
            // `settle` asserts the bound at every tick.
            settle(Vector2::new(fx, fy), normal, Vector2::new(0.8, 0.5), 3.0);
        }
    }
}
