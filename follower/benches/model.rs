//! Cost of the model computations the control tick needs (criterion medians).
//!
//! `cargo bench -p tandem-follower --bench model`

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use std::hint::black_box;
use tandem_follower::model::kinematics::{FootPoint, OperationalJacobian};
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};

fn state() -> (Configuration, Vector18) {
    let joints = Vector12::from_fn(|i, _| [0.05, 0.85, -1.7][i % 3] + 0.01 * i as f64);
    let mut config = Configuration::from_rpy(Vector3::new(0.03, -0.05, 0.4), joints);
    config.position = Vector3::new(0.2, -0.1, 0.29);
    let nu = Vector18::from_fn(|i, _| 0.3 * ((i as f64) * 0.7).sin());
    (config, nu)
}

fn model(c: &mut Criterion) {
    let quad = Quadruped::go2();
    let (config, nu) = state();
    c.bench_function("feet: 4 foot positions and leg Jacobians", |b| {
        b.iter(|| quad.feet(black_box(&config.joints)))
    });
    c.bench_function("M(q): CRBA", |b| b.iter(|| quad.mass_matrix(black_box(&config))));
    c.bench_function("eta(q, nu): RNEA", |b| {
        b.iter(|| quad.nonlinear_effects(black_box(&config), black_box(&nu)))
    });
    // What the wrench estimator needs per tick: η, J at the contact points, (Jᵀ)⁻¹ by four 3×3
    // solves, applied to Sᵀτ − η.
    let tau = Vector12::from_fn(|i, _| [0.5, -3.0, 6.0][i % 3]);
    c.bench_function("wrench estimator set: eta + J + 4 solves", |b| {
        b.iter(|| {
            let config = black_box(&config);
            let eta = quad.nonlinear_effects(config, black_box(&nu));
            let jac = OperationalJacobian::new(&quad, config, FootPoint::Contact);
            let mut y = -eta;
            y.fixed_rows_mut::<12>(6).zip_apply(black_box(&tau), |y, t| *y += t);
            jac.solve_transpose(&(-y))
        })
    });
    // Baseline for the block solve: the same estimate through a dense LU of the 18×18 Jᵀ.
    c.bench_function("wrench estimator set, dense LU of J^T (baseline)", |b| {
        b.iter(|| {
            let config = black_box(&config);
            let eta = quad.nonlinear_effects(config, black_box(&nu));
            let jac = OperationalJacobian::new(&quad, config, FootPoint::Contact).matrix();
            let mut y = -eta;
            y.fixed_rows_mut::<12>(6).zip_apply(black_box(&tau), |y, t| *y += t);
            jac.transpose().lu().solve(&(-y))
        })
    });
}

criterion_group!(benches, model);
criterion_main!(benches);
