//! Cost of the base-wrench estimation of one control tick (paper Section II-C), criterion
//! medians: everything the tick computes for it from (q, ν, τ), namely M(q) by CRBA, η(q, ν) by
//! RNEA, J(q) at the contact points, (Jᵀ)⁻¹ by four 3×3 solves, the bias and the 3 Hz filter.
//!
//! `cargo bench -p tandem-follower --bench wrench`
//!
//! Three variants in one run, so their ratios hold on a loaded machine: the default (with the
//! inertial term M(q)ν̇), the paper's form (without it, so without M(q)), and the default with a
//! dense LU of the 18×18 Jᵀ in place of the block solve, the baseline the block solve beats.

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector3};
use std::hint::black_box;
use tandem_follower::estimation::wrench::{WrenchEstimator, WrenchParams, external_wrench};
use tandem_follower::model::kinematics::{FootPoint, OperationalJacobian};
use tandem_follower::{Configuration, Matrix18, Quadruped, Vector12, Vector18};

const RATE_HZ: f64 = 500.0;

fn state(tick: u32) -> (Configuration, Vector18, [f64; 12]) {
    // A slowly moving trotting pose, so that every tick differs as in the loop.
    let s = f64::from(tick) * 1e-3;
    let joints = Vector12::from_fn(|i, _| [0.05, 0.85, -1.7][i % 3] + 0.01 * (i as f64 + s).sin());
    let mut config = Configuration::from_rpy(Vector3::new(0.03, -0.05, 0.4 + s), joints);
    config.position = Vector3::new(0.2, -0.1, 0.29);
    let nu = Vector18::from_fn(|i, _| 0.3 * ((i as f64) * 0.7 + s).sin());
    let tau = std::array::from_fn(|i| [0.5, -3.0, 6.0][i % 3] + s);
    (config, nu, tau)
}

fn wrench(c: &mut Criterion) {
    let quad = Quadruped::go2();
    let acceleration = Vector3::new(0.1, -0.2, 0.05);
    for (name, inertial_terms) in [
        ("wrench estimation per tick (default: inertial term, filter, bias)", true),
        ("wrench estimation per tick (paper's form: no inertial term)", false),
    ] {
        let settings = WrenchParams { inertial_terms, ..WrenchParams::default() };
        let mut estimator = WrenchEstimator::new(settings, RATE_HZ).expect("valid cutoff");
        let mut tick = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                tick += 1;
                let (config, nu, tau) = state(tick);
                let config = black_box(&config);
                let jacobian = OperationalJacobian::new(&quad, config, FootPoint::Contact);
                let mass_matrix =
                    if inertial_terms { quad.mass_matrix(config) } else { Matrix18::zeros() };
                let bias = quad.nonlinear_effects(config, &nu);
                let rotation: Matrix3<f64> = config.orientation.to_rotation_matrix().into_inner();
                estimator
                    .update(
                        &jacobian,
                        &mass_matrix,
                        &bias,
                        &nu,
                        &tau,
                        &rotation,
                        &acceleration,
                        1.0 / RATE_HZ,
                    )
                    .map(|estimate| estimate.base_force)
            })
        });
    }
    let mut tick = 0;
    c.bench_function("baseline: the default with a dense LU of J^T (18x18)", |b| {
        b.iter(|| {
            tick += 1;
            let (config, nu, tau) = state(tick);
            let config = black_box(&config);
            let jacobian = OperationalJacobian::new(&quad, config, FootPoint::Contact);
            let mass_matrix = quad.mass_matrix(config);
            let bias = quad.nonlinear_effects(config, &nu);
            let mut generalized = -bias - mass_matrix * Vector18::repeat(0.01);
            for (j, t) in tau.iter().enumerate() {
                generalized[6 + j] += t;
            }
            jacobian.matrix().transpose().lu().solve(&(-generalized))
        })
    });
    // The block solve alone, for the ratio to the dense one above.
    let (config, nu, tau) = state(0);
    let jacobian = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
    let mass_matrix = quad.mass_matrix(&config);
    let bias = quad.nonlinear_effects(&config, &nu);
    c.bench_function("F_e from given M, eta, J (block solve only)", |b| {
        b.iter(|| {
            external_wrench(
                black_box(&jacobian),
                &mass_matrix,
                &bias,
                &Vector18::repeat(0.01),
                black_box(&tau),
            )
        })
    });
}

criterion_group!(benches, wrench);
criterion_main!(benches);
