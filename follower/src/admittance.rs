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

use nalgebra::Vector2;

/// Parameters of the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmittanceParams {
    /// a_max along x, y of the base [m/s²].
    pub max_acceleration: Vector2<f64>,
    /// μ used for |F|max.
    pub friction: f64,
    /// Forces below this are ignored, and this much is taken off larger ones [N].
    pub dead_band_n: f64,
    /// |F|max never drops below this (a robot lifted off the ground) [N].
    pub min_max_force_n: f64,
}

/// The law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmittanceLaw {
    /// Its parameters.
    pub params: AdmittanceParams,
}

impl AdmittanceLaw {
    /// |F|max = μ N for a total normal force N [N].
    pub fn max_force(&self, total_normal_force_n: f64) -> f64 {
        (self.params.friction * total_normal_force_n.max(0.0)).max(self.params.min_max_force_n)
    }

    /// K_f = a_max / |F|max per axis [m/s² per N].
    pub fn k_f(&self, total_normal_force_n: f64) -> Vector2<f64> {
        self.params.max_acceleration / self.max_force(total_normal_force_n)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base_planner::{BasePlanner, BasePlannerParams, PlannerInput};
    use proptest::prelude::*;

    fn law() -> AdmittanceLaw {
        AdmittanceLaw {
            params: AdmittanceParams {
                max_acceleration: Vector2::new(1.0, 1.0),
                friction: 0.4,
                dead_band_n: 3.0,
                min_max_force_n: 10.0,
            },
        }
    }

    fn planner(v_max: Vector2<f64>) -> BasePlanner {
        BasePlanner::new(
            BasePlannerParams {
                max_acceleration: Vector2::new(1.0, 1.0),
                max_velocity: v_max,
                k_b: BasePlannerParams::paper_k_b(1.0, v_max.x),
                velocity_band: 100.0,
                max_yaw_acceleration: 1.0,
                max_yaw_rate: 1.0,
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
            let extra = law.acceleration(&force, normal);
            let r = planner.step(
                &PlannerInput {
                    velocity_command: Vector2::zeros(),
                    yaw_rate_command: 0.0,
                    extra_acceleration: extra,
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
        let push = Vector2::new(f_max + law.params.dead_band_n, 0.0);
        assert!((law.acceleration(&push, normal).x - 1.0).abs() < 1e-12, "a_max at rest");
        let v = settle(push, normal, Vector2::new(1.0, 1.0), 30.0);
        assert!((v.x - 1.0).abs() < 1e-6, "v_max in steady state: {v}");
    }

    #[test]
    fn a_force_inside_the_dead_band_does_not_move_the_robot() {
        let v = settle(Vector2::new(2.0, -2.0), 150.0, Vector2::new(1.0, 1.0), 5.0);
        assert_eq!(v, Vector2::zeros());
        // Continuity at the band's edge.
        let law = law();
        assert!(law.dead_banded(&Vector2::new(3.0 + 1e-9, 0.0)).norm() < 1e-8);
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
