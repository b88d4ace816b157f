//! The MuJoCo backend against closed forms (free fall, pendulums for armature, damping and
//! friction loss, velocity conventions, a PD stand carrying its weight, a level rod's weight on
//! its mounts) and against the rapier backend on the shipped scenarios.
#![cfg(feature = "mujoco")]

mod common;

use nalgebra::{Unit, Vector3};
use std::path::PathBuf;
use std::sync::Arc;
use tandem_follower::model::{Joint, RobotModel};
use tandem_follower::{Configuration, Quadruped, Vector12};
use tandem_scenarios::catalog;
use tandem_scenarios::mujoco_backend::MujocoSim;
use tandem_scenarios::runner::{self, Backend, RunOptions};
use tandem_scenarios::scenario::Scenario;
use tandem_scenarios::sim::{BodyRef, BoxSpec, PayloadSpec, RobotSpec, Simulator, WorldSpec};

fn stand_joints() -> Vector12 {
    Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3])
}

fn robot(name: &str, initial: Configuration) -> RobotSpec {
    RobotSpec { name: name.into(), model: Arc::new(RobotModel::go2()), initial, payloads: vec![] }
}

fn world(gravity: f64, initial: Configuration) -> WorldSpec {
    WorldSpec {
        dt: 0.001,
        solver_iterations: 4,
        friction: 0.8,
        gravity,
        robots: vec![robot("go2", initial)],
        boxes: vec![],
        rod: None,
    }
}

fn standing() -> Configuration {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 0.29;
    initial
}

/// Joint PD towards the stand at 500 Hz (every second 1 ms step), as `stand.toml` runs it.
fn pd_step(sim: &mut MujocoSim, robot: usize, step: usize, kp: f64) {
    if step.is_multiple_of(2) {
        let state = sim.robot_state(robot);
        let qd = state.velocity.fixed_rows::<12>(6);
        let tau = (stand_joints() - state.config.joints) * kp - qd * 2.0;
        sim.set_joint_torques(robot, &tau);
    }
}

#[test]
fn reports_its_library_version() {
    let sim = MujocoSim::new(&world(9.81, standing())).unwrap();
    assert_eq!(sim.backend(), "mujoco");
    assert_eq!(sim.version(), "mujoco 3.17.0");
}

#[test]
fn the_compiled_world_carries_the_typed_model() {
    let mut spec = world(9.81, standing());
    let payload = 2.5;
    spec.robots[0].payloads.push(PayloadSpec {
        mass: payload,
        position: Vector3::new(0.05, 0.0, 0.08),
        half_extents: Vector3::new(0.1, 0.05, 0.02),
    });
    let sim = MujocoSim::new(&spec).unwrap();
    let model = RobotModel::go2();
    let expected = model.total_mass() + payload;
    assert!((sim.total_mass() - expected).abs() < 1e-9, "{} vs {expected}", sim.total_mass());
    let dynamics = sim.joint_dynamics(0);
    for (j, name) in tandem_shared::robot::JOINT_NAMES.iter().enumerate() {
        let (_, joint) = model.hinges().find(|(_, h)| h.name == *name).unwrap();
        assert_eq!(dynamics[j], (joint.armature, joint.damping, joint.friction_loss), "{name}");
    }
}

#[test]
fn initial_state_is_the_requested_configuration() {
    let joints = Vector12::from_fn(|i, _| [0.2, 0.7, -1.5][i % 3] + 0.01 * i as f64);
    let mut initial = Configuration::from_rpy(Vector3::new(0.1, -0.05, 0.3), joints);
    initial.position = Vector3::new(0.5, -0.2, 1.0);
    let sim = MujocoSim::new(&world(0.0, initial)).unwrap();
    let state = sim.robot_state(0);
    assert!((state.config.joints - joints).amax() < 1e-12, "{}", state.config.joints);
    assert!((state.config.position - initial.position).norm() < 1e-12);
    assert!(state.config.orientation.angle_to(&initial.orientation) < 1e-9);
}

#[test]
fn free_fall_matches_gravity() {
    let mut initial = Configuration::level(stand_joints());
    initial.position.z = 2.0;
    let mut sim = MujocoSim::new(&world(9.81, initial)).unwrap();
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

#[test]
fn reported_velocity_is_the_trunk_origin_velocity_in_the_base_frame() {
    let mut initial = Configuration::from_rpy(Vector3::new(0.2, 0.1, -0.4), stand_joints());
    initial.position.z = 1.0;
    let mut sim = MujocoSim::new(&world(0.0, initial)).unwrap();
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
        // A point fixed on the trunk: its finite-difference velocity is the reported one.
        let local = nalgebra::Point3::new(0.1, -0.2, 0.3);
        let world_point = |s: &tandem_scenarios::sim::RobotState| {
            (s.config.orientation * local.coords) + s.config.position
        };
        let fd_point = (world_point(&after) - world_point(&before)) / dt;
        let reported = sim_point_velocity_at(&mid, local.coords);
        assert!((fd_point - reported).norm() < 1e-2 * reported.norm(), "{fd_point} vs {reported}");
        let pv = sim.point_velocity(BodyRef::Trunk(0), world_point(&after));
        assert!((pv - sim_point_velocity_at(&after, local.coords)).norm() < 1e-9, "{pv}");
    }
}

/// v + ω × r at the trunk point `local` (base frame), from a reported state.
fn sim_point_velocity_at(
    state: &tandem_scenarios::sim::RobotState,
    local: Vector3<f64>,
) -> Vector3<f64> {
    let r = state.config.orientation * local;
    state.world_linear_velocity() + state.world_angular_velocity().cross(&r)
}

#[test]
fn joint_torques_are_clamped_to_the_model_limits() {
    let mut sim = MujocoSim::new(&world(0.0, standing())).unwrap();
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

#[test]
fn a_pd_stand_stays_up_ten_seconds_on_its_weight() {
    let mut sim = MujocoSim::new(&world(9.81, standing())).unwrap();
    let mut forces = Vec::new();
    for step in 0..10_000 {
        pd_step(&mut sim, 0, step, 60.0);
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
    for f in contacts.force {
        assert!(f.z > 0.0 && f.xy().norm() < 1e-6 * f.z.max(1.0), "normal and upwards: {f}");
    }
    // The four normal forces carry the robot's weight.
    let mean = forces.iter().sum::<f64>() / forces.len() as f64;
    let weight = Quadruped::go2().total_mass() * 9.81;
    assert!((mean - weight).abs() < 0.01 * weight, "{mean} vs {weight}");
}

#[test]
fn a_payload_adds_its_weight_to_the_feet() {
    let mut spec = world(9.81, standing());
    let payload = 5.0;
    spec.robots[0].payloads.push(PayloadSpec {
        mass: payload,
        position: Vector3::new(0.0, 0.0, 0.08),
        half_extents: Vector3::new(0.1, 0.05, 0.02),
    });
    let mut sim = MujocoSim::new(&spec).unwrap();
    let mut forces = Vec::new();
    for step in 0..3000 {
        pd_step(&mut sim, 0, step, 80.0);
        sim.step().unwrap();
        if step > 2000 {
            forces.push(sim.foot_contacts(0).force.iter().map(|f| f.z).sum::<f64>());
        }
    }
    let mean = forces.iter().sum::<f64>() / forces.len() as f64;
    let weight = (Quadruped::go2().total_mass() + payload) * 9.81;
    assert!((mean - weight).abs() < 0.01 * weight, "{mean} vs {weight}");
}

#[test]
fn rays_hit_a_box_and_the_ground_and_miss_into_the_void() {
    let mut spec = world(9.81, standing());
    spec.boxes.push(BoxSpec {
        position: Vector3::new(2.0, 0.0, 0.5),
        yaw: 0.0,
        half_extents: Vector3::new(0.25, 1.0, 0.5),
    });
    let mut sim = MujocoSim::new(&spec).unwrap();
    sim.step().unwrap();
    let mut hits = Vec::new();
    // From inside the trunk: its own geoms are not seen.
    let origin = sim.robot_state(0).config.position;
    sim.cast_rays(origin, &[Vector3::x(), Vector3::z(), -Vector3::z()], 10.0, &mut hits);
    assert!((hits[0] - (1.75 - origin.x)).abs() < 1e-9, "box face at x = 1.75: {}", hits[0]);
    assert!(hits[1].is_infinite(), "nothing above: {}", hits[1]);
    // Downwards the legs are in the way or the ground is: no farther than the ground.
    assert!(hits[2] <= origin.z + 1e-9, "{}", hits[2]);
    let free = Vector3::new(0.5, 1.5, 0.5);
    sim.cast_rays(free, &[-Vector3::z(), Vector3::x()], 10.0, &mut hits);
    assert!((hits[0] - 0.5).abs() < 1e-9, "the ground: {}", hits[0]);
    assert!(hits[1].is_infinite(), "the box ends at y = 1: {}", hits[1]);
    sim.cast_rays(free, &[-Vector3::z()], 0.4, &mut hits);
    assert!(hits[0].is_infinite(), "beyond the range: {}", hits[0]);
}

/// Two standing Go2s 1.2 m apart, joined by a level 1 m rod of `mass` between the tops of
/// their trunks.
fn rod_pair(mass: f64) -> MujocoSim {
    let a = standing();
    let mut b = a;
    b.position.x = common::ROD_PAIR_SPACING_M;
    let mut spec = world(9.81, a);
    spec.robots.push(robot("leader", b));
    spec.rod = Some(common::level_rod(mass));
    MujocoSim::new(&spec).unwrap()
}

#[test]
fn two_robots_joined_by_a_rod_stay_joined() {
    let mut sim = rod_pair(1.0);
    let gaps = sim.rod_joint_gaps();
    assert!(gaps.len() == 2 && gaps.iter().all(|g| *g < 1e-9), "built closed: {gaps:?}");
    let mut worst: f64 = 0.0;
    let mut settled_x = 0.0;
    for step in 0..3000 {
        for r in 0..2 {
            pd_step(&mut sim, r, step, 60.0);
        }
        if step == 1000 {
            settled_x = sim.robot_state(0).config.position.x;
        }
        // The leader is pulled forward with 40 N after 1 s.
        if step > 1000 {
            let p = sim.body_pose(BodyRef::Trunk(1)).translation.vector;
            sim.add_force(BodyRef::Trunk(1), Vector3::new(40.0, 0.0, 0.0), p);
        }
        sim.step().unwrap();
        worst = sim.rod_joint_gaps().into_iter().fold(worst, f64::max);
    }
    assert!(worst < 1e-3, "gap {worst}");
    // The pull reached the follower through the rod: it leans forward on its feet.
    let moved = sim.robot_state(0).config.position.x - settled_x;
    assert!(moved > 0.01, "the follower moved {moved} m");
}

/// A 2 kg rod hanging level between two standing robots, as in the rapier backend's test: by
/// symmetry each mount carries half its weight, so the force on the mount robot points down
/// with half the weight; a pull on the far robot comes through the rod as a pull on the mount.
#[test]
fn the_rod_mount_force_carries_half_a_level_rods_weight() {
    let mass = 2.0;
    let mut sim = rod_pair(mass);
    let (mut still, mut pulled) = (Vector3::zeros(), Vector3::zeros());
    for step in 0..4000 {
        for r in 0..2 {
            pd_step(&mut sim, r, step, 60.0);
        }
        if step >= 2000 {
            let p = sim.body_pose(BodyRef::Trunk(1)).translation.vector;
            sim.add_force(BodyRef::Trunk(1), Vector3::new(30.0, 0.0, 0.0), p);
        }
        sim.step().unwrap();
        let force = sim.rod_mount_force().unwrap();
        if (1000..2000).contains(&step) {
            still += force / 1000.0;
        } else if step >= 3000 {
            pulled += force / 1000.0;
        }
    }
    eprintln!("mount force: still {still:?}, pulled {pulled:?}");
    let half_weight = 0.5 * mass * 9.81;
    assert!((still.z + half_weight).abs() < 0.05 * half_weight, "{still}");
    // Horizontally only what the two PD stances press on each other.
    assert!(still.xy().norm() < 0.3 * half_weight, "{still}");
    assert!(pulled.x > 5.0, "the pull reaches the mount: {pulled}");
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-mujoco-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn run_case(case: &str, backend: Backend) -> runner::Summary {
    let scenario = Scenario::from_file(&catalog::cases_dir().join(format!("{case}.toml"))).unwrap();
    let name = format!("{case}-{backend:?}");
    let options = RunOptions {
        backend,
        seed: None,
        out_dir: out_dir(&name),
        progress: false,
        distributed: None,
    };
    runner::run(&scenario, &options).unwrap()
}

#[test]
fn both_backends_stand_at_the_same_height() {
    let mujoco = run_case("stand", Backend::Mujoco);
    let rapier = run_case("stand", Backend::Rapier);
    assert_eq!(mujoco.backend, "mujoco");
    assert!(mujoco.passed && rapier.passed, "{:?}\n{:?}", mujoco.criteria, rapier.criteria);
    let h_mujoco = mujoco.metrics["base_height_mean_m"].unwrap();
    let h_rapier = rapier.metrics["base_height_mean_m"].unwrap();
    eprintln!("base_height_mean_m: mujoco {h_mujoco:.4}, rapier {h_rapier:.4}");
    assert!((h_mujoco - h_rapier).abs() < 0.01, "mujoco {h_mujoco} vs rapier {h_rapier}");
}

#[test]
fn the_rod_held_by_a_hand_stays_joined() {
    let summary = run_case("rod-hand", Backend::Mujoco);
    let gap = summary.metrics["rod_joint_gap_max_m"].unwrap();
    eprintln!("rod_joint_gap_max_m on mujoco: {gap:.6}");
    assert!(gap < 1e-3, "gap {gap}");
    assert!(summary.passed, "{:?}", summary.criteria);
    assert!(summary.metrics["hand_force_max_n"].unwrap() > 1.0, "the hand works");
}

/// Single pendulums in hand-written MJCF, against the closed forms of MuJoCo's joint dynamics:
/// joint inertia J = I_pivot + armature, damping torque −b q̇, dry friction that holds the joint
/// until the torque exceeds the friction loss. The hinge and the solver options are written by
/// the backend's own functions, so these are the dynamics a Go2 joint gets.
mod pendulum {
    use super::*;

    const MASS: f64 = 1.5;
    const LENGTH: f64 = 0.3;
    const INERTIA_COM: f64 = 0.002;
    const DT: f64 = 0.001;

    fn pendulum(gravity: f64, armature: f64, damping: f64, friction: f64) -> MujocoSim {
        let joint = Joint {
            name: "hinge".into(),
            axis: Unit::new_normalize(Vector3::y()),
            range: (-100.0, 100.0),
            velocity_limit: 30.0,
            torque_limit: 10.0,
            armature,
            damping,
            friction_loss: friction,
        };
        let xml = format!(
            r#"<mujoco>
  <compiler angle="radian"/>
  {}
  <worldbody>
    <body name="link" pos="0 0 2">
      {}
      <inertial pos="0 0 {}" mass="{MASS}" diaginertia="{INERTIA_COM} {INERTIA_COM} {INERTIA_COM}"/>
    </body>
  </worldbody>
</mujoco>"#,
            tandem_scenarios::mjcf_world::option_xml(DT, gravity),
            tandem_scenarios::mjcf_world::joint_xml("hinge", &joint),
            -LENGTH
        );
        MujocoSim::from_xml_for_tests(&xml).unwrap()
    }

    fn pivot_inertia() -> f64 {
        INERTIA_COM + MASS * LENGTH * LENGTH
    }

    fn angle(p: &MujocoSim) -> f64 {
        p.joint_state("hinge").0
    }

    fn rate(p: &MujocoSim) -> f64 {
        p.joint_state("hinge").1
    }

    fn run(p: &mut MujocoSim, steps: usize) {
        for _ in 0..steps {
            p.step().unwrap();
        }
    }

    /// Period of small oscillations from upward zero crossings of the angle.
    fn period(armature: f64) -> f64 {
        let mut p = pendulum(9.81, armature, 0.0, 0.0);
        p.set_joint_state("hinge", 0.05, 0.0);
        let mut crossings = Vec::new();
        let mut previous = angle(&p);
        for k in 0..6000 {
            p.step().unwrap();
            let a = angle(&p);
            if previous < 0.0 && a >= 0.0 {
                crossings.push(k as f64 * DT + DT * previous / (previous - a));
            }
            previous = a;
        }
        (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
    }

    #[test]
    fn armature_adds_to_the_joint_inertia() {
        for armature in [0.0, 0.01, 0.05] {
            let expected = 2.0
                * std::f64::consts::PI
                * ((pivot_inertia() + armature) / (MASS * 9.81 * LENGTH)).sqrt();
            let measured = period(armature);
            assert!(
                (measured - expected).abs() < 0.005 * expected,
                "armature {armature}: {measured} vs {expected}"
            );
        }
    }

    #[test]
    fn damping_decays_the_rate_exponentially() {
        let (armature, damping) = (0.01, 0.05);
        let inertia = pivot_inertia() + armature;
        let mut p = pendulum(0.0, armature, damping, 0.0);
        p.set_joint_state("hinge", 0.0, 3.0);
        run(&mut p, 1000);
        let expected = 3.0 * (-damping / inertia * p.time()).exp();
        let r = rate(&p);
        assert!((r - expected).abs() < 0.01 * expected, "{r} vs {expected}");
    }

    #[test]
    fn friction_loss_brakes_at_a_constant_torque_and_holds() {
        let (armature, friction) = (0.01, 0.2);
        let inertia = pivot_inertia() + armature;
        let mut p = pendulum(0.0, armature, 0.0, friction);
        p.set_joint_state("hinge", 0.0, 2.0);
        run(&mut p, 500);
        // Coulomb friction: q̇ = q̇0 − (f / J) t until it stops.
        let expected = 2.0 - friction / inertia * 0.5;
        let r = rate(&p);
        assert!((r - expected).abs() < 0.02 * 2.0, "{r} vs {expected}");
        run(&mut p, 2000);
        assert!(rate(&p).abs() < 1e-6, "it stops and stays: {}", rate(&p));
        // From rest, a torque below the friction loss does not move it; one above accelerates
        // it at (τ − f) / J.
        let start = angle(&p);
        p.set_joint_force("hinge", 0.8 * friction);
        run(&mut p, 500);
        assert!((angle(&p) - start).abs() < 1e-6, "held by friction: {}", angle(&p) - start);
        p.set_joint_force("hinge", 2.0 * friction);
        run(&mut p, 500);
        let expected = friction / inertia * 0.5;
        assert!((rate(&p) - expected).abs() < 0.03 * expected, "{} vs {expected}", rate(&p));
    }
}
