//! Simulated steps per wall second (criterion throughput, one element = one physics step of
//! 1 ms with the PD stand's motor torques applied): one standing Go2, and two Go2s joined by a
//! rod. `cargo bench -p tandem-scenarios` (add `--features mujoco` for the MuJoCo backend).

#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use std::sync::Arc;
use tandem_follower::model::RobotModel;
use tandem_follower::{Configuration, Vector12};
use tandem_scenarios::runner::{Backend, build_simulator};
use tandem_scenarios::sim::{RobotSpec, RodEnd, RodSpec, Simulator, WorldSpec};

const STEPS: u64 = 200;

fn stand() -> Vector12 {
    Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3])
}

fn world(robots: usize) -> WorldSpec {
    let model = Arc::new(RobotModel::go2());
    let robots: Vec<RobotSpec> = (0..robots)
        .map(|i| {
            let mut initial = Configuration::level(stand());
            initial.position = Vector3::new(1.2 * i as f64, 0.0, 0.29);
            RobotSpec { name: format!("r{i}"), model: model.clone(), initial, payloads: vec![] }
        })
        .collect();
    let rod = (robots.len() == 2).then(|| RodSpec {
        robot: 0,
        mount: Vector3::new(0.1, 0.0, 0.08),
        direction: Vector3::x(),
        length: 1.0,
        radius: 0.015,
        mass: 1.0,
        end: RodEnd::Robot { robot: 1, mount: Vector3::new(-0.1, 0.0, 0.08) },
    });
    WorldSpec {
        dt: 0.001,
        solver_iterations: 1,
        friction: 0.8,
        gravity: 9.81,
        robots,
        boxes: vec![],
        rod,
    }
}

fn pd_steps(sim: &mut dyn Simulator, steps: u64) {
    for _ in 0..steps {
        for r in 0..sim.robot_count() {
            let s = sim.robot_state(r);
            let tau = (stand() - s.config.joints) * 60.0 - s.velocity.fixed_rows::<12>(6) * 2.0;
            sim.set_joint_torques(r, &tau);
        }
        sim.step().expect("stable");
    }
}

fn backends() -> Vec<(&'static str, Backend)> {
    let mut out = vec![("rapier", Backend::Rapier)];
    if cfg!(feature = "mujoco") {
        out.push(("mujoco", Backend::Mujoco));
    }
    out
}

fn simulation(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim steps");
    group.throughput(Throughput::Elements(STEPS));
    for (name, backend) in backends() {
        for (label, robots) in [("one standing Go2", 1), ("two rod-coupled Go2s", 2)] {
            let mut sim = build_simulator(backend, &world(robots)).expect("builds");
            pd_steps(sim.as_mut(), 500);
            group.bench_function(format!("{name}: {label}"), |b| {
                b.iter(|| pd_steps(sim.as_mut(), STEPS))
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = simulation
}
criterion_main!(benches);
