//! The Go2 description and its parser: the figures of the menagerie model (docs/conventions.md,
//! The Go2 model) come through, and every kind of bad file is rejected with an error that names
//! the element.

use nalgebra::{Matrix3, Vector3};
use tandem_follower::Quadruped;
use tandem_follower::model::mjcf::{ModelError, parse};
use tandem_follower::model::{BodyJoint, GO2_MJCF, RobotModel, Shape};
use tandem_shared::robot::JOINT_NAMES;

#[test]
// The figures are the data sheet's, written as it writes them (1.0472, not π/3).
#[allow(clippy::approx_constant)]
fn go2_carries_the_menagerie_figures() {
    let model = RobotModel::go2();
    assert_eq!(model.name, "go2");
    assert_eq!(model.gravity, Vector3::new(0.0, 0.0, -9.81));
    assert_eq!(model.bodies.len(), 13);
    assert!((model.total_mass() - 15.206).abs() < 5e-4);
    let names: Vec<&str> = model.hinges().map(|(_, j)| j.name.as_str()).collect();
    assert_eq!(names, JOINT_NAMES);
    for (_, joint) in model.hinges() {
        let (lower, upper, velocity, torque) =
            match (joint.name.split('_').next().unwrap(), &joint.name) {
                (_, n) if n.ends_with("hip_joint") => (-1.0472, 1.0472, 30.1, 23.7),
                ("FL" | "FR", n) if n.ends_with("thigh_joint") => (-1.5708, 3.4907, 30.1, 23.7),
                (_, n) if n.ends_with("thigh_joint") => (-0.5236, 4.5379, 30.1, 23.7),
                _ => (-2.7227, -0.83776, 15.70, 45.43),
            };
        assert_eq!(joint.range, (lower, upper), "{}", joint.name);
        assert_eq!(
            (joint.velocity_limit, joint.torque_limit),
            (velocity, torque),
            "{}",
            joint.name
        );
        assert_eq!((joint.armature, joint.damping, joint.friction_loss), (0.01, 2.0, 0.2));
        let expected_axis =
            if joint.name.ends_with("hip_joint") { Vector3::x() } else { Vector3::y() };
        assert_eq!(joint.axis.into_inner(), expected_axis);
    }
    // The trunk's full inertia tensor from its principal axes equals the URDF's
    // (docs/conventions.md, The Go2 model).
    let base = &model.bodies[0].inertial;
    let urdf = Matrix3::new(
        0.02448, 1.2166e-4, 1.4849e-3, 1.2166e-4, 0.098077, -3.12e-5, 1.4849e-3, -3.12e-5, 0.107,
    );
    assert!((base.inertia - urdf).amax() < 2e-6, "{}", base.inertia);
    // The lumped calf's full tensor, computed from the menagerie's principal axes.
    let calf = &model.bodies[model.body_index("FL_calf").unwrap()].inertial;
    let expected = Matrix3::new(
        1.46354e-3, 2.175e-7, 5.967e-6, 2.175e-7, 1.48999e-3, 1.2248e-5, 5.967e-6, 1.2248e-5,
        5.32693e-5,
    );
    assert!((calf.inertia - expected).amax() < 1e-8, "{}", calf.inertia);
    // Sensors at the URDF's imu and radar frames.
    let (imu_body, imu) = model.site("imu").unwrap();
    assert_eq!((imu_body, imu.position), (0, Vector3::new(-0.02557, 0.0, 0.04232)));
    let (_, lidar) = model.site("lidar").unwrap();
    assert_eq!(lidar.position, Vector3::new(0.28945, 0.0, -0.046825));
    let urdf_rotation = nalgebra::Rotation3::from_euler_angles(0.0, 2.8782, 0.0);
    let off = (lidar.orientation.to_rotation_matrix().matrix() - urdf_rotation.matrix()).amax();
    assert!(off < 1e-9, "LiDAR mounting off by {off}");
    // Feet: 0.022 m spheres at (−0.002, 0, −0.213) on the calves, the menagerie's soft contact.
    for leg in ["FL", "FR", "RL", "RR"] {
        let calf = &model.bodies[model.body_index(&format!("{leg}_calf")).unwrap()];
        let foot = calf.geoms.iter().find(|g| g.name == format!("{leg}_foot")).unwrap();
        assert_eq!(foot.shape, Shape::Sphere { radius: 0.022 });
        assert_eq!(foot.position, Vector3::new(-0.002, 0.0, -0.213));
        assert_eq!(foot.contact.friction, [0.8, 0.02, 0.01]);
        assert_eq!((foot.contact.condim, foot.contact.priority), (6, 1));
        assert_eq!(foot.contact.solimp, Some([0.015, 1.0, 0.022, 0.5, 2.0]));
        assert!(matches!(calf.joint, BodyJoint::Hinge(_)));
    }
    let trunk = model.bodies[0].geoms.iter().find(|g| g.name == "trunk").unwrap();
    assert_eq!(trunk.shape, Shape::Box { half_extents: Vector3::new(0.1881, 0.04675, 0.057) });
    let stand = model.keyframe("stand").unwrap();
    assert_eq!(stand.qpos.len(), 19);
    assert_eq!(&stand.qpos[7..10], &[0.0, 0.9, -1.8]);
}

#[test]
fn quadruped_view_agrees_with_the_typed_model() {
    let model = RobotModel::go2();
    let quad = Quadruped::from_model(&model).unwrap();
    assert!((quad.total_mass() - model.total_mass()).abs() < 1e-12);
    assert_eq!(quad.foot_radius, 0.022);
    assert_eq!(quad.gravity, 9.81);
}

/// Parses the Go2 file with one edit applied; the edit must apply.
fn edited(from: &str, to: &str) -> Result<RobotModel, ModelError> {
    assert!(GO2_MJCF.contains(from), "edit target not found: {from}");
    parse(&GO2_MJCF.replacen(from, to, 1), "edited.xml")
}

/// The error message of an edited file that must fail.
fn rejection(from: &str, to: &str) -> String {
    match edited(from, to) {
        Ok(_) => panic!("accepted an invalid file ({from} → {to})"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_files_are_rejected_with_the_element_and_the_problem() {
    let cases = [
        // (edit from, edit to, words the message must contain)
        (
            r#"<joint name="FL_hip_joint" class="abduction"/>"#,
            r#"<joint name="FL_hip_joint" class="abduction" stiffness="3"/>"#,
            vec![r#"<joint name="FL_hip_joint">"#, "unsupported attribute 'stiffness'"],
        ),
        (
            r#"<inertial mass="0.678" pos="-0.0054 0.00194"#,
            r#"<inertial mass="heavy" pos="-0.0054 0.00194"#,
            vec!["<inertial>", "mass: 'heavy' is not a finite number"],
        ),
        (
            r#"<joint name="FR_calf_joint" class="knee"/>"#,
            r#"<joint name="FR_calf_joint" class="kneee"/>"#,
            vec![r#"<joint name="FR_calf_joint">"#, "unknown default class 'kneee'"],
        ),
        (
            r#"size="0.1881 0.04675 0.057""#,
            r#"size="0.1881 0.04675""#,
            vec![r#"<geom name="trunk">"#, "size needs 3 number(s), got 2"],
        ),
        (
            r#"<geom name="head_lower" type="sphere""#,
            r#"<geom name="head_lower" type="mesh""#,
            vec!["geom type 'mesh' is not supported"],
        ),
        (
            r#"<numeric name="velocity_limit/RR_calf_joint" data="15.70"/>"#,
            "",
            vec!["joint 'RR_calf_joint' has no velocity limit"],
        ),
        (
            r#"<motor name="RL_thigh" joint="RL_thigh_joint" class="rear_thigh"/>"#,
            "",
            vec!["joint 'RL_thigh_joint' has no <motor>"],
        ),
        (
            r#"<motor ctrlrange="-45.43 45.43"/>"#,
            r#"<motor ctrlrange="-45.43 40"/>"#,
            vec!["ctrlrange must be symmetric"],
        ),
        (
            r#"<motor name="FL_hip" joint="FL_hip_joint""#,
            r#"<motor name="FL_hip" joint="FL_hips_joint""#,
            vec![r#"<motor name="FL_hip">"#, "no hinge joint named 'FL_hips_joint'"],
        ),
        (
            r#"<joint range="-2.7227 -0.83776"/>"#,
            r#"<joint range="-0.83776 -2.7227"/>"#,
            vec!["range lower bound -0.83776 is not below upper bound -2.7227"],
        ),
        (
            r#"diaginertia="0.107027 0.0980771 0.0244531""#,
            r#"diaginertia="0.107027 0.0980771 -0.0244531""#,
            vec!["not positive definite"],
        ),
        (
            r#"<freejoint name="root"/>"#,
            "",
            vec![r#"<body name="base">"#, "the root body needs a <freejoint>"],
        ),
        (
            r#"<compiler angle="radian""#,
            r#"<compiler angle="degree""#,
            vec!["angle=\"radian\" is required"],
        ),
        (
            r#"0 0.9 -1.8  0 0.9 -1.8"/>"#,
            r#"0 0.9 -1.8"/>"#,
            vec!["<key name=\"stand\">", "qpos has 16 numbers, the model needs 19"],
        ),
        ("<keyframe>", "<asset/>\n  <keyframe>", vec!["unsupported element <asset>"]),
        (
            r#"<body name="FR_calf" pos="0 0 -0.213">"#,
            r#"<body name="FL_calf" pos="0 0 -0.213">"#,
            vec!["body name 'FL_calf' is used twice"],
        ),
        ("</worldbody>", "</worldbody2>", vec!["not well-formed XML"]),
    ];
    for (from, to, words) in cases {
        let message = rejection(from, to);
        for word in words {
            assert!(message.contains(word), "expected '{word}' in: {message}");
        }
        assert!(message.starts_with("edited.xml"), "the message names the file: {message}");
    }
}

#[test]
fn errors_point_at_the_line_of_the_element() {
    let from = r#"<joint name="RL_hip_joint" class="abduction"/>"#;
    let line = GO2_MJCF.lines().position(|l| l.contains(from)).unwrap() + 1;
    let message = rejection(from, r#"<joint name="RL_hip_joint" class="abduction" axis="0 0 0"/>"#);
    assert!(message.starts_with(&format!("edited.xml:{line}:")), "{message}");
    assert!(message.contains("axis has zero length"), "{message}");
}

#[test]
fn a_renamed_leg_is_not_a_quadruped() {
    let model = edited(
        r#"<body name="RR_thigh" pos="0 -0.0955 0">"#,
        r#"<body name="RR_femur" pos="0 -0.0955 0">"#,
    )
    .expect("still valid MJCF");
    let err = Quadruped::from_model(&model).unwrap_err().to_string();
    assert!(err.contains("no body named 'RR_thigh'"), "{err}");
}

#[test]
fn an_unreadable_file_names_its_path() {
    let err = RobotModel::from_file(std::path::Path::new("/nonexistent/robot.xml")).unwrap_err();
    assert!(err.to_string().starts_with("cannot read model file /nonexistent/robot.xml"), "{err}");
}
