//! Cost of one reactive-QP solve (paper Eq. `didc_optimization`): GPGD against clarabel on the
//! same standing and trotting problems of a Go2 (criterion medians).
//!
//! `cargo bench -p tandem-follower --bench reactive_qp`
//!
//! Before timing, each problem's iteration counts and the distance of each solver's forces from
//! a tight solution are printed, so that the two are compared at a stated accuracy.

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector3, Vector6};
use std::hint::black_box;
use tandem_follower::locomotion::reactive_qp::{
    ClarabelReference, FrictionCone, Gpgd, GpgdSettings, QpWeights, ReactiveQp, kkt_residual,
    step_bound, wrench_map,
};
use tandem_follower::model::kinematics::{FootPoint, OperationalJacobian};
use tandem_follower::{Configuration, Quadruped, Vector12};

/// GPGD as the follower's default configuration sets it up.
fn configured() -> GpgdSettings {
    GpgdSettings::new(&tandem_follower::config::FollowerConfig::default().qp)
}

/// A Go2 on bent legs, slightly rolled and pitched, asked for its weight plus a feedback wrench;
/// F_mpc shares the weight between the stance feet with a little tangential force.
fn problem(stance: [bool; 4]) -> ReactiveQp {
    let quad = Quadruped::go2();
    let joints = Vector12::from_fn(|i, _| [0.05, 0.8, -1.6][i % 3] + 0.01 * i as f64);
    let config = Configuration::from_rpy(Vector3::new(0.03, -0.05, 0.4), joints);
    let jacobian = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
    let weight = quad.total_mass() * quad.gravity;
    let feedback = Vector6::new(8.0, -5.0, 15.0, 1.5, -2.0, 0.8);
    let desired_wrench = quad.gravity_forces(&config).fixed_rows::<6>(0).into_owned() + feedback;
    let share = weight / stance.iter().filter(|&&s| s).count() as f64;
    let mpc_forces =
        Vector12::from_fn(|i, _| if !stance[i / 3] { 0.0 } else { [3.0, -2.0, share][i % 3] });
    ReactiveQp {
        wrench_map: wrench_map(&jacobian),
        desired_wrench,
        mpc_forces,
        weights: QpWeights::diagonal([1.0, 1.0, 1.0, 10.0, 10.0, 10.0], 1e-4, 1e-2),
        cone: FrictionCone { friction: 0.6, max_normal_force: 200.0 },
        stance,
    }
}

fn fast_clarabel() -> ClarabelReference {
    // The fast settings (docs/decisions.md, Reactive QP solver): tolerances 1e-7, no iterative
    // refinement.
    let mut settings = ClarabelReference::settings(1e-7);
    settings.iterative_refinement_enable = false;
    ClarabelReference::new(settings)
}

fn report(name: &str, problem: &ReactiveQp) {
    let exact =
        Gpgd::new(GpgdSettings { max_iterations: 1_000_000, tolerance: 1e-14, ..configured() })
            .solve(problem);
    let gpgd = Gpgd::new(configured()).solve(problem);
    let tight = Gpgd::new(GpgdSettings { tolerance: 1e-8, ..configured() }).solve(problem);
    let clarabel = fast_clarabel().solve(problem).expect("clarabel runs");
    println!(
        "{name}: L bound {:.3}; GPGD {:?} in {} iterations, |F - F*| {:.2e} N, r {:.2e}; \
         GPGD at 1e-8 {} iterations, |F - F*| {:.2e} N, r {:.2e}; \
         clarabel {:?} in {} iterations, |F - F*| {:.2e} N, r {:.2e}",
        step_bound(problem),
        gpgd.status,
        gpgd.iterations,
        (gpgd.forces - exact.forces).norm(),
        kkt_residual(problem, &gpgd.forces),
        tight.iterations,
        (tight.forces - exact.forces).norm(),
        kkt_residual(problem, &tight.forces),
        clarabel.status,
        clarabel.iterations,
        (clarabel.forces - exact.forces).norm(),
        kkt_residual(problem, &clarabel.forces),
    );
}

fn reactive_qp(c: &mut Criterion) {
    for (name, stance) in [("standing", [true; 4]), ("trotting", [true, false, false, true])] {
        let problem = problem(stance);
        report(name, &problem);
        let mut gpgd = Gpgd::new(configured());
        c.bench_function(&format!("reactive QP {name}: GPGD"), |b| {
            b.iter(|| gpgd.solve(black_box(&problem)))
        });
        let mut setup = Gpgd::new(GpgdSettings { max_iterations: 1, ..configured() });
        c.bench_function(&format!("reactive QP {name}: GPGD setup and one step"), |b| {
            b.iter(|| setup.solve(black_box(&problem)))
        });
        let mut tight = Gpgd::new(GpgdSettings { tolerance: 1e-8, ..configured() });
        c.bench_function(&format!("reactive QP {name}: GPGD (tolerance 1e-8)"), |b| {
            b.iter(|| tight.solve(black_box(&problem)))
        });
        let mut clarabel = fast_clarabel();
        clarabel.solve(&problem).expect("clarabel builds");
        c.bench_function(&format!("reactive QP {name}: clarabel (updated in place)"), |b| {
            b.iter(|| clarabel.solve(black_box(&problem)).expect("clarabel runs"))
        });
    }
}

criterion_group!(benches, reactive_qp);
criterion_main!(benches);
