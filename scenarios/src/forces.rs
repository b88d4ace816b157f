//! Scripted external forces, evaluated at simulated time t (world frame).

use crate::scenario::ForceProfile;
use nalgebra::Vector3;

impl ForceProfile {
    /// The force at time `t` [s].
    pub fn force_at(&self, t: f64) -> Vector3<f64> {
        match self {
            ForceProfile::Constant { force_n, start_s, end_s } => {
                if t >= *start_s && end_s.is_none_or(|e| t < e) {
                    Vector3::from(*force_n)
                } else {
                    Vector3::zeros()
                }
            }
            ForceProfile::Impulse { impulse_ns, at_s, duration_s, every_s } => {
                let since = t - at_s;
                let phase = match every_s {
                    Some(period) if since >= 0.0 => since % period,
                    _ => since,
                };
                if (0.0..*duration_s).contains(&phase) {
                    Vector3::from(*impulse_ns) / *duration_s
                } else {
                    Vector3::zeros()
                }
            }
            ForceProfile::Push { .. } => {
                unreachable!("Scenario::validate turns every push into an impulse")
            }
            ForceProfile::Sine { amplitude_n, frequency_hz, phase_rad, start_s } => {
                if t < *start_s {
                    return Vector3::zeros();
                }
                let s =
                    (2.0 * std::f64::consts::PI * frequency_hz * (t - start_s) + phase_rad).sin();
                Vector3::from(*amplitude_n) * s
            }
            ForceProfile::Circular { magnitude_n, omega_radps, vertical_n, start_s } => {
                if t < *start_s {
                    return Vector3::zeros();
                }
                // Paper Eq. (F_ref): |F| (−sin ωt x̂ + cos ωt ŷ), time counted from the start.
                let (s, c) = (omega_radps * (t - start_s)).sin_cos();
                Vector3::new(-magnitude_n * s, magnitude_n * c, *vertical_n)
            }
            ForceProfile::Piecewise { times_s, forces_n } => {
                let after = times_s.partition_point(|s| *s <= t);
                if after == 0 { Vector3::zeros() } else { Vector3::from(forces_n[after - 1]) }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_impulse_integrates_to_its_newton_seconds() {
        let profile = ForceProfile::Impulse {
            impulse_ns: [0.0, 23.0, 0.0],
            at_s: 1.0,
            duration_s: 0.05,
            every_s: Some(1.0 / 0.3),
        };
        let dt = 0.001;
        let total: Vector3<f64> = (0..5000).map(|k| profile.force_at(k as f64 * dt) * dt).sum();
        // Pushes at 1.0, 4.33 s: two in the first 5 s.
        assert!((total.y - 46.0).abs() < 1e-9 * 46.0 + 0.5, "{total}");
        assert_eq!(profile.force_at(0.99), Vector3::zeros());
        assert_eq!(profile.force_at(1.01).y, 460.0);
    }

    #[test]
    fn circular_force_has_constant_magnitude_and_turns_at_omega() {
        let profile = ForceProfile::Circular {
            magnitude_n: 20.0,
            omega_radps: 1.0,
            vertical_n: -50.0,
            start_s: 4.0,
        };
        assert_eq!(profile.force_at(3.0), Vector3::zeros());
        for k in 0..100 {
            let t = 4.0 + 0.1 * k as f64;
            let f = profile.force_at(t);
            assert!((f.xy().norm() - 20.0).abs() < 1e-12);
            assert_eq!(f.z, -50.0);
            // The force turns at ω, starting along +y (angle π/2 at the start).
            let expected = (t - 4.0) + std::f64::consts::FRAC_PI_2;
            let along = Vector3::new(expected.cos(), expected.sin(), 0.0) * 20.0;
            assert!((f.xy() - along.xy()).norm() < 1e-9, "{f} vs {along}");
        }
    }

    #[test]
    fn piecewise_and_constant_hold_between_times() {
        let p = ForceProfile::Piecewise {
            times_s: vec![1.0, 2.0],
            forces_n: vec![[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]],
        };
        assert_eq!(p.force_at(0.5), Vector3::zeros());
        assert_eq!(p.force_at(1.5).x, 1.0);
        assert_eq!(p.force_at(9.0).y, 2.0);
        let c =
            ForceProfile::Constant { force_n: [0.0, 0.0, -50.0], start_s: 1.0, end_s: Some(2.0) };
        assert_eq!(c.force_at(1.5).z, -50.0);
        assert_eq!(c.force_at(2.0).z, 0.0);
        let s = ForceProfile::Sine {
            amplitude_n: [10.0, 0.0, 0.0],
            frequency_hz: 0.5,
            phase_rad: 0.0,
            start_s: 0.0,
        };
        assert!((s.force_at(0.5).x - 10.0).abs() < 1e-12);
    }
}
