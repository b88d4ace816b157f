//! The MuJoCo backend's world file, checked without libmujoco: the MJCF is well-formed XML and
//! carries the typed model (every hinge's range and dynamics, the motors' limits, the trunk's
//! inertial with the payloads folded in by the parallel-axis theorem), the scenario's friction
//! on the feet, one collision bit per robot, and the rod with its constraints; bad worlds are
//! refused with the reason. (The compiled world is checked against MuJoCo itself in
//! `mujoco_backend.rs`, feature `mujoco`.)

use nalgebra::{Matrix3, Vector3};
use std::sync::Arc;
use tandem_follower::model::RobotModel;
use tandem_follower::{Configuration, Vector12};
use tandem_scenarios::mjcf_world::{MAX_ROBOTS, world_mjcf};
use tandem_scenarios::sim::{PayloadSpec, RobotSpec, RodEnd, RodSpec, WorldSpec};
use tandem_shared::robot::JOINT_NAMES;

fn robot(name: &str, x: f64) -> RobotSpec {
    let mut initial = Configuration::level(Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]));
    initial.position = Vector3::new(x, 0.0, 0.3);
    RobotSpec { name: name.into(), model: Arc::new(RobotModel::go2()), initial, payloads: vec![] }
}

fn world(robots: Vec<RobotSpec>) -> WorldSpec {
    WorldSpec {
        dt: 0.002,
        solver_iterations: 4,
        friction: 0.7,
        gravity: 9.81,
        robots,
        boxes: vec![],
        rod: None,
    }
}

fn numbers(text: &str) -> Vec<f64> {
    text.split_whitespace().map(|t| t.parse().unwrap()).collect()
}

fn parse(xml: &str) -> roxmltree::Document<'_> {
    roxmltree::Document::parse(xml).expect("the world is well-formed XML")
}

fn named<'a>(doc: &'a roxmltree::Document<'a>, tag: &str, name: &str) -> roxmltree::Node<'a, 'a> {
    doc.descendants()
        .find(|n| n.has_tag_name(tag) && n.attribute("name") == Some(name))
        .unwrap_or_else(|| panic!("no <{tag} name=\"{name}\">"))
}

#[test]
fn every_hinge_and_motor_carries_the_typed_model() {
    let spec = world(vec![robot("a", 0.0), robot("b", 1.0)]);
    let xml = world_mjcf(&spec).unwrap();
    let doc = parse(&xml);
    let option = doc.descendants().find(|n| n.has_tag_name("option")).unwrap();
    assert_eq!(option.attribute("timestep"), Some("0.002"));
    assert_eq!(numbers(option.attribute("gravity").unwrap()), [0.0, 0.0, -9.81]);
    let model = RobotModel::go2();
    for r in 0..2 {
        assert_eq!(
            named(&doc, "freejoint", &format!("r{r}/root")).parent().unwrap().attribute("name"),
            Some(format!("r{r}/base").as_str())
        );
        for name in JOINT_NAMES {
            let (_, joint) = model.hinges().find(|(_, j)| j.name == name).unwrap();
            let hinge = named(&doc, "joint", &format!("r{r}/{name}"));
            assert_eq!(numbers(hinge.attribute("range").unwrap()), [joint.range.0, joint.range.1]);
            assert_eq!(numbers(hinge.attribute("damping").unwrap()), [joint.damping]);
            assert_eq!(numbers(hinge.attribute("armature").unwrap()), [joint.armature]);
            assert_eq!(numbers(hinge.attribute("frictionloss").unwrap()), [joint.friction_loss]);
            let motor = named(&doc, "motor", &format!("r{r}/{name}"));
            assert_eq!(motor.attribute("joint"), hinge.attribute("name"));
            let range = numbers(motor.attribute("ctrlrange").unwrap());
            assert_eq!(range, [-joint.torque_limit, joint.torque_limit]);
        }
    }
    let hinges = doc.descendants().filter(|n| n.has_tag_name("joint")).count();
    assert_eq!(hinges, 2 * JOINT_NAMES.len());
}

#[test]
fn feet_and_floor_take_the_scenario_friction_and_robots_collide_only_with_others() {
    let spec = world(vec![robot("a", 0.0), robot("b", 1.0), robot("c", 2.0)]);
    let xml = world_mjcf(&spec).unwrap();
    let doc = parse(&xml);
    let floor = named(&doc, "geom", "floor");
    assert_eq!(numbers(floor.attribute("friction").unwrap())[0], 0.7);
    for r in 0..3 {
        for leg in ["FL", "FR", "RL", "RR"] {
            let foot = named(&doc, "geom", &format!("r{r}/{leg}_foot"));
            assert_eq!(numbers(foot.attribute("friction").unwrap())[0], 0.7);
            assert_eq!(foot.attribute("condim"), Some("3"));
        }
    }
    // MuJoCo collides two geoms when one's contype meets the other's conaffinity.
    let bits = |r: usize| {
        let g = named(&doc, "geom", &format!("r{r}/FL_foot"));
        let get = |a: &str| g.attribute(a).unwrap().parse::<u32>().unwrap();
        (get("contype"), get("conaffinity"))
    };
    let floor_type: u32 = floor.attribute("contype").unwrap().parse().unwrap();
    for a in 0..3 {
        let (own, affinity) = bits(a);
        assert_ne!(affinity & floor_type, 0, "robot {a} stands on the floor");
        assert_eq!(own & affinity, 0, "robot {a} does not collide with itself");
        for b in (0..3).filter(|&b| b != a) {
            assert_ne!(own & bits(b).1, 0, "robot {a} collides with robot {b}");
        }
    }
}

#[test]
fn payloads_fold_into_the_trunk_inertial_by_the_parallel_axis_theorem() {
    let mut carrier = robot("a", 0.0);
    let payload = PayloadSpec {
        mass: 5.0,
        position: Vector3::new(0.1, 0.0, 0.08),
        half_extents: Vector3::new(0.1, 0.05, 0.02),
    };
    carrier.payloads.push(payload);
    let xml = world_mjcf(&world(vec![carrier])).unwrap();
    let doc = parse(&xml);
    let trunk = named(&doc, "body", "r0/base");
    let inertial = trunk.children().find(|n| n.has_tag_name("inertial")).unwrap();
    let model = RobotModel::go2();
    let own = model.bodies[0].inertial;
    let mass = numbers(inertial.attribute("mass").unwrap())[0];
    assert!((mass - (own.mass + payload.mass)).abs() < 1e-12, "{mass}");
    let com = Vector3::from_vec(numbers(inertial.attribute("pos").unwrap()));
    let expected_com = (own.com * own.mass + payload.position * payload.mass) / mass;
    assert!((com - expected_com).norm() < 1e-12, "{com}");
    // The inertia about the new COM: each part's own plus m (|d|² I − d dᵀ).
    let shift = |m: f64, d: Vector3<f64>| (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * m;
    let h = payload.half_extents;
    let k = payload.mass / 3.0;
    let box_inertia = Matrix3::from_diagonal(&Vector3::new(
        k * (h.y * h.y + h.z * h.z),
        k * (h.x * h.x + h.z * h.z),
        k * (h.x * h.x + h.y * h.y),
    ));
    let expected = own.inertia
        + shift(own.mass, own.com - expected_com)
        + box_inertia
        + shift(payload.mass, payload.position - expected_com);
    let full = numbers(inertial.attribute("fullinertia").unwrap());
    let written = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    for (value, (i, j)) in full.iter().zip(written) {
        assert!(
            (value - expected[(i, j)]).abs() < 1e-12,
            "I[{i}{j}] {value} vs {}",
            expected[(i, j)]
        );
    }
    // The payload is a collision box on the trunk, too.
    assert!(trunk.children().any(|n| n.attribute("name") == Some("r0/payload0")));
}

#[test]
fn a_rod_between_two_robots_is_a_free_body_tied_to_both_mounts() {
    let mut spec = world(vec![robot("a", 0.0), robot("b", 1.0)]);
    spec.rod = Some(RodSpec {
        robot: 0,
        mount: Vector3::new(0.2, 0.0, 0.1),
        direction: Vector3::x(),
        length: 0.6,
        radius: 0.02,
        mass: 1.2,
        end: RodEnd::Robot { robot: 1, mount: Vector3::new(-0.2, 0.0, 0.1) },
    });
    let xml = world_mjcf(&spec).unwrap();
    let doc = parse(&xml);
    let rod = named(&doc, "body", "rod");
    assert!(rod.children().any(|n| n.has_tag_name("freejoint")));
    let inertial = rod.children().find(|n| n.has_tag_name("inertial")).unwrap();
    let diag = numbers(inertial.attribute("diaginertia").unwrap());
    // A slender uniform rod: m L² / 12 about its transverse axes.
    assert!((diag[0] - 1.2 * 0.36 / 12.0).abs() < 1e-12, "{diag:?}");
    // Its centre is half its length along the direction from the first mount.
    let centre = numbers(rod.attribute("pos").unwrap());
    assert!((centre[0] - (0.2 + 0.3)).abs() < 1e-12 && (centre[2] - 0.4).abs() < 1e-12);
    for (joint, site) in [("rod/joint0", "r0/rod_mount"), ("rod/joint1", "r1/rod_end_mount")] {
        let connect = named(&doc, "connect", joint);
        assert_eq!(connect.attribute("site2"), Some(site));
        named(&doc, "site", site);
        // 2·dt, MuJoCo's stiffest stable time constant.
        assert_eq!(numbers(connect.attribute("solref").unwrap()), [0.004, 1.0]);
    }
}

#[test]
fn bad_worlds_are_refused_with_the_reason() {
    let refused = |spec: WorldSpec| world_mjcf(&spec).unwrap_err().to_string();
    let mut fast = world(vec![robot("a", 0.0)]);
    fast.dt = 0.02;
    assert!(refused(fast).contains("time step"));
    let mut slippery = world(vec![robot("a", 0.0)]);
    slippery.friction = f64::NAN;
    assert!(refused(slippery).contains("friction"));
    let crowd = world((0..=MAX_ROBOTS).map(|i| robot("r", i as f64)).collect());
    assert!(refused(crowd).contains("at most"));
    let mut alone = world(vec![robot("a", 0.0)]);
    alone.rod = Some(RodSpec {
        robot: 0,
        mount: Vector3::zeros(),
        direction: Vector3::x(),
        length: 0.5,
        radius: 0.02,
        mass: 1.0,
        end: RodEnd::Robot { robot: 0, mount: Vector3::zeros() },
    });
    assert!(refused(alone).contains("to itself"));
}
