//! The Time-Averaged Polygon for Stability and the paper's Algorithm 1 (Section IV): a stability
//! margin h from the feet, and the gait period and base height adapted from it.
//!
//! The paper's vertices ξ_i = φ_st r̂_pi scale the feet about the world origin, which makes the
//! polygon depend on where the robot stands in the world (two metres from the origin it no longer
//! contains the robot); it cannot be meant. tandem scales about the feet's centroid c:
//! ξ_i = c + φ_st (r̂_pi − c), which keeps the paper's properties (the polygon shrinks with the
//! stance fraction and changes only with the feet) and is invariant to where the robot is.
//!
//! Algorithm 1, each tick, with h the signed distance of the base from the polygon's boundary
//! (positive inside):
//! - h < h_min: t_g = t_g,max and the base goes to its lowest height;
//! - h < h_nom or a footstep is reach-limited: t_g grows at η⁺, the height falls at γ⁻;
//! - otherwise: t_g falls at η⁻, the height rises at γ⁺;
//!
//! with t_g kept within [t_g,nominal, t_g,max] and the height within [z_min, z_nominal] (the
//! paper leaves the bounds implicit; without them the recovery branch would run both off).

use crate::config::{ConfigError, check, non_negative};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use tandem_shared::robot::LEG_COUNT;

/// Legs in the order that walks the stance polygon counter-clockwise seen from above: FL, RL, RR,
/// FR (indices into the FL, FR, RL, RR order).
const RING: [usize; LEG_COUNT] = [0, 2, 3, 1];

/// The TAPS vertices ξ_i (module doc), in the FL, FR, RL, RR order, from the feet (x, y).
pub fn polygon(
    feet: &[Vector2<f64>; LEG_COUNT],
    stance_fraction: f64,
) -> [Vector2<f64>; LEG_COUNT] {
    let centroid = feet.iter().sum::<Vector2<f64>>() / LEG_COUNT as f64;
    feet.map(|f| centroid + (f - centroid) * stance_fraction)
}

/// The signed distance of `point` from the boundary of the polygon (vertices in the FL, FR, RL,
/// RR order, walked FL → RL → RR → FR): positive inside, negative outside.
pub fn margin(vertices: &[Vector2<f64>; LEG_COUNT], point: &Vector2<f64>) -> f64 {
    let mut distance = f64::INFINITY;
    let mut inside = false;
    for k in 0..LEG_COUNT {
        let a = vertices[RING[k]];
        let b = vertices[RING[(k + 1) % LEG_COUNT]];
        let edge = b - a;
        let length_squared = edge.norm_squared();
        let t = if length_squared > 0.0 {
            ((point - a).dot(&edge) / length_squared).clamp(0.0, 1.0)
        } else {
            0.0
        };
        distance = distance.min((a + edge * t - point).norm());
        // Even-odd rule: count the edges a ray towards +x crosses.
        if (a.y > point.y) != (b.y > point.y) {
            let x = a.x + (point.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if x > point.x {
                inside = !inside;
            }
        }
    }
    if inside { distance } else { -distance }
}

/// Parameters of Algorithm 1; the follower's `[taps]` configuration. The nominal period and
/// height, where the algorithm starts and returns to, are the gait's and the control's
/// ([`Nominal`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TapsParams {
    /// Adapt the period and height; off, they stay nominal and only the margin is measured.
    pub enabled: bool,
    /// h_min [m]: below it the gait slows at once and the base drops to its lowest.
    pub margin_min_m: f64,
    /// h_nom [m]: below it the gait slows and the base lowers gradually.
    pub margin_nominal_m: f64,
    /// η⁺: rate at which the gait period grows [s/s].
    pub period_rise: f64,
    /// η⁻: rate at which it returns [s/s].
    pub period_fall: f64,
    /// γ⁻: rate at which the base lowers [m/s].
    pub height_fall_mps: f64,
    /// γ⁺: rate at which it rises back [m/s].
    pub height_rise_mps: f64,
    /// t_g,max [s].
    pub period_max_s: f64,
    /// (r_b,d^z)_min [m].
    pub height_min_m: f64,
}

impl Default for TapsParams {
    fn default() -> Self {
        Self {
            enabled: true,
            margin_min_m: 0.0,
            margin_nominal_m: 0.02,
            period_rise: 0.5,
            period_fall: 0.25,
            height_fall_mps: 0.2,
            height_rise_mps: 0.05,
            period_max_s: 0.4,
            height_min_m: 0.24,
        }
    }
}

impl TapsParams {
    /// Checks each rate and bound against the nominal gait period and base height, naming the
    /// key.
    pub fn validate(
        &self,
        nominal_period_s: f64,
        nominal_height_m: f64,
    ) -> Result<(), ConfigError> {
        check(
            self.margin_min_m.is_finite() && self.margin_nominal_m >= self.margin_min_m,
            "taps.margin_nominal_m",
            "expected margin_nominal_m ≥ margin_min_m",
        )?;
        for (x, key) in [
            (self.period_rise, "taps.period_rise"),
            (self.period_fall, "taps.period_fall"),
            (self.height_fall_mps, "taps.height_fall_mps"),
            (self.height_rise_mps, "taps.height_rise_mps"),
        ] {
            check(non_negative(x), key, "expected ≥ 0")?;
        }
        check(
            self.period_max_s >= nominal_period_s && self.period_max_s <= 2.0,
            "taps.period_max_s",
            "expected gait.period_s ≤ period_max_s ≤ 2 s",
        )?;
        check(
            self.height_min_m > 0.1 && self.height_min_m <= nominal_height_m,
            "taps.height_min_m",
            "expected 0.1 m < height_min_m ≤ control.body_height_m",
        )
    }
}

/// The gait period and base height of a stable robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// t_g,nominal [s].
    pub period_s: f64,
    /// (r_b,d^z)_nominal [m].
    pub height_m: f64,
}

/// Which branch of Algorithm 1 ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TapsBranch {
    /// h < h_min.
    Unstable,
    /// h < h_nom or reach-limited.
    Marginal,
    /// Otherwise.
    Stable,
}

/// The adapted gait period and base height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TapsState {
    /// Gait period t_g [s].
    pub period_s: f64,
    /// Desired base height [m].
    pub height_m: f64,
    /// The last margin h [m].
    pub margin_m: f64,
    /// The branch taken.
    pub branch: TapsBranch,
}

/// Algorithm 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Taps {
    params: TapsParams,
    nominal: Nominal,
    state: TapsState,
}

impl Taps {
    /// Starts stable: nominal period and height.
    pub fn new(params: TapsParams, nominal: Nominal) -> Self {
        Self {
            params,
            nominal,
            state: TapsState {
                period_s: nominal.period_s,
                height_m: nominal.height_m,
                margin_m: 0.0,
                branch: TapsBranch::Stable,
            },
        }
    }

    /// The current period and height.
    pub fn state(&self) -> &TapsState {
        &self.state
    }

    /// One tick of `dt` with margin `margin_m` and whether a footstep hit the reach limit.
    pub fn update(&mut self, margin_m: f64, reach_limited: bool, dt: f64) -> &TapsState {
        let p = &self.params;
        let s = &mut self.state;
        let margin = if margin_m.is_finite() { margin_m } else { f64::NEG_INFINITY };
        s.margin_m = margin_m;
        if !p.enabled {
            return &self.state;
        }
        if margin < p.margin_min_m {
            s.branch = TapsBranch::Unstable;
            s.period_s = p.period_max_s;
            s.height_m = p.height_min_m;
        } else if margin < p.margin_nominal_m || reach_limited {
            s.branch = TapsBranch::Marginal;
            s.period_s += p.period_rise * dt;
            s.height_m -= p.height_fall_mps * dt;
        } else {
            s.branch = TapsBranch::Stable;
            s.period_s -= p.period_fall * dt;
            s.height_m += p.height_rise_mps * dt;
        }
        s.period_s = s.period_s.clamp(self.nominal.period_s, p.period_max_s);
        s.height_m = s.height_m.clamp(p.height_min_m, self.nominal.height_m);
        &self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(a: f64, b: f64, offset: Vector2<f64>) -> [Vector2<f64>; 4] {
        // FL, FR, RL, RR.
        [Vector2::new(a, b), Vector2::new(a, -b), Vector2::new(-a, b), Vector2::new(-a, -b)]
            .map(|v| v + offset)
    }

    fn params() -> TapsParams {
        TapsParams {
            enabled: true,
            margin_min_m: 0.01,
            margin_nominal_m: 0.03,
            period_rise: 0.5,
            period_fall: 0.25,
            height_fall_mps: 0.2,
            height_rise_mps: 0.05,
            period_max_s: 0.45,
            height_min_m: 0.22,
        }
    }

    const NOMINAL: Nominal = Nominal { period_s: 0.3, height_m: 0.3 };

    #[test]
    fn the_margin_of_a_square_stance_is_the_closed_form() {
        // Feet at (±a, ±b): the polygon at φ_st is (±φa, ±φb), so from the centre the margin is
        // φ·min(a, b), and from a point (x, 0) inside it is φa − |x| when that is the nearer side.
        let offset = Vector2::new(3.0, -2.0);
        let (a, b, phi) = (0.19, 0.14, 0.5);
        let xi = polygon(&square(a, b, offset), phi);
        assert!((margin(&xi, &offset) - phi * b).abs() < 1e-12);
        let p = offset + Vector2::new(0.08, 0.0);
        assert!((margin(&xi, &p) - (phi * a - 0.08)).abs() < 1e-12);
        // Outside: the distance to the nearest side, negative.
        let q = offset + Vector2::new(0.0, phi * b + 0.05);
        assert!((margin(&xi, &q) + 0.05).abs() < 1e-12);
        // Outside past a corner: the distance to the corner.
        let r = offset + Vector2::new(phi * a + 0.03, phi * b + 0.04);
        assert!((margin(&xi, &r) + 0.05).abs() < 1e-12);
    }

    #[test]
    fn the_polygon_scales_about_the_feet_not_the_world_origin() {
        let far = Vector2::new(50.0, 20.0);
        let xi = polygon(&square(0.19, 0.14, far), 0.5);
        assert!(margin(&xi, &far) > 0.0, "a robot far from the origin is inside its polygon");
        // The margin shrinks with the stance fraction.
        let wide = polygon(&square(0.19, 0.14, far), 0.7);
        assert!(margin(&wide, &far) > margin(&xi, &far));
    }

    #[test]
    fn algorithm_1_slows_and_lowers_while_unstable_and_recovers_within_its_bounds() {
        let p = params();
        let mut taps = Taps::new(p, NOMINAL);
        let dt = 0.002;
        taps.update(0.0, false, dt);
        assert_eq!(taps.state().branch, TapsBranch::Unstable);
        assert_eq!(
            (taps.state().period_s, taps.state().height_m),
            (p.period_max_s, p.height_min_m)
        );
        // Marginal: the period may not pass t_g,max, the height not z_min.
        for _ in 0..100 {
            taps.update(0.02, false, dt);
        }
        assert_eq!(taps.state().branch, TapsBranch::Marginal);
        assert_eq!(
            (taps.state().period_s, taps.state().height_m),
            (p.period_max_s, p.height_min_m)
        );
        // Stable again: back at the rates η⁻ and γ⁺ ...
        taps.update(0.05, false, dt);
        assert!((taps.state().period_s - (p.period_max_s - p.period_fall * dt)).abs() < 1e-12);
        assert!((taps.state().height_m - (p.height_min_m + p.height_rise_mps * dt)).abs() < 1e-12);
        // ... until the nominal values, which it does not pass.
        for _ in 0..2000 {
            taps.update(0.05, false, dt);
        }
        assert_eq!(
            (taps.state().period_s, taps.state().height_m),
            (NOMINAL.period_s, NOMINAL.height_m)
        );
        // A reach-limited footstep counts as marginal even with a good margin; NaN as unstable.
        taps.update(0.05, true, dt);
        assert_eq!(taps.state().branch, TapsBranch::Marginal);
        taps.update(f64::NAN, false, dt);
        assert_eq!(taps.state().branch, TapsBranch::Unstable);
    }

    #[test]
    fn disabled_it_measures_the_margin_and_keeps_the_nominal_period_and_height() {
        let mut taps = Taps::new(TapsParams { enabled: false, ..params() }, NOMINAL);
        for margin in [-0.1, 0.0, 0.02, f64::NAN, 0.05] {
            let state = *taps.update(margin, true, 0.002);
            assert_eq!((state.period_s, state.height_m), (NOMINAL.period_s, NOMINAL.height_m));
            assert_eq!(state.branch, TapsBranch::Stable);
            assert!(state.margin_m == margin || margin.is_nan() && state.margin_m.is_nan());
        }
    }
}
