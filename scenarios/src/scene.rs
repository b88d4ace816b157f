//! The run as a picture, in the messages Foxglove's 3D panel draws (ROS 2 types, CDR like every
//! other message): `/tf` (`tf2_msgs/TFMessage`) places each robot's base frame `NAME/base` in
//! `world` from the simulator's ground truth, and `/scene` (`visualization_msgs/MarkerArray`)
//! draws every shape the clearance is measured on (each robot's collision primitives and
//! payloads, the boxes, the person), the rod, and per robot the true external force on its
//! trunk (red: the scripted force, and the rod's on the robot it is mounted on) and the
//! controller's estimate of it (blue) as arrows from the trunk origin, [`FORCE_SCALE_M_PER_N`]
//! metres to the newton, and the nearest obstacle point its CBF sees (yellow: a sphere where
//! the CBF believes it is, seen from the true base, a line to it, and the margin H).
//!
//! Every marker is in the `world` frame, in a namespace per owner (`NAME`, `box`, `person`,
//! `rod`, `NAME/force`) with ids counted from 0, so each sample replaces the last one's.

use crate::clearance::{Owner, PlacedShape};
use crate::geometry::from_glam;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use tandem_follower::process::robot_port::vector3 as vector;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{self as geo, Transform, TransformStamped};
use tandem_shared::msg::std_msgs::{ColorRGBA, Header};
use tandem_shared::msg::tf2_msgs::TFMessage;
use tandem_shared::msg::visualization_msgs::{Marker, MarkerArray};

/// Arrow length per newton of force [m/N].
pub const FORCE_SCALE_M_PER_N: f64 = 0.01;

/// The world frame's name.
pub const WORLD: &str = "world";

const ROBOT: ColorRGBA = ColorRGBA::new(0.55, 0.57, 0.6, 1.0);
const BOX: ColorRGBA = ColorRGBA::new(0.8, 0.6, 0.3, 0.8);
const PERSON: ColorRGBA = ColorRGBA::new(0.3, 0.6, 0.9, 0.6);
const ROD: ColorRGBA = ColorRGBA::new(0.2, 0.2, 0.2, 1.0);
const APPLIED: ColorRGBA = ColorRGBA::new(0.85, 0.15, 0.15, 1.0);
const ESTIMATED: ColorRGBA = ColorRGBA::new(0.15, 0.35, 0.9, 1.0);
const CBF: ColorRGBA = ColorRGBA::new(0.95, 0.75, 0.1, 1.0);

/// A robot's base frame name.
pub fn base_frame(robot: &str) -> String {
    format!("{robot}/base")
}

fn header(t: f64) -> Header {
    Header::new(Time::from_seconds(t), WORLD)
}

fn point(v: &Vector3<f64>) -> geo::Point {
    geo::Point { x: v.x, y: v.y, z: v.z }
}

fn pose(iso: &Isometry3<f64>) -> geo::Pose {
    let q = iso.rotation;
    geo::Pose {
        position: point(&iso.translation.vector),
        orientation: geo::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
    }
}

/// Each robot's base frame in the world at `t`, from its true trunk pose.
pub fn frames(t: f64, robots: &[(&str, Isometry3<f64>)]) -> TFMessage {
    TFMessage {
        transforms: robots
            .iter()
            .map(|(name, trunk)| TransformStamped {
                header: header(t),
                child_frame_id: base_frame(name),
                transform: Transform {
                    translation: vector(&trunk.translation.vector),
                    rotation: pose(trunk).orientation,
                },
            })
            .collect(),
    }
}

/// The marker that draws one placed shape (`None` for a shape a marker cannot draw).
fn shape_marker(placed: &PlacedShape<'_>) -> Option<Marker> {
    let shape = placed.shape;
    // Foxglove's cylinders lie along their z axis; parry's along y.
    let y_to_z = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
    let (marker_type, scale, at) = if let Some(cuboid) = shape.as_cuboid() {
        (Marker::CUBE, from_glam(cuboid.half_extents) * 2.0, placed.pose)
    } else if let Some(ball) = shape.as_ball() {
        (Marker::SPHERE, Vector3::repeat(2.0 * ball.radius), placed.pose)
    } else if let Some(cylinder) = shape.as_cylinder() {
        let d = 2.0 * cylinder.radius;
        (Marker::CYLINDER, Vector3::new(d, d, 2.0 * cylinder.half_height), placed.pose * y_to_z)
    } else if let Some(capsule) = shape.as_capsule() {
        // A cylinder as long as the capsule, end caps included, along its segment.
        let (a, b) = (from_glam(capsule.segment.a), from_glam(capsule.segment.b));
        let axis = b - a;
        let along = UnitQuaternion::rotation_between(&Vector3::z(), &axis)
            .unwrap_or_else(UnitQuaternion::identity);
        let centre = Isometry3::from_parts((0.5 * (a + b)).into(), along);
        let d = 2.0 * capsule.radius;
        (Marker::CYLINDER, Vector3::new(d, d, axis.norm() + d), placed.pose * centre)
    } else {
        return None;
    };
    let color = match placed.owner {
        Owner::Robot(_) => ROBOT,
        Owner::Box => BOX,
        Owner::Person => PERSON,
    };
    Some(Marker { marker_type, pose: pose(&at), scale: vector(&scale), color, ..Marker::default() })
}

/// An arrow from `from` along `force`, [`FORCE_SCALE_M_PER_N`] to the newton.
fn arrow(from: &Vector3<f64>, force: &Vector3<f64>, color: ColorRGBA) -> Marker {
    Marker {
        marker_type: Marker::ARROW,
        points: vec![point(from), point(&(from + force * FORCE_SCALE_M_PER_N))],
        // Shaft diameter, head diameter, head length.
        scale: geo::Vector3 { x: 0.015, y: 0.03, z: 0.04 },
        color,
        pose: pose(&Isometry3::identity()),
        ..Marker::default()
    }
}

/// What one robot adds to the scene besides its shapes.
pub struct RobotForces<'a> {
    /// Its name.
    pub name: &'a str,
    /// Its trunk origin in the world.
    pub origin: Vector3<f64>,
    /// The true external force on its trunk (G) [N].
    pub applied: Vector3<f64>,
    /// Its controller's estimate of the external force (G) [N], when it makes one.
    pub estimated: Option<Vector3<f64>>,
    /// The nearest obstacle its CBF sees, when it sees one: the horizontal offset from the
    /// base to it (G) [m] and the barrier's margin H [m].
    pub obstacle: Option<(Vector3<f64>, f64)>,
}

/// The whole scene at `t`: the placed shapes (robot i's named as `forces[i]`), the rod between
/// its ends with its radius, and each robot's force arrows and CBF view.
pub fn markers<'a>(
    t: f64,
    shapes: impl Iterator<Item = PlacedShape<'a>>,
    rod: Option<(Vector3<f64>, Vector3<f64>, f64)>,
    forces: &[RobotForces<'_>],
) -> MarkerArray {
    let mut markers: Vec<Marker> = Vec::new();
    let mut next_id = std::collections::BTreeMap::<String, i32>::new();
    let mut push = |ns: String, mut marker: Marker| {
        let id = next_id.entry(ns.clone()).or_insert(0);
        marker.header = header(t);
        marker.ns = ns;
        marker.id = *id;
        marker.action = Marker::ADD;
        *id += 1;
        markers.push(marker);
    };
    for placed in shapes {
        let ns = match placed.owner {
            Owner::Robot(i) => forces.get(i).map_or_else(|| format!("robot{i}"), |r| r.name.into()),
            Owner::Box => "box".to_string(),
            Owner::Person => "person".to_string(),
        };
        if let Some(marker) = shape_marker(&placed) {
            push(ns, marker);
        }
    }
    if let Some((a, b, radius)) = rod {
        let d = 2.0 * radius;
        let marker = Marker {
            marker_type: Marker::LINE_STRIP,
            points: vec![point(&a), point(&b)],
            scale: geo::Vector3 { x: d, y: 0.0, z: 0.0 },
            color: ROD,
            pose: pose(&Isometry3::identity()),
            ..Marker::default()
        };
        push("rod".to_string(), marker);
    }
    for robot in forces {
        let ns = format!("{}/force", robot.name);
        push(ns.clone(), arrow(&robot.origin, &robot.applied, APPLIED));
        if let Some(estimated) = robot.estimated {
            push(ns, arrow(&robot.origin, &estimated, ESTIMATED));
        }
        if let Some((offset, h)) = robot.obstacle {
            let ns = format!("{}/cbf", robot.name);
            let seen = robot.origin + offset;
            push(
                ns.clone(),
                Marker {
                    marker_type: Marker::SPHERE,
                    pose: pose(&Isometry3::translation(seen.x, seen.y, seen.z)),
                    scale: geo::Vector3 { x: 0.05, y: 0.05, z: 0.05 },
                    color: CBF,
                    ..Marker::default()
                },
            );
            push(
                ns.clone(),
                Marker {
                    marker_type: Marker::LINE_STRIP,
                    points: vec![point(&robot.origin), point(&seen)],
                    scale: geo::Vector3 { x: 0.005, y: 0.0, z: 0.0 },
                    color: CBF,
                    pose: pose(&Isometry3::identity()),
                    ..Marker::default()
                },
            );
            let above = seen + Vector3::new(0.0, 0.0, 0.12);
            push(
                ns,
                Marker {
                    marker_type: Marker::TEXT_VIEW_FACING,
                    pose: pose(&Isometry3::translation(above.x, above.y, above.z)),
                    scale: geo::Vector3 { x: 0.0, y: 0.0, z: 0.06 },
                    color: CBF,
                    text: format!("H = {h:.3} m"),
                    ..Marker::default()
                },
            );
        }
    }
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;
    use rapier3d_f64::prelude::SharedShape;

    fn placed(shape: &SharedShape, pose: Isometry3<f64>) -> PlacedShape<'_> {
        PlacedShape { owner: Owner::Robot(0), pose, shape }
    }

    fn rotation(m: &Marker) -> UnitQuaternion<f64> {
        let q = &m.pose.orientation;
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z))
    }

    fn some_pose() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 0.4),
            UnitQuaternion::from_euler_angles(0.3, -0.5, 1.1),
        )
    }

    #[test]
    fn a_robot_frame_is_its_true_trunk_pose() {
        let trunk = some_pose();
        let tf = frames(2.5, &[("go2", trunk)]);
        let t = &tf.transforms[0];
        assert_eq!((t.header.frame_id.as_str(), t.child_frame_id.as_str()), ("world", "go2/base"));
        assert_eq!(t.header.stamp, Time::from_seconds(2.5));
        let r = &t.transform.rotation;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z));
        assert!(q.angle_to(&trunk.rotation) < 1e-12);
        assert_eq!(t.transform.translation.x, 0.3);
    }

    #[test]
    fn shapes_become_markers_of_their_size_and_axis() {
        let pose = some_pose();
        let cuboid = SharedShape::cuboid(0.1, 0.2, 0.3);
        let m = shape_marker(&placed(&cuboid, pose)).unwrap();
        assert_eq!(m.marker_type, Marker::CUBE);
        assert_eq!((m.scale.x, m.scale.y, m.scale.z), (0.2, 0.4, 0.6));
        assert!(rotation(&m).angle_to(&pose.rotation) < 1e-12);
        // Parry's cylinder lies along its y axis, the marker's along z: the same world axis.
        let cylinder = SharedShape::cylinder(0.25, 0.05);
        let m = shape_marker(&placed(&cylinder, pose)).unwrap();
        assert_eq!(m.marker_type, Marker::CYLINDER);
        assert!((m.scale.z - 0.5).abs() < 1e-12 && (m.scale.x - 0.1).abs() < 1e-12);
        let along = rotation(&m) * Vector3::z() - pose.rotation * Vector3::y();
        assert!(along.norm() < 1e-12, "{along}");
        // A capsule: a cylinder along its segment as long as the capsule, caps included.
        let capsule = SharedShape::capsule_z(0.2, 0.03);
        let m = shape_marker(&placed(&capsule, pose)).unwrap();
        assert!((m.scale.z - 0.46).abs() < 1e-12, "{}", m.scale.z);
        let along = rotation(&m) * Vector3::z() - pose.rotation * Vector3::z();
        assert!(along.norm() < 1e-12, "{along}");
        let ball = SharedShape::ball(0.02);
        let m = shape_marker(&placed(&ball, pose)).unwrap();
        assert_eq!((m.marker_type, m.scale.x), (Marker::SPHERE, 0.04));
    }

    #[test]
    fn markers_are_numbered_per_namespace_and_forces_scale_to_arrows() {
        let (a, b) = (SharedShape::ball(0.1), SharedShape::cuboid(0.1, 0.1, 0.1));
        let shapes = [
            placed(&a, some_pose()),
            placed(&b, some_pose()),
            PlacedShape { owner: Owner::Box, pose: some_pose(), shape: &b },
        ];
        let forces = [RobotForces {
            name: "go2",
            origin: Vector3::new(1.0, 0.0, 0.3),
            applied: Vector3::new(0.0, 20.0, 0.0),
            estimated: Some(Vector3::new(0.0, 18.0, -5.0)),
            obstacle: Some((Vector3::new(0.4, 0.0, 0.0), 0.12)),
        }];
        let rod = Some((Vector3::zeros(), Vector3::x(), 0.015));
        let array = markers(1.0, shapes.into_iter(), rod, &forces);
        let ids: Vec<(&str, i32)> = array.markers.iter().map(|m| (m.ns.as_str(), m.id)).collect();
        assert_eq!(
            ids,
            [
                ("go2", 0),
                ("go2", 1),
                ("box", 0),
                ("rod", 0),
                ("go2/force", 0),
                ("go2/force", 1),
                ("go2/cbf", 0),
                ("go2/cbf", 1),
                ("go2/cbf", 2)
            ]
        );
        let seen = &array.markers[6].pose.position;
        assert_eq!((seen.x, seen.z), (1.4, 0.3));
        assert_eq!(array.markers[8].text, "H = 0.120 m");
        let applied = &array.markers[4];
        assert_eq!(applied.marker_type, Marker::ARROW);
        let tip = &applied.points[1];
        assert!((tip.y - 20.0 * FORCE_SCALE_M_PER_N).abs() < 1e-12 && tip.x == 1.0);
        assert!(array.markers.iter().all(|m| m.header.frame_id == WORLD));
    }
}
