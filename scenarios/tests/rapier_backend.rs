//! The rapier backend: the conformance suite every backend passes (closed forms: free fall,
//! velocity conventions, torque limits, a PD stand on its weight, payloads, rays), and rod-coupled
//! pairs.

mod common;

use common::conformance::{stand_joints, world};
use nalgebra::Vector3;
use std::sync::Arc;
use tandem_follower::Configuration;
use tandem_follower::model::RobotModel;
use tandem_scenarios::rapier_backend::RapierSim;
use tandem_scenarios::sim::{BodyRef, RobotSpec, Simulator, WorldSpec};

common::conformance::conformance_suite!(super::rapier);

fn rapier(spec: &WorldSpec) -> Box<dyn Simulator> {
    Box::new(RapierSim::new(spec).unwrap())
}

/// Two standing Go2s 1.2 m apart, joined by a level 1 m rod of `rod_mass` between the tops of
/// their trunks when there is one.
fn pair_world(rod_mass: Option<f64>) -> WorldSpec {
    let mut a = Configuration::level(stand_joints());
    a.position.z = 0.29;
    let mut b = a;
    b.position.x = common::ROD_PAIR_SPACING_M;
    let mut spec = world(9.81, a);
    spec.robots.push(RobotSpec {
        name: "leader".into(),
        model: Arc::new(RobotModel::go2()),
        initial: b,
        payloads: vec![],
    });
    spec.rod = rod_mass.map(common::level_rod);
    spec
}

/// One step of both robots PD-standing, the second pulled forward with `pull` [N].
fn pair_step(sim: &mut RapierSim, pull: f64) {
    let target = stand_joints();
    for r in 0..2 {
        let state = sim.robot_state(r);
        let tau = (target - state.config.joints) * 60.0 - state.velocity.fixed_rows::<12>(6) * 2.0;
        sim.set_joint_torques(r, &tau);
    }
    if pull != 0.0 {
        let p = sim.body_pose(BodyRef::Trunk(1)).translation.vector;
        sim.add_force(BodyRef::Trunk(1), Vector3::new(pull, 0.0, 0.0), p);
    }
    sim.step().unwrap();
}

/// The pair, the second pulled forward with 40 N after 1 s; returns the largest rod joint gap
/// and how far the pulled robot moved.
fn pull_pair(with_rod: bool) -> (f64, f64) {
    let mut sim = RapierSim::new(&pair_world(with_rod.then_some(1.0))).unwrap();
    assert!(
        sim.rod_joint_gaps().iter().all(|g| *g < 1e-9),
        "built closed: {:?}",
        sim.rod_joint_gaps()
    );
    let mut worst: f64 = 0.0;
    for step in 0..3000 {
        pair_step(&mut sim, if step > 1000 { 40.0 } else { 0.0 });
        worst = sim.rod_joint_gaps().into_iter().fold(worst, f64::max);
    }
    (worst, sim.robot_state(1).config.position.x - common::ROD_PAIR_SPACING_M)
}

#[test]
fn two_robots_joined_by_a_rod_stay_joined() {
    let (gap, moved_with_rod) = pull_pair(true);
    assert!(gap < 1e-3, "gap {gap}");
    // The rod passes the pull on: the follower holds the pulled robot back.
    let (_, moved_alone) = pull_pair(false);
    assert!(moved_alone > 0.005, "the pull moves a lone robot: {moved_alone}");
    assert!(moved_with_rod < 0.5 * moved_alone, "{moved_with_rod} vs {moved_alone}");
}

#[test]
fn the_lidar_sees_the_rod_that_collides_with_nothing() {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 0.29;
    let mut spec = world(9.81, initial);
    spec.rod = Some(tandem_scenarios::sim::RodSpec {
        robot: 0,
        mount: Vector3::new(0.1, 0.0, 0.08),
        direction: Vector3::x(),
        length: 1.0,
        radius: 0.02,
        mass: 1.0,
        end: tandem_scenarios::sim::RodEnd::Hand,
    });
    let mut sim = RapierSim::new(&spec).unwrap();
    sim.step().unwrap();
    let (start, end) = sim.rod_ends().unwrap();
    let middle = 0.5 * (start + end);
    let mut hits = Vec::new();
    sim.cast_rays(middle + Vector3::new(0.0, 0.0, 1.0), &[-Vector3::z()], 5.0, &mut hits);
    assert!((hits[0] - (1.0 - 0.02)).abs() < 1e-3, "the ray stops on the rod's top: {}", hits[0]);
}

/// A 2 kg rod hanging level between two standing robots: by symmetry each mount carries half
/// its weight, and the force on the mount robot points down; a pull on the far robot comes
/// through the rod as a pull on the mount.
#[test]
fn the_rod_mount_force_carries_half_a_level_rods_weight() {
    let mass = 2.0;
    let mut sim = RapierSim::new(&pair_world(Some(mass))).unwrap();
    let (mut still, mut pulled) = (Vector3::zeros(), Vector3::zeros());
    for step in 0..4000 {
        pair_step(&mut sim, if step >= 2000 { 30.0 } else { 0.0 });
        let force = sim.rod_mount_force().unwrap();
        if (1000..2000).contains(&step) {
            still += force / 1000.0;
        } else if step >= 3000 {
            pulled += force / 1000.0;
        }
    }
    let half_weight = 0.5 * mass * 9.81;
    assert!((still.z + half_weight).abs() < 0.05 * half_weight, "{still}");
    // Horizontally only what the two PD stances press on each other (about a newton).
    assert!(still.xy().norm() < 0.3 * half_weight, "{still}");
    assert!(pulled.x > 5.0, "the pull reaches the mount: {pulled}");
}
