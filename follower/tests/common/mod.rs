//! Shared helpers for the follower's numeric tests: random states and finite differences.
#![allow(dead_code, unreachable_pub)]

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};

/// Proptest settings: `cases` random cases from a fixed seed, so a run is reproducible in CI
/// (`PROPTEST_RNG_SEED` explores others), no regression files (failures print their input).
pub fn cases(cases: u32) -> ProptestConfig {
    let seed = std::env::var("PROPTEST_RNG_SEED").ok().and_then(|s| s.parse().ok());
    ProptestConfig {
        cases,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(seed.unwrap_or(0x7a4d_e111)),
        ..ProptestConfig::default()
    }
}

/// Step for central differences; their truncation error is O(h²) ≈ 1e-10 here.
pub const H: f64 = 1e-5;

/// A configuration with every joint strictly inside its range (and knees bent, away from the
/// singular stretched leg), any base position and a tilted base.
pub fn configuration() -> impl Strategy<Value = Configuration> {
    let quad = Quadruped::go2();
    let joints = proptest::collection::vec(0.0..1.0f64, 12).prop_map(move |u| {
        Vector12::from_fn(|i, _| {
            let l = quad.limits[i];
            // Keep 0.1 rad away from the limits.
            (l.lower + 0.1) + u[i] * (l.upper - l.lower - 0.2)
        })
    });
    (joints, prop::array::uniform3(-1.0..1.0f64), prop::array::uniform3(-0.6..0.6f64)).prop_map(
        |(joints, p, rpy)| {
            let mut c = Configuration::from_rpy(Vector3::from(rpy), joints);
            c.position = Vector3::from(p);
            c
        },
    )
}

/// A generalized velocity: base up to 2 m/s and 2 rad/s, joints up to 8 rad/s.
pub fn velocity() -> impl Strategy<Value = Vector18> {
    proptest::collection::vec(-1.0..1.0f64, 18)
        .prop_map(|u| Vector18::from_fn(|i, _| if i < 6 { 2.0 * u[i] } else { 8.0 * u[i] }))
}

/// The unit generalized velocity along coordinate k.
pub fn unit(k: usize) -> Vector18 {
    let mut e = Vector18::zeros();
    e[k] = 1.0;
    e
}

/// d/dt f(q ⊕ ν t) at t = 0, by central differences.
pub fn derivative<F, T>(config: &Configuration, nu: &Vector18, f: F) -> T
where
    F: Fn(&Configuration) -> T,
    T: std::ops::Sub<Output = T> + std::ops::Div<f64, Output = T>,
{
    (f(&config.integrate(nu, H)) - f(&config.integrate(nu, -H))) / (2.0 * H)
}

/// Angular velocity in the world frame of a rotation moving along q ⊕ ν t.
pub fn angular_velocity<F>(config: &Configuration, nu: &Vector18, rotation: F) -> Vector3<f64>
where
    F: Fn(&Configuration) -> Matrix3<f64>,
{
    let plus = rotation(&config.integrate(nu, H));
    let minus = rotation(&config.integrate(nu, -H));
    // For a rotation by a small angle θ about u, (A − Aᵀ)/2 = sin θ [u]×: its axial vector is
    // exact to O(θ³), where the matrix logarithm loses digits near the identity.
    let a = plus * minus.transpose();
    Vector3::new(a[(2, 1)] - a[(1, 2)], a[(0, 2)] - a[(2, 0)], a[(1, 0)] - a[(0, 1)]) / (4.0 * H)
}

/// Relative error |a − b| / max(1, |b|) of two matrices or vectors given as slices.
pub fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let scale: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / scale.max(1.0)
}
