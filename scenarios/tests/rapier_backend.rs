//! The rapier backend against closed forms: kinematic agreement with tandem's model, free fall,
//! velocity conventions, a PD stand.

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
