//! The MuJoCo backend: the conformance suite every backend passes (closed forms: free fall,
//! velocity conventions, torque limits, a PD stand on its weight, payloads, rays), and its own
//! checks (pendulums for armature, damping and friction loss, normal contact forces, a level
//! rod's weight on its mounts), and against the rapier backend on the shipped scenarios.
#![cfg(feature = "mujoco")]

mod common;

use common::conformance::{pd_step, standing, world};
use nalgebra::{Unit, Vector3};
use std::path::PathBuf;
use tandem_follower::model::{Joint, RobotModel};
use tandem_scenarios::catalog;
use tandem_scenarios::mujoco_backend::MujocoSim;
use tandem_scenarios::runner::{self, Backend, RunOptions};
use tandem_scenarios::scenario::Scenario;
use tandem_scenarios::sim::{BodyRef, PayloadSpec, RobotSpec, Simulator, WorldSpec};

common::conformance::conformance_suite!(super::mujoco);

fn mujoco(spec: &WorldSpec) -> Box<dyn Simulator> {
    Box::new(MujocoSim::new(spec).unwrap())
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
fn rays_from_inside_the_trunk_do_not_see_it() {
    let mut sim = MujocoSim::new(&world(9.81, standing())).unwrap();
    sim.step().unwrap();
    let mut hits = Vec::new();
    let origin = sim.robot_state(0).config.position;
    sim.cast_rays(origin, &[Vector3::x(), Vector3::z(), -Vector3::z()], 10.0, &mut hits);
    assert!(hits[0].is_infinite() && hits[1].is_infinite(), "its own geoms unseen: {hits:?}");
    // Downwards the legs are in the way or the ground is: no farther than the ground.
    assert!(hits[2] <= origin.z + 1e-9, "{}", hits[2]);
}

#[test]
fn a_pd_stands_contact_forces_are_normal() {
    // MuJoCo's feet are frictional spheres on a plane: at rest the reaction is purely normal.
    let sim = common::conformance::a_pd_stand_stays_up_ten_seconds_on_its_weight(mujoco);
    for f in sim.foot_contacts(0).force {
        assert!(f.z > 0.0 && f.xy().norm() < 1e-6 * f.z.max(1.0), "normal and upwards: {f}");
    }
}

/// Two standing Go2s 1.2 m apart, joined by a level 1 m rod of `mass` between the tops of
/// their trunks.
fn rod_pair(mass: f64) -> MujocoSim {
    let a = standing();
    let mut b = a;
    b.position.x = common::ROD_PAIR_SPACING_M;
    let mut spec = world(9.81, a);
    spec.robots.push(RobotSpec { name: "leader".into(), initial: b, ..spec.robots[0].clone() });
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

fn run_case(case: &str, backend: Backend) -> tandem_scenarios::summary::Summary {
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

/// The feet carry the walking robot's weight on MuJoCo too: the mean normal force sum, from
/// every physics step, is m g within 1 %.
#[test]
fn the_walking_robots_feet_carry_its_weight() {
    let summary = run_case("walk-forward", Backend::Mujoco);
    let scenario = Scenario::from_file(&catalog::cases_dir().join("walk-forward.toml")).unwrap();
    let weight = scenario.world().robots[0].model.total_mass() * scenario.world().gravity;
    let feet = summary.metrics["foot_force_sum_mean_n"].unwrap();
    eprintln!("foot_force_sum_mean_n on mujoco: {feet:.2} N, m g = {weight:.2} N");
    assert!((feet - weight).abs() < 0.01 * weight, "{feet} N against m g = {weight} N");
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

/// `compare FILE…`: the scenario runs on both backends, and the table puts every metric of
/// either run side by side with its relative difference.
#[test]
fn compare_puts_the_backends_side_by_side() {
    let file = catalog::cases_dir().join("stand.toml");
    let pairs =
        tandem_scenarios::compare::across_backends(&[file], &out_dir("compare-backends")).unwrap();
    assert_eq!(pairs.len(), 1);
    assert_eq!(
        (pairs[0].rapier.backend.as_str(), pairs[0].mujoco.backend.as_str()),
        ("rapier", "mujoco")
    );
    let table = tandem_scenarios::compare::backends_markdown(&pairs);
    for name in pairs[0].rapier.metrics.keys() {
        assert!(table.contains(&format!("| stand | {name} |")), "{name} missing:\n{table}");
    }
    assert!(table.contains("| stand | passed | passed |"), "{table}");
}
