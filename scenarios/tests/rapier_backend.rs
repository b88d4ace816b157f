//! The rapier backend against closed forms: kinematic agreement with tandem's model, free fall,
//! velocity conventions, a PD stand.

mod common;

use nalgebra::Vector3;
use std::sync::Arc;
use tandem_follower::model::RobotModel;
use tandem_follower::{Configuration, Quadruped, Vector12};
use tandem_scenarios::rapier_backend::RapierSim;
use tandem_scenarios::sim::{BodyRef, RobotSpec, Simulator, WorldSpec};

fn stand_joints() -> Vector12 {
    Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3])
}

fn world(gravity: f64, initial: Configuration) -> WorldSpec {
    WorldSpec {
        dt: 0.001,
        solver_iterations: 4,
        friction: 0.8,
        gravity,
        robots: vec![RobotSpec {
            name: "go2".into(),
            model: Arc::new(RobotModel::go2()),
            initial,
            payloads: vec![],
        }],
        boxes: vec![],
        rod: None,
    }
}

#[test]
fn initial_state_is_the_requested_configuration() {
    let joints = Vector12::from_fn(|i, _| [0.2, 0.7, -1.5][i % 3] + 0.01 * i as f64);
    let mut initial = Configuration::from_rpy(Vector3::new(0.1, -0.05, 0.3), joints);
    initial.position = Vector3::new(0.5, -0.2, 1.0);
    let sim = RapierSim::new(&world(0.0, initial)).unwrap();
    let state = sim.robot_state(0);
    assert!((state.config.joints - joints).amax() < 1e-12, "{}", state.config.joints);
    assert!((state.config.position - initial.position).norm() < 1e-12);
    assert!(state.config.orientation.angle_to(&initial.orientation) < 1e-9);
}

#[test]
fn free_fall_matches_gravity() {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 2.0;
    let mut sim = RapierSim::new(&world(9.81, initial)).unwrap();
    let steps = 300;
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let t = sim.time();
    let state = sim.robot_state(0);
    let vz = state.world_linear_velocity().z;
    assert!((vz + 9.81 * t).abs() < 1e-6 * 9.81 * t, "v_z {vz} vs {}", -9.81 * t);
    // z = z0 − ½ g t², up to the integrator's one-step error g·t·dt.
    let expected = 2.0 - 0.5 * 9.81 * t * t;
    let tolerance = 9.81 * t * sim.dt();
    assert!(
        (state.config.position.z - expected).abs() < tolerance,
        "{} vs {expected}",
        state.config.position.z
    );
}

#[test]
fn reported_velocity_is_the_trunk_origin_velocity_in_the_base_frame() {
    let mut initial = Configuration::from_rpy(Vector3::new(0.2, 0.1, -0.4), stand_joints());
    initial.position.z = 1.0;
    let mut sim = RapierSim::new(&world(0.0, initial)).unwrap();
    // Spin and push it with an off-centre force, then let it fly freely.
    for _ in 0..50 {
        let p = sim.body_pose(BodyRef::Trunk(0)) * nalgebra::Point3::new(0.2, 0.1, 0.05);
        sim.add_force(BodyRef::Trunk(0), Vector3::new(30.0, -20.0, 10.0), p.coords);
        sim.step().unwrap();
    }
    for _ in 0..20 {
        let before = sim.robot_state(0);
        sim.step().unwrap();
        let mid = sim.robot_state(0);
        sim.step().unwrap();
        let after = sim.robot_state(0);
        let dt = 2.0 * sim.dt();
        let fd_linear = (after.config.position - before.config.position) / dt;
        let fd_angular =
            (after.config.orientation * before.config.orientation.inverse()).scaled_axis() / dt;
        let v = mid.world_linear_velocity();
        let w = mid.world_angular_velocity();
        assert!(w.norm() > 0.1, "the body spins: {w}");
        assert!((fd_linear - v).norm() < 1e-3 * v.norm().max(1.0), "{fd_linear} vs {v}");
        assert!(
            (fd_angular - w).norm() < 1e-2 * w.norm(),
            "fd {fd_angular} vs state {w}, body-frame state {}",
            mid.config.orientation.inverse() * w
        );
    }
}

#[test]
fn joint_torques_are_clamped_to_the_model_limits() {
    let mut sim = RapierSim::new(&world(0.0, Configuration::level(stand_joints()))).unwrap();
    let applied = sim.set_joint_torques(0, &Vector12::from_element(100.0));
    let quad = Quadruped::go2();
    for i in 0..12 {
        assert_eq!(applied[i], quad.limits[i].torque);
    }
    let nan = sim.set_joint_torques(0, &Vector12::from_element(f64::NAN));
    assert!(nan.iter().all(|t| *t == 0.0));
}

#[test]
fn a_pd_stand_stays_up_ten_seconds() {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 0.29;
    let mut sim = RapierSim::new(&world(9.81, initial)).unwrap();
    let target = stand_joints();
    let mut heights = Vec::new();
    let mut forces = Vec::new();
    for step in 0..10_000 {
        if step % 2 == 0 {
            let state = sim.robot_state(0);
            let q = state.config.joints;
            let qd = state.velocity.fixed_rows::<12>(6);
            let tau = (target - q) * 60.0 - qd * 2.0;
            sim.set_joint_torques(0, &tau);
        }
        sim.step().unwrap();
        heights.push(sim.robot_state(0).config.position.z);
        if step > 5000 {
            forces.push(sim.foot_contacts(0).force.iter().map(|f| f.z).sum::<f64>());
        }
    }
    let final_height = *heights.last().unwrap();
    assert!(final_height > 0.24 && final_height < 0.3, "height {final_height}");
    assert!(!sim.non_foot_ground_contact(0));
    let contacts = sim.foot_contacts(0);
    assert!(contacts.in_contact.iter().all(|c| *c), "{contacts:?}");
    // The four normal forces carry the robot's weight.
    let mean = forces.iter().sum::<f64>() / forces.len() as f64;
    let weight = Quadruped::go2().total_mass() * 9.81;
    assert!((mean - weight).abs() < 0.01 * weight, "{mean} vs {weight}");
}

#[test]
fn a_payload_adds_its_weight_to_the_feet() {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 0.29;
    let mut spec = world(9.81, initial);
    spec.robots[0].payloads.push(tandem_scenarios::sim::PayloadSpec {
        mass: 5.0,
        position: Vector3::new(0.0, 0.0, 0.08),
        half_extents: Vector3::new(0.1, 0.05, 0.02),
    });
    let mut sim = RapierSim::new(&spec).unwrap();
    let target = stand_joints();
    let mut forces = Vec::new();
    for step in 0..3000 {
        let state = sim.robot_state(0);
        let tau = (target - state.config.joints) * 80.0 - state.velocity.fixed_rows::<12>(6) * 2.0;
        sim.set_joint_torques(0, &tau);
        sim.step().unwrap();
        if step > 2000 {
            forces.push(sim.foot_contacts(0).force.iter().map(|f| f.z).sum::<f64>());
        }
    }
    let mean = forces.iter().sum::<f64>() / forces.len() as f64;
    let weight = (Quadruped::go2().total_mass() + 5.0) * 9.81;
    assert!((mean - weight).abs() < 0.01 * weight, "{mean} vs {weight}");
}

#[test]
fn rays_hit_a_box_at_its_distance_and_miss_into_the_void() {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 0.29;
    let mut spec = world(9.81, initial);
    spec.boxes.push(tandem_scenarios::sim::BoxSpec {
        position: Vector3::new(2.0, 0.0, 0.5),
        yaw: 0.0,
        half_extents: Vector3::new(0.25, 1.0, 0.5),
    });
    let mut sim = RapierSim::new(&spec).unwrap();
    sim.step().unwrap();
    let origin = Vector3::new(0.5, 0.0, 0.5);
    let mut hits = Vec::new();
    sim.cast_rays(origin, &[Vector3::x(), Vector3::z(), -Vector3::z()], 10.0, &mut hits);
    assert!((hits[0] - 1.25).abs() < 1e-6, "box face at x = 1.75: {}", hits[0]);
    assert!(hits[1].is_infinite(), "nothing above");
    assert!((hits[2] - 0.5).abs() < 1e-6, "the ground: {}", hits[2]);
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
