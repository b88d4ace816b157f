//! Probabilistic contact detection: Bledt, Wensing, Ingersoll, Kim, "Contact Model Fusion for
//! Event-Based Locomotion in Unstructured Terrains", ICRA 2018 (Section III).
//!
//! Per leg, three models each give a probability that the foot is on the ground, written with
//! the Gaussian cumulative Φ(t) = ½[1 + erf(t / √2)]:
//!
//! - **gait phase**, from the schedule and the progress c through the current stance or swing
//!   (μ₀ = 0, μ₁ = 1, σ₀ = σ₁ = σ_φ):
//!   stance: P_φ = ½[erf((c − μ₀)/(σ₀√2)) + erf((μ₁ − c)/(σ₁√2))],
//!   swing:  P_φ = ½[2 + erf((μ₀ − c)/(σ₀√2)) + erf((c − μ₁)/(σ₁√2))].
//!   In stance the foot is surely down mid-phase and 50/50 at touchdown (c = 0) and lift-off
//!   (c = 1); in swing, by oddness of erf, P_φ is exactly 1 − (the stance formula), so surely up
//!   mid-swing and 50/50 near its ends, where an early or late contact is likely. Both are in
//!   (0, 1) for every c: with a = (c − μ₀)/(σ√2), b = (μ₁ − c)/(σ√2), a + b > 0, so
//!   erf(b) > erf(−a) = −erf(a) and the stance sum erf(a) + erf(b) lies in (0, 2).
//! - **foot height** z above the ground: P_z = Φ((μ_z − z)/σ_z), a low foot is likely down;
//! - **normal force** f_n (positive when the ground pushes up): P_f = Φ((f_n − μ_f)/σ_f).
//!
//! **Fusion** is Bledt's Kalman filter on the scalar contact state: prediction x⁻ = P_φ with
//! variance σ²_φ, measurements [P_z, P_f] = H x + noise, H = [1, 1]ᵀ, R = diag(σ²_zm, σ²_fm).
//! The posterior mean x = x⁻ + K(z − H x⁻), K = σ²_φ Hᵀ(H σ²_φ Hᵀ + R)⁻¹, equals (information
//! form) the inverse-variance weighted mean
//! x = (x⁻/σ²_φ + P_z/σ²_zm + P_f/σ²_fm) / (1/σ²_φ + 1/σ²_zm + 1/σ²_fm),
//! which is how it is computed: a convex combination of numbers in [0, 1], hence in [0, 1] (it
//! is clamped too, against rounding). Contact is x ≥ the threshold. A measurement that is not
//! finite (or a model that evaluates to a non-finite number) is absent and drops out of the
//! weighted mean, leaving the phase prediction alone when both are; a non-finite progress is
//! taken as mid-phase (c = ½), so the prediction is the bare schedule.

use crate::config::{ConfigError, check, positive};
use serde::{Deserialize, Serialize};
use tandem_shared::robot::LEG_COUNT;

/// Model and fusion parameters; the follower's `[contact]` configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactParams {
    /// σ_φ: spread of the touchdown and lift-off times, as a fraction of the phase [-].
    pub phase_std: f64,
    /// μ_z: foot height at which contact is 50/50 [m].
    pub height_mean_m: f64,
    /// σ_z: spread of the foot-height model [m].
    pub height_std_m: f64,
    /// μ_f: normal force at which contact is 50/50 [N].
    pub force_mean_n: f64,
    /// σ_f: spread of the force model [N].
    pub force_std_n: f64,
    /// σ²_φ: variance of the phase prediction [-].
    pub phase_model_variance: f64,
    /// σ²_zm: variance of the height model as a measurement [-].
    pub height_measurement_variance: f64,
    /// σ²_fm: variance of the force model as a measurement [-].
    pub force_measurement_variance: f64,
    /// Probability at and above which the foot is in contact [-].
    pub threshold: f64,
    /// Swing progress from which a detected contact is an early touchdown that ends the swing
    /// (earlier, a foot brushing the ground on lift-off would end it) [-].
    pub early_touchdown_after: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            phase_std: 0.05,
            // A foot within 2 cm of the ground is likely down.
            height_mean_m: 0.02,
            height_std_m: 0.025,
            force_mean_n: 20.0,
            force_std_n: 10.0,
            // Weights 1 : 1 : 2 (inverse variances). On the ground P_z is Φ(0.8) ≈ 0.79 and
            // never below ½ there, so: a loaded low foot in mid-swing fuses to at least
            // (½·1 + 2)/4 ≥ ½, a contact (an early touchdown from
            // `early_touchdown_after` on), because the force weighs at least as much as the
            // phase; an unloaded high foot in mid-stance fuses to 1/4 < ½, a
            // lost contact, because the phase weighs less than height and force together.
            phase_model_variance: 0.1,
            height_measurement_variance: 0.1,
            force_measurement_variance: 0.05,
            threshold: 0.5,
            early_touchdown_after: 0.6,
        }
    }
}

impl ContactParams {
    /// Checks each spread, variance and threshold, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (x, key) in [
            (self.phase_std, "contact.phase_std"),
            (self.height_std_m, "contact.height_std_m"),
            (self.force_std_n, "contact.force_std_n"),
            (self.phase_model_variance, "contact.phase_model_variance"),
            (self.height_measurement_variance, "contact.height_measurement_variance"),
            (self.force_measurement_variance, "contact.force_measurement_variance"),
        ] {
            check(positive(x), key, "expected > 0")?;
        }
        check(
            self.threshold > 0.0 && self.threshold < 1.0,
            "contact.threshold",
            "expected in (0, 1)",
        )?;
        check(
            (0.0..=1.0).contains(&self.early_touchdown_after),
            "contact.early_touchdown_after",
            "expected in [0, 1]",
        )
    }
}

/// What is known about one leg this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegContactInput {
    /// Whether the gait schedules the foot on the ground.
    pub scheduled_stance: bool,
    /// Progress c through the scheduled stance or swing, in [0, 1).
    pub progress: f64,
    /// Estimated foot height above the ground [m].
    pub foot_height_m: f64,
    /// Estimated normal force on the foot, positive when the ground pushes up [N].
    pub normal_force_n: f64,
}

/// The fused estimate for the four legs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactEstimate {
    /// Contact probability in [0, 1].
    pub probability: [f64; LEG_COUNT],
    /// probability ≥ threshold.
    pub contact: [bool; LEG_COUNT],
    /// In contact while scheduled to swing, from `early_touchdown_after` through the swing.
    pub early_touchdown: [bool; LEG_COUNT],
    /// Not in contact while scheduled in stance (a late touchdown or a slip off the ground).
    pub lost_contact: [bool; LEG_COUNT],
}

/// The contact detector: the three models fused per leg, every tick afresh.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactDetector {
    params: ContactParams,
    estimate: ContactEstimate,
}

impl ContactDetector {
    /// A detector; the estimate starts as all feet down. Spreads and variances must be positive.
    pub fn new(params: ContactParams) -> Self {
        Self {
            params,
            estimate: ContactEstimate {
                probability: [1.0; LEG_COUNT],
                contact: [true; LEG_COUNT],
                ..ContactEstimate::default()
            },
        }
    }

    /// Fuses this tick's models for the four legs.
    pub fn update(&mut self, legs: &[LegContactInput; LEG_COUNT]) -> &ContactEstimate {
        for (i, leg) in legs.iter().enumerate() {
            let probability = self.fuse(leg);
            let contact = probability >= self.params.threshold;
            self.estimate.probability[i] = probability;
            self.estimate.contact[i] = contact;
            self.estimate.early_touchdown[i] = contact
                && !leg.scheduled_stance
                && leg.progress >= self.params.early_touchdown_after;
            self.estimate.lost_contact[i] = !contact && leg.scheduled_stance;
        }
        &self.estimate
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &ContactEstimate {
        &self.estimate
    }

    fn fuse(&self, leg: &LegContactInput) -> f64 {
        let p = &self.params;
        let progress = if leg.progress.is_finite() { leg.progress } else { 0.5 };
        let prior = phase_probability(leg.scheduled_stance, progress, p.phase_std);
        let prior = if prior.is_finite() {
            prior
        } else {
            // Only with a zero σ_φ exactly at a boundary: fall back to the schedule.
            if leg.scheduled_stance { 1.0 } else { 0.0 }
        };
        // A non-finite input is an absent measurement (NaN marks it, and drops out below).
        let height = if leg.foot_height_m.is_finite() {
            gaussian_cdf((p.height_mean_m - leg.foot_height_m) / p.height_std_m)
        } else {
            f64::NAN
        };
        let force = if leg.normal_force_n.is_finite() {
            gaussian_cdf((leg.normal_force_n - p.force_mean_n) / p.force_std_n)
        } else {
            f64::NAN
        };
        // Inverse-variance weighted mean: the KF posterior with H = [1, 1]ᵀ (module doc).
        let mut weight = 1.0 / p.phase_model_variance;
        let mut sum = prior * weight;
        for (value, variance) in
            [(height, p.height_measurement_variance), (force, p.force_measurement_variance)]
        {
            if value.is_finite() {
                sum += value / variance;
                weight += 1.0 / variance;
            }
        }
        (sum / weight).clamp(0.0, 1.0)
    }
}

/// The gait-phase model P_φ of the module doc, μ₀ = 0, μ₁ = 1, σ₀ = σ₁ = `std`.
fn phase_probability(scheduled_stance: bool, progress: f64, std: f64) -> f64 {
    let scale = 1.0 / (std * std::f64::consts::SQRT_2);
    let stance = 0.5 * (erf(progress * scale) + erf((1.0 - progress) * scale));
    // The swing formula ½[2 + erf(−a) + erf(−b)] is 1 − the stance one, erf being odd.
    if scheduled_stance { stance } else { 1.0 - stance }
}

/// Φ(t), the standard normal cumulative distribution.
fn gaussian_cdf(t: f64) -> f64 {
    0.5 * (1.0 + erf(t * std::f64::consts::FRAC_1_SQRT_2))
}

/// The error function erf(x) = 2/√π ∫₀ˣ e^(−t²) dt, to about 1e-15 absolute.
///
/// For |x| < 2 by the everywhere-convergent series of positive terms (Abramowitz & Stegun 7.1.6)
/// erf(x) = 2/√π e^(−x²) Σₙ 2ⁿ x^(2n+1) / (1·3·…·(2n+1)),
/// which, unlike the alternating Maclaurin series, has no cancellation. For 2 ≤ |x| < 6 as
/// 1 − erfc(x) with Laplace's continued fraction (A&S 7.1.14)
/// erfc(x) = e^(−x²)/√π · 1/(x + ½/(x + 1/(x + (3/2)/(x + 2/(x + …))))),
/// evaluated bottom-up: there erfc ≤ 0.005, so its relative rounding (dominated by that of
/// e^(−x²), which the series would suffer undamped) costs almost nothing in erf. From 6 on,
/// |erf(x)| = 1 in f64: erfc(6) ≈ 2e-17 is below half an ulp of 1. NaN stays NaN.
pub fn erf(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    let a = x.abs();
    let value = if a >= 6.0 {
        1.0
    } else if a >= 2.0 {
        // 60 levels: the fraction has converged to rounding from x = 2 on.
        let mut fraction = a;
        for n in (1..=60).rev() {
            fraction = a + 0.5 * n as f64 / fraction;
        }
        1.0 - (-a * a).exp() / (std::f64::consts::PI.sqrt() * fraction)
    } else {
        let two_a2 = 2.0 * a * a;
        let mut term = a;
        let mut sum = a;
        // Term ratio 2x²/(2n + 3) ≤ 8/(2n + 3): past its peak at n ≈ x² ≤ 4 the series falls
        // geometrically; 60 terms is far past convergence for |x| < 2.
        for n in 0..60 {
            term *= two_a2 / (2 * n + 3) as f64;
            sum += term;
            if term <= sum * 1e-17 {
                break;
            }
        }
        (std::f64::consts::FRAC_2_SQRT_PI * (-a * a).exp() * sum).min(1.0)
    };
    value.copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn leg(scheduled_stance: bool, progress: f64, z: f64, force: f64) -> LegContactInput {
        LegContactInput { scheduled_stance, progress, foot_height_m: z, normal_force_n: force }
    }

    fn probability(params: ContactParams, input: LegContactInput) -> f64 {
        ContactDetector::new(params).update(&[input; 4]).probability[0]
    }

    /// The fused mean for model values `prior`, `height` and `force` (the module doc's closed
    /// form).
    fn fused(p: &ContactParams, prior: f64, height: f64, force: f64) -> f64 {
        let (wp, wz, wf) = (
            1.0 / p.phase_model_variance,
            1.0 / p.height_measurement_variance,
            1.0 / p.force_measurement_variance,
        );
        (wp * prior + wz * height + wf * force) / (wp + wz + wf)
    }

    #[test]
    fn erf_is_odd_zero_at_zero_and_tends_to_one() {
        assert_eq!(erf(0.0), 0.0);
        for k in 0..=800 {
            let x = k as f64 * 0.01;
            assert_eq!(erf(-x), -erf(x), "odd at {x}");
        }
        assert_eq!(erf(f64::INFINITY), 1.0);
        assert_eq!(erf(f64::NEG_INFINITY), -1.0);
        assert_eq!(erf(40.0), 1.0);
        assert!(erf(f64::NAN).is_nan());
        // Continuous where the series hands over to the continued fraction and that to ±1
        // (erfc(6) ≈ 2e-17).
        // Across 2 ± h the jump is the slope times 2h, up to rounding.
        let h = 1e-12;
        let slope = std::f64::consts::FRAC_2_SQRT_PI * (-4.0f64).exp();
        assert!((erf(2.0 + h) - erf(2.0 - h) - 2.0 * h * slope).abs() < 3e-15);
        assert!((erf(6.0 - 1e-9) - 1.0).abs() <= f64::EPSILON);
    }

    #[test]
    fn erf_matches_tabulated_values() {
        // Abramowitz & Stegun Table 7.1 (to 15 digits).
        for (x, value) in [
            (0.5, 0.520_499_877_813_047),
            (1.0, 0.842_700_792_949_715),
            (2.0, 0.995_322_265_018_953),
        ] {
            assert!((erf(x) - value).abs() < 1e-14, "erf({x}) = {}", erf(x));
        }
    }

    #[test]
    fn erf_agrees_with_independent_expansions() {
        let frac = std::f64::consts::FRAC_2_SQRT_PI;
        // The alternating Maclaurin series, exact to rounding at small x:
        // erf x = 2/√π (x − x³/3 + x⁵/10 − x⁷/42 + x⁹/216 − …).
        for x in [1e-3, 1e-2, 0.05f64] {
            let series = frac
                * (x - x.powi(3) / 3.0 + x.powi(5) / 10.0 - x.powi(7) / 42.0 + x.powi(9) / 216.0);
            assert!((erf(x) - series).abs() < 1e-16, "{x}");
        }
        // A&S 7.1.26, a rational approximation with |error| ≤ 1.5e-7.
        let (p, a) = (
            0.327_591_1,
            [0.254_829_592, -0.284_496_736, 1.421_413_741, -1.453_152_027, 1.061_405_429],
        );
        for k in 0..=600 {
            let x = k as f64 * 0.01;
            let t = 1.0 / (1.0 + p * x);
            let poly = a.iter().rev().fold(0.0, |acc, c| (acc + c) * t);
            let approx = 1.0 - poly * (-x * x).exp();
            assert!((erf(x) - approx).abs() < 1.5e-7, "{x}");
        }
    }

    #[test]
    fn erf_has_the_gaussian_derivative_and_increases() {
        let h = 1e-5;
        let mut previous = -1.0;
        for k in -500..=500 {
            let x = k as f64 * 0.01;
            let slope = (erf(x + h) - erf(x - h)) / (2.0 * h);
            let exact = std::f64::consts::FRAC_2_SQRT_PI * (-x * x).exp();
            assert!((slope - exact).abs() < 1e-9, "slope at {x}: {slope} vs {exact}");
            assert!(erf(x) >= previous, "increasing at {x}");
            previous = erf(x);
        }
    }

    #[test]
    fn the_phase_model_is_even_odds_at_the_transitions_and_certain_mid_phase() {
        let std = ContactParams::default().phase_std;
        for c in [0.0, 1.0] {
            assert!((phase_probability(true, c, std) - 0.5).abs() < 1e-15);
            assert!((phase_probability(false, c, std) - 0.5).abs() < 1e-15);
        }
        assert_eq!(phase_probability(true, 0.5, std), 1.0);
        assert_eq!(phase_probability(false, 0.5, std), 0.0);
        // Swing is the complement of stance (the swing formula with erf odd).
        for k in 0..=100 {
            let c = k as f64 * 0.01;
            let swing = 0.5
                * (2.0
                    + erf((0.0 - c) / (std * std::f64::consts::SQRT_2))
                    + erf((c - 1.0) / (std * std::f64::consts::SQRT_2)));
            assert!((phase_probability(false, c, std) - swing).abs() < 1e-15);
            assert!(
                (phase_probability(false, c, std) + phase_probability(true, c, std) - 1.0).abs()
                    < 1e-15
            );
        }
    }

    #[test]
    fn mid_stance_on_the_ground_and_loaded_is_contact() {
        let params = ContactParams::default();
        // P_φ = 1, P_f = 1 to rounding, P_z = Φ(μ_z / σ_z) at the ground.
        let p = probability(params, leg(true, 0.5, 0.0, 1e4));
        let on_ground = gaussian_cdf(params.height_mean_m / params.height_std_m);
        assert!((p - fused(&params, 1.0, on_ground, 1.0)).abs() < 1e-15, "{p}");
        assert!(p > 0.85);
        // A foot the estimate puts slightly into the ground is certain.
        assert!((probability(params, leg(true, 0.5, -0.2, 1e4)) - 1.0).abs() < 1e-15);
        let mut detector = ContactDetector::new(params);
        let est = *detector.update(&[leg(true, 0.5, 0.0, 150.0); 4]);
        assert_eq!(est.contact, [true; 4]);
        assert_eq!(est.early_touchdown, [false; 4]);
        assert_eq!(est.lost_contact, [false; 4]);
        assert_eq!(detector.estimate(), &est);
    }

    #[test]
    fn mid_swing_high_and_unloaded_is_no_contact() {
        let params = ContactParams::default();
        let p = probability(params, leg(false, 0.5, 0.1, 0.0));
        let height = gaussian_cdf((params.height_mean_m - 0.1) / params.height_std_m);
        let expected = fused(&params, 0.0, height, gaussian_cdf(-2.0));
        assert!((p - expected).abs() < 1e-15 && p < 0.02, "{p}");
        let est = *ContactDetector::new(params).update(&[leg(false, 0.5, 0.1, 0.0); 4]);
        assert_eq!(est.contact, [false; 4]);
        assert_eq!(est.early_touchdown, [false; 4]);
        assert_eq!(est.lost_contact, [false; 4]);
    }

    #[test]
    fn a_low_loaded_foot_in_swing_is_an_early_touchdown() {
        let mut detector = ContactDetector::new(ContactParams::default());
        let legs = [
            leg(false, 0.7, 0.0, 120.0),
            leg(false, 0.7, 0.12, 0.0),
            leg(true, 0.5, 0.0, 120.0),
            leg(false, 0.9, 0.005, 60.0),
        ];
        let est = *detector.update(&legs);
        assert_eq!(est.contact, [true, false, true, true]);
        assert_eq!(est.early_touchdown, [true, false, false, true]);
        assert_eq!(est.lost_contact, [false; 4]);
        // The same loaded low foot early in its swing is in contact, yet no early touchdown.
        let early = detector.update(&[leg(false, 0.3, 0.0, 120.0); 4]);
        assert_eq!(early.contact, [true; 4]);
        assert_eq!(early.early_touchdown, [false; 4]);
    }

    #[test]
    fn a_stance_foot_in_the_air_is_lost_contact() {
        let params = ContactParams::default();
        let p = probability(params, leg(true, 0.5, 0.15, 0.0));
        assert!(p < params.threshold, "{p}");
        let est = *ContactDetector::new(params).update(&[leg(true, 0.5, 0.15, 0.0); 4]);
        assert_eq!(est.lost_contact, [true; 4]);
        assert_eq!(est.early_touchdown, [false; 4]);
    }

    #[test]
    fn non_finite_measurements_drop_out_of_the_fusion() {
        let params = ContactParams::default();
        let std = params.phase_std;
        // Both measurements absent: the phase prediction alone.
        for (stance, c) in [(true, 0.05), (false, 0.97), (true, 0.5)] {
            let p = probability(params, leg(stance, c, f64::NAN, f64::INFINITY));
            assert_eq!(p, phase_probability(stance, c, std));
        }
        // One absent: the other two fused with their weights.
        let p = probability(params, leg(true, 0.3, 0.01, f64::NAN));
        let (wp, wz) =
            (1.0 / params.phase_model_variance, 1.0 / params.height_measurement_variance);
        let z = gaussian_cdf((params.height_mean_m - 0.01) / params.height_std_m);
        let expected = (wp * phase_probability(true, 0.3, std) + wz * z) / (wp + wz);
        assert!((p - expected).abs() < 1e-15);
        // No usable progress and no measurements: the bare schedule.
        assert_eq!(probability(params, leg(true, f64::NAN, f64::NAN, f64::NAN)), 1.0);
        assert_eq!(probability(params, leg(false, f64::NAN, f64::NAN, f64::NAN)), 0.0);
    }

    fn any_value(range: std::ops::Range<f64>) -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => range,
            1 => Just(f64::NAN),
            1 => prop_oneof![Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(0.0)],
        ]
    }

    fn any_leg() -> impl Strategy<Value = LegContactInput> {
        (any::<bool>(), any_value(-0.5..1.5), any_value(-0.5..0.5), any_value(-200.0..400.0))
            .prop_map(|(s, c, z, f)| leg(s, c, z, f))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn probabilities_stay_in_the_unit_interval(legs in prop::array::uniform4(any_leg())) {
            let mut detector = ContactDetector::new(ContactParams::default());
            let est = *detector.update(&legs);
            for i in 0..4 {
                let p = est.probability[i];
                prop_assert!((0.0..=1.0).contains(&p), "{p}");
                prop_assert_eq!(est.contact[i], p >= 0.5);
                let late_in_swing = !legs[i].scheduled_stance
                    && legs[i].progress >= ContactParams::default().early_touchdown_after;
                prop_assert_eq!(est.early_touchdown[i], est.contact[i] && late_in_swing);
                prop_assert_eq!(est.lost_contact[i], !est.contact[i] && legs[i].scheduled_stance);
            }
        }

        #[test]
        fn the_phase_model_stays_in_the_unit_interval(stance: bool, c in -1.0..2.0f64) {
            let p = phase_probability(stance, c, 0.05);
            prop_assert!((0.0..=1.0).contains(&p), "{p}");
        }

        #[test]
        fn probability_rises_with_force(
            base in any_leg(), f1 in -200.0..400.0f64, f2 in -200.0..400.0f64,
        ) {
            let (lo, hi) = (f1.min(f2), f1.max(f2));
            let params = ContactParams::default();
            let p_lo = probability(params, LegContactInput { normal_force_n: lo, ..base });
            let p_hi = probability(params, LegContactInput { normal_force_n: hi, ..base });
            prop_assert!(p_hi >= p_lo - 1e-12, "{p_lo} at {lo} N, {p_hi} at {hi} N");
        }

        #[test]
        fn probability_falls_with_height(
            base in any_leg(), z1 in -0.5..0.5f64, z2 in -0.5..0.5f64,
        ) {
            let (lo, hi) = (z1.min(z2), z1.max(z2));
            let params = ContactParams::default();
            let p_lo = probability(params, LegContactInput { foot_height_m: lo, ..base });
            let p_hi = probability(params, LegContactInput { foot_height_m: hi, ..base });
            prop_assert!(p_lo >= p_hi - 1e-12, "{p_lo} at {lo} m, {p_hi} at {hi} m");
        }
    }
}
