//! Cost of one ConvexMPC solve (criterion medians): N = 10, Δt 0.03 s, a trot schedule, the
//! solver updated in place, against the same problem with a solver built afresh every time.
//!
//! `cargo bench -p tandem-follower --bench mpc`

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use std::hint::black_box;
use tandem_follower::locomotion::mpc::{ConvexMpc, MpcInput, MpcSettings, MpcState};

/// Trotting forward at 0.5 m/s and turning at 0.5 rad/s from the Go2's stance, one diagonal in
/// stance for the first half of the horizon and the other after.
fn trot_problem(settings: &MpcSettings) -> MpcInput {
    let com = Vector3::new(0.021, 0.0, 0.33);
    let feet = [(0.176, 0.142), (0.176, -0.142), (-0.21, 0.142), (-0.21, -0.142)]
        .map(|(x, y)| Vector3::new(x, y, 0.0));
    let mut state = MpcState::at_rest(com, 0.0);
    state.velocity = Vector3::new(0.45, 0.02, 0.0);
    state.angular_velocity = Vector3::new(0.05, -0.03, 0.4);
    let mut input = MpcInput::hold(settings.horizon, state, feet);
    let (v, yaw_rate) = (0.5, 0.5);
    for (k, reference) in input.reference.iter_mut().enumerate() {
        let t = (k + 1) as f64 * settings.dt;
        reference.position = com + Vector3::new(v * t, 0.0, 0.0);
        reference.rpy.z = yaw_rate * t;
        reference.velocity = Vector3::new(v, 0.0, 0.0);
        reference.angular_velocity = Vector3::new(0.0, 0.0, yaw_rate);
    }
    let pairs = [[true, false, false, true], [false, true, true, false]];
    for (k, contact) in input.contact.iter_mut().enumerate() {
        *contact = pairs[(k + 2) / 5 % 2];
    }
    input
}

fn mpc(c: &mut Criterion) {
    let settings = MpcSettings::go2();
    let input = trot_problem(&settings);
    let mut solver = ConvexMpc::new(settings.clone()).expect("valid settings");
    let iterations = solver.solve(&input).expect("solves").iterations;
    eprintln!("trot problem: {iterations} iterations, (variables, rows) {:?}", solver.size());
    c.bench_function("mpc: trot N=10, in place", |b| {
        b.iter(|| {
            solver.solve(black_box(&input)).expect("solves");
        })
    });
    c.bench_function("mpc: trot N=10, fresh solver each time", |b| {
        b.iter(|| {
            let mut fresh = ConvexMpc::new(black_box(settings.clone())).expect("valid settings");
            fresh.solve(black_box(&input)).expect("solves").forces[0]
        })
    });
}

criterion_group!(benches, mpc);
criterion_main!(benches);
