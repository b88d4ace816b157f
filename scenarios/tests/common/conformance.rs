//! The physics every backend must get right, one suite over `dyn Simulator`: each backend's test
//! file runs every check on its own simulator with [`conformance_suite!`], and adds only what is
//! particular to it.

use nalgebra::{Point3, Vector3};
use std::sync::Arc;
use tandem_follower::model::RobotModel;
use tandem_follower::{Configuration, Quadruped, Vector12};
use tandem_scenarios::sim::{
    BodyRef, BoxSpec, PayloadSpec, RobotSpec, RobotState, Simulator, WorldSpec,
};

/// Builds a backend's simulator for a world.
pub(crate) type Build = fn(&WorldSpec) -> Box<dyn Simulator>;

/// The stand pose's joints.
pub(crate) fn stand_joints() -> Vector12 {
    Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3])
}

/// One Go2 in `initial` under `gravity`, 1 ms steps.
pub(crate) fn world(gravity: f64, initial: Configuration) -> WorldSpec {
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

/// Standing, feet just on the ground.
pub(crate) fn standing() -> Configuration {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 0.29;
    initial
}

/// Joint PD towards the stand at 500 Hz (every second 1 ms step), as `stand.toml` runs it.
pub(crate) fn pd_step(sim: &mut dyn Simulator, robot: usize, step: usize, kp: f64) {
    if step.is_multiple_of(2) {
        let state = sim.robot_state(robot);
        let qd = state.velocity.fixed_rows::<12>(6);
        let tau = (stand_joints() - state.config.joints) * kp - qd * 2.0;
        sim.set_joint_torques(robot, &tau);
    }
}

/// v + ω × r at the trunk point `local` (base frame), from a reported state.
fn point_velocity_at(state: &RobotState, local: Vector3<f64>) -> Vector3<f64> {
    let r = state.config.orientation * local;
    state.world_linear_velocity() + state.world_angular_velocity().cross(&r)
}

pub(crate) fn initial_state_is_the_requested_configuration(build: Build) {
    let joints = Vector12::from_fn(|i, _| [0.2, 0.7, -1.5][i % 3] + 0.01 * i as f64);
    let mut initial = Configuration::from_rpy(Vector3::new(0.1, -0.05, 0.3), joints);
    initial.position = Vector3::new(0.5, -0.2, 1.0);
    let sim = build(&world(0.0, initial));
    let state = sim.robot_state(0);
    assert!((state.config.joints - joints).amax() < 1e-12, "{}", state.config.joints);
    assert!((state.config.position - initial.position).norm() < 1e-12);
    assert!(state.config.orientation.angle_to(&initial.orientation) < 1e-9);
}

pub(crate) fn free_fall_matches_gravity(build: Build) {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 2.0;
    let mut sim = build(&world(9.81, initial));
    for _ in 0..300 {
        sim.step().unwrap();
    }
    let t = sim.time();
    assert!((t - 0.3).abs() < 1e-9, "time {t}");
    let state = sim.robot_state(0);
    let vz = state.world_linear_velocity().z;
    assert!((vz + 9.81 * t).abs() < 1e-6 * 9.81 * t, "v_z {vz} vs {}", -9.81 * t);
    // z = z0 − ½ g t², up to the integrator's one-step error g·t·dt.
    let expected = 2.0 - 0.5 * 9.81 * t * t;
    let tolerance = 9.81 * t * sim.dt();
    let z = state.config.position.z;
    assert!((z - expected).abs() < tolerance, "{z} vs {expected}");
}

pub(crate) fn reported_velocity_is_the_trunk_origin_velocity_in_the_base_frame(build: Build) {
    let mut initial = Configuration::from_rpy(Vector3::new(0.2, 0.1, -0.4), stand_joints());
    initial.position.z = 1.0;
    let mut sim = build(&world(0.0, initial));
    // Spin and push it with an off-centre force, then let it fly freely.
    for _ in 0..50 {
        let p = sim.body_pose(BodyRef::Trunk(0)) * Point3::new(0.2, 0.1, 0.05);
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
        // A point fixed on the trunk: its finite-difference velocity is the reported one, and
        // the simulator's point velocity agrees with the state's.
        let local = Vector3::new(0.1, -0.2, 0.3);
        let world_point = |s: &RobotState| (s.config.orientation * local) + s.config.position;
        let fd_point = (world_point(&after) - world_point(&before)) / dt;
        let reported = point_velocity_at(&mid, local);
        assert!((fd_point - reported).norm() < 1e-2 * reported.norm(), "{fd_point} vs {reported}");
        let pv = sim.point_velocity(BodyRef::Trunk(0), world_point(&after));
        assert!((pv - point_velocity_at(&after, local)).norm() < 1e-9, "{pv}");
    }
}

pub(crate) fn joint_torques_are_clamped_to_the_model_limits(build: Build) {
    let mut sim = build(&world(0.0, standing()));
    let applied = sim.set_joint_torques(0, &Vector12::from_element(100.0));
    let quad = Quadruped::go2();
    for i in 0..12 {
        assert_eq!(applied[i], quad.limits[i].torque);
    }
    let negative = sim.set_joint_torques(0, &Vector12::from_element(-100.0));
    for i in 0..12 {
        assert_eq!(negative[i], -quad.limits[i].torque);
    }
    let nan = sim.set_joint_torques(0, &Vector12::from_element(f64::NAN));
    assert!(nan.iter().all(|t| *t == 0.0));
}

/// Ten seconds of a PD stand: it stays up, on its four feet only, which carry its weight. The
/// simulator is returned for a backend's own further checks.
pub(crate) fn a_pd_stand_stays_up_ten_seconds_on_its_weight(build: Build) -> Box<dyn Simulator> {
    let mut sim = build(&world(9.81, standing()));
    let mut forces = Vec::new();
    for step in 0..10_000 {
        pd_step(sim.as_mut(), 0, step, 60.0);
        sim.step().unwrap();
        if step > 5000 {
            forces.push(sim.foot_contacts(0).force.iter().map(|f| f.z).sum::<f64>());
        }
    }
    let height = sim.robot_state(0).config.position.z;
    assert!(height > 0.24 && height < 0.3, "height {height}");
    assert!(!sim.non_foot_ground_contact(0));
    let contacts = sim.foot_contacts(0);
    assert!(contacts.in_contact.iter().all(|c| *c), "{contacts:?}");
    let mean = forces.iter().sum::<f64>() / forces.len() as f64;
    let weight = Quadruped::go2().total_mass() * 9.81;
    assert!((mean - weight).abs() < 0.01 * weight, "{mean} vs {weight}");
    sim
}

pub(crate) fn a_payload_adds_its_weight_to_the_feet(build: Build) {
    let mut spec = world(9.81, standing());
    let payload = 5.0;
    spec.robots[0].payloads.push(PayloadSpec {
        mass: payload,
        position: Vector3::new(0.0, 0.0, 0.08),
        half_extents: Vector3::new(0.1, 0.05, 0.02),
    });
    let mut sim = build(&spec);
    let mut forces = Vec::new();
    for step in 0..3000 {
        pd_step(sim.as_mut(), 0, step, 80.0);
        sim.step().unwrap();
        if step > 2000 {
            forces.push(sim.foot_contacts(0).force.iter().map(|f| f.z).sum::<f64>());
        }
    }
    let mean = forces.iter().sum::<f64>() / forces.len() as f64;
    let weight = (Quadruped::go2().total_mass() + payload) * 9.81;
    assert!((mean - weight).abs() < 0.01 * weight, "{mean} vs {weight}");
}

pub(crate) fn rays_hit_a_box_and_the_ground_and_miss_into_the_void(build: Build) {
    let mut spec = world(9.81, standing());
    spec.boxes.push(BoxSpec {
        position: Vector3::new(2.0, 0.0, 0.5),
        yaw: 0.0,
        half_extents: Vector3::new(0.25, 1.0, 0.5),
    });
    let mut sim = build(&spec);
    sim.step().unwrap();
    let mut hits = Vec::new();
    let ahead = Vector3::new(0.5, 0.0, 0.5);
    sim.cast_rays(ahead, &[Vector3::x(), Vector3::z(), -Vector3::z()], 10.0, &mut hits);
    assert!((hits[0] - 1.25).abs() < 1e-6, "box face at x = 1.75: {}", hits[0]);
    assert!(hits[1].is_infinite(), "nothing above: {}", hits[1]);
    assert!((hits[2] - 0.5).abs() < 1e-6, "the ground: {}", hits[2]);
    let beside = Vector3::new(0.5, 1.5, 0.5);
    sim.cast_rays(beside, &[Vector3::x()], 10.0, &mut hits);
    assert!(hits[0].is_infinite(), "the box ends at y = 1: {}", hits[0]);
    sim.cast_rays(beside, &[-Vector3::z()], 0.4, &mut hits);
    assert!(hits[0].is_infinite(), "the ground beyond the range: {}", hits[0]);
}

/// One `#[test]` per check of the suite, on the simulators `$build` makes.
macro_rules! conformance_suite {
    ($build:expr) => {
        mod conformance {
            use super::common::conformance as suite;

            #[test]
            fn initial_state_is_the_requested_configuration() {
                suite::initial_state_is_the_requested_configuration($build);
            }

            #[test]
            fn free_fall_matches_gravity() {
                suite::free_fall_matches_gravity($build);
            }

            #[test]
            fn reported_velocity_is_the_trunk_origin_velocity_in_the_base_frame() {
                suite::reported_velocity_is_the_trunk_origin_velocity_in_the_base_frame($build);
            }

            #[test]
            fn joint_torques_are_clamped_to_the_model_limits() {
                suite::joint_torques_are_clamped_to_the_model_limits($build);
            }

            #[test]
            fn a_pd_stand_stays_up_ten_seconds_on_its_weight() {
                suite::a_pd_stand_stays_up_ten_seconds_on_its_weight($build);
            }

            #[test]
            fn a_payload_adds_its_weight_to_the_feet() {
                suite::a_payload_adds_its_weight_to_the_feet($build);
            }

            #[test]
            fn rays_hit_a_box_and_the_ground_and_miss_into_the_void() {
                suite::rays_hit_a_box_and_the_ground_and_miss_into_the_void($build);
            }
        }
    };
}
pub(crate) use conformance_suite;
