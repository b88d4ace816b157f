//! Ground-truth clearance and collisions of each robot, measured on the world's own shapes
//! (the model's geoms at the simulator's true joint angles, the payloads, the static boxes, the
//! other robots and the person holding a rod), whatever backend steps the world
//! (docs/conventions.md, Interface 2). Distances are parry's, on the shapes the rapier backend
//! collides (MuJoCo builds the same primitives from the same model).
//!
//! Per robot, measured every physics step until it falls:
//! - `min_clearance_m`: the smallest distance between any of its bodies (feet and payloads
//!   included) and any box, other robot or person; the rod is excluded (it is held, not
//!   avoided). Absent when the world has nothing to keep clear of.
//! - `collisions_count`: onsets of contact between a body other than a foot and a box, another
//!   robot or the person. A contact starts at a distance of at most [`CONTACT_M`] and ends only
//!   once the distance exceeds [`RELEASE_M`], so a body resting on a face counts once.
//!
//! Beside them, the true horizontal distance from each robot's trunk origin to the nearest box
//! or other robot ([`Clearance::base_distance`]: from the vertical segment through the origin,
//! [`BASE_AXIS_M`] high, to their shapes), what the CBF's own distance estimates: the person
//! is left out there, as the LiDAR does not see it (it is not a collider).
//!
//! The person of a carrying scenario is a standing capsule ([`PERSON_RADIUS_M`],
//! [`PERSON_HEIGHT_M`]) whose axis is [`PERSON_REACH_M`] beyond the hand along the rod's initial
//! horizontal direction, and moves with the hand: an arm's length in front of a body of
//! typical shoulder width.

use crate::geometry::{bounding_radius, geom_shape, pose_to_glam};
use crate::metrics::Metrics;
use crate::sim::{BoxSpec, WorldSpec, yaw_rotation};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::parry::query;
use rapier3d_f64::prelude::SharedShape;
use tandem_follower::Quadruped;
use tandem_follower::model::kinematics::pose_slot;

/// A body is in contact at this distance or less [m].
pub const CONTACT_M: f64 = 1e-3;
/// A contact ends once the distance exceeds this [m].
pub const RELEASE_M: f64 = 5e-3;
/// The height range of the vertical segment through a trunk origin whose distance to the
/// obstacles is the base's true distance: from the ground to a metre up [m].
pub const BASE_AXIS_M: (f64, f64) = (0.0, 1.0);
/// The person's radius [m].
pub const PERSON_RADIUS_M: f64 = 0.2;
/// The person's height [m].
pub const PERSON_HEIGHT_M: f64 = 1.7;
/// How far the person's axis stands beyond the hand, horizontally [m].
pub const PERSON_REACH_M: f64 = 0.35;

/// One convex piece: a shape, where it sits on its body, the radius of a ball about that point
/// that holds it, and whether it is a foot.
#[derive(Clone)]
struct Piece {
    body: usize,
    shape: SharedShape,
    local: Isometry3<f64>,
    radius: f64,
    foot: bool,
}

/// A piece placed in the world.
#[derive(Clone)]
struct Placed {
    pose: Isometry3<f64>,
    piece: usize,
}

/// One robot's shapes and what is measured of it.
struct RobotShapes {
    kinematics: Quadruped,
    pieces: Vec<Piece>,
    placed: Vec<Placed>,
    /// The smallest distance so far (infinite before the first step).
    clearance: f64,
    touching: bool,
    collisions: u32,
    base_distance: Option<f64>,
}

/// Whose a placed shape is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner {
    /// Robot i's (its body, or a payload on it).
    Robot(usize),
    /// A static box's.
    Box,
    /// The person's, who holds the rod.
    Person,
}

/// A shape where it stands in the world.
pub struct PlacedShape<'a> {
    /// Whose it is.
    pub owner: Owner,
    /// Its pose in the world.
    pub pose: Isometry3<f64>,
    /// The shape.
    pub shape: &'a SharedShape,
}

/// The accumulator of every robot's clearance.
pub struct Clearance {
    robots: Vec<RobotShapes>,
    boxes: Vec<(Isometry3<f64>, SharedShape, f64)>,
    person: Option<PersonShape>,
    /// The vertical segment [`BASE_AXIS_M`] long, centred on its own origin.
    base_axis: SharedShape,
}

/// The person: a capsule that follows the hand at a fixed horizontal offset.
struct PersonShape {
    shape: SharedShape,
    offset: Vector3<f64>,
    pose: Option<Isometry3<f64>>,
}

impl Clearance {
    /// The shapes of `world`; `person_direction` is the horizontal direction from the rod's mount
    /// to the hand at the start, when a hand holds the rod.
    pub fn new(world: &WorldSpec, person_direction: Option<Vector3<f64>>) -> Self {
        let robots = world
            .robots
            .iter()
            .map(|spec| {
                let kinematics = Quadruped::from_model(&spec.model)
                    .expect("the runner's robots are validated quadrupeds");
                let mut pieces = Vec::new();
                for (index, body) in spec.model.bodies.iter().enumerate() {
                    let pose_index =
                        pose_slot(&spec.model, index).expect("a validated quadruped's body");
                    for geom in &body.geoms {
                        let (shape, local) = geom_shape(geom);
                        pieces.push(Piece {
                            body: pose_index,
                            shape,
                            local,
                            radius: bounding_radius(&geom.shape),
                            foot: geom.name.ends_with("_foot"),
                        });
                    }
                }
                for payload in &spec.payloads {
                    let h = payload.half_extents;
                    pieces.push(Piece {
                        body: 0,
                        shape: SharedShape::cuboid(h.x, h.y, h.z),
                        local: Isometry3::from_parts(
                            Translation3::from(payload.position),
                            UnitQuaternion::identity(),
                        ),
                        radius: h.norm(),
                        foot: false,
                    });
                }
                RobotShapes {
                    kinematics,
                    placed: Vec::with_capacity(pieces.len()),
                    pieces,
                    clearance: f64::INFINITY,
                    touching: false,
                    collisions: 0,
                    base_distance: None,
                }
            })
            .collect();
        let boxes = world
            .boxes
            .iter()
            .map(|b: &BoxSpec| {
                let h = b.half_extents;
                (
                    Isometry3::from_parts(Translation3::from(b.position), yaw_rotation(b.yaw)),
                    SharedShape::cuboid(h.x, h.y, h.z),
                    h.norm(),
                )
            })
            .collect();
        let person = person_direction.and_then(|d| {
            let horizontal = Vector3::new(d.x, d.y, 0.0);
            (horizontal.norm() > 1e-9).then(|| PersonShape {
                shape: SharedShape::capsule_z(
                    0.5 * PERSON_HEIGHT_M - PERSON_RADIUS_M,
                    PERSON_RADIUS_M,
                ),
                offset: horizontal.normalize() * PERSON_REACH_M,
                pose: None,
            })
        });
        let half = 0.5 * (BASE_AXIS_M.1 - BASE_AXIS_M.0);
        let base_axis = SharedShape::segment(
            rapier3d_f64::math::Vector::new(0.0, 0.0, -half),
            rapier3d_f64::math::Vector::new(0.0, 0.0, half),
        );
        Self { robots, boxes, person, base_axis }
    }

    /// Whether the world holds anything to keep clear of.
    fn has_obstacles(&self) -> bool {
        !self.boxes.is_empty() || self.person.is_some() || self.robots.len() > 1
    }

    /// One physics step: each robot's true configuration, and where the hand is (when one
    /// holds the rod). Robots that have fallen (`fallen[i]`) are no longer measured.
    pub fn step(
        &mut self,
        configs: &[tandem_follower::Configuration],
        hand: Option<Vector3<f64>>,
        fallen: &[bool],
    ) {
        for (robot, config) in self.robots.iter_mut().zip(configs) {
            let poses = robot.kinematics.body_poses(config);
            robot.placed.clear();
            for (piece_index, piece) in robot.pieces.iter().enumerate() {
                let body = &poses[piece.body];
                let body = Isometry3::from_parts(
                    Translation3::from(body.translation),
                    UnitQuaternion::from_matrix(&body.rotation),
                );
                robot.placed.push(Placed { pose: body * piece.local, piece: piece_index });
            }
        }
        if let (Some(person), Some(hand)) = (&mut self.person, hand) {
            let axis = hand + person.offset;
            person.pose = Some(Isometry3::translation(axis.x, axis.y, 0.5 * PERSON_HEIGHT_M));
        }
        if !self.has_obstacles() {
            return;
        }
        for (i, config) in configs.iter().enumerate() {
            self.robots[i].base_distance = self.seen_distance(i, &config.position);
        }
        for i in 0..self.robots.len() {
            if fallen.get(i).copied().unwrap_or(false) {
                continue;
            }
            let (nearest, nearest_body) = self.nearest(i);
            let robot = &mut self.robots[i];
            robot.clearance = robot.clearance.min(nearest);
            if !robot.touching && nearest_body <= CONTACT_M {
                robot.touching = true;
                robot.collisions += 1;
            } else if robot.touching && nearest_body > RELEASE_M {
                robot.touching = false;
            }
        }
    }

    /// Every shape of the world as placed at the last [`Clearance::step`]: each robot's
    /// pieces (its model's collision primitives and payloads), the boxes and the person. What
    /// the clearance is measured on is what a scene of the run draws.
    pub fn shapes(&self) -> impl Iterator<Item = PlacedShape<'_>> {
        let robots = self.robots.iter().enumerate().flat_map(|(i, robot)| {
            robot.placed.iter().map(move |placed| PlacedShape {
                owner: Owner::Robot(i),
                pose: placed.pose,
                shape: &robot.pieces[placed.piece].shape,
            })
        });
        let boxes = self.boxes.iter().map(|(pose, shape, _)| PlacedShape {
            owner: Owner::Box,
            pose: *pose,
            shape,
        });
        let person = self.person.iter().filter_map(|p| {
            p.pose.map(|pose| PlacedShape { owner: Owner::Person, pose, shape: &p.shape })
        });
        robots.chain(boxes).chain(person)
    }

    /// Robot `i`'s smallest distance to anything (feet included), and the smallest from a body
    /// other than a foot (exact up to [`RELEASE_M`]; beyond it, any larger value).
    fn nearest(&self, i: usize) -> (f64, f64) {
        let robot = &self.robots[i];
        let bound = robot.clearance;
        let mut nearest = f64::INFINITY;
        let mut nearest_body = f64::INFINITY;
        let person = self
            .person
            .as_ref()
            .and_then(|p| p.pose.map(|pose| (pose, &p.shape, 0.5 * PERSON_HEIGHT_M)));
        for placed in &robot.placed {
            let piece = &robot.pieces[placed.piece];
            for (pose, shape, radius) in self.seen_obstacles(i).chain(person) {
                let lower = (placed.pose.translation.vector - pose.translation.vector).norm()
                    - piece.radius
                    - radius;
                // Only a pair that could beat this step's answer, or the run's smallest so
                // far, or decide a contact, needs its exact distance.
                let needed = lower < nearest.min(bound) || (!piece.foot && lower <= RELEASE_M);
                if !needed {
                    continue;
                }
                let d = query::distance(
                    &pose_to_glam(&placed.pose),
                    piece.shape.as_ref(),
                    &pose_to_glam(&pose),
                    shape.as_ref(),
                )
                .map(|d| d.distance)
                .unwrap_or(f64::INFINITY);
                nearest = nearest.min(d);
                if !piece.foot {
                    nearest_body = nearest_body.min(d);
                }
            }
        }
        // Pairs skipped were farther than the run's smallest distance: the step's own nearest
        // is then at least that, which leaves the minimum right.
        (nearest, nearest_body)
    }

    /// The true horizontal distance from robot `i`'s trunk origin to the nearest box or other
    /// robot after the last step (`None` without either).
    pub fn base_distance(&self, i: usize) -> Option<f64> {
        self.robots.get(i).and_then(|r| r.base_distance)
    }

    /// What robot `i`'s LiDAR can see after the last step: the boxes and the other robots'
    /// pieces, each with its pose and the radius of a ball about its origin that holds it.
    fn seen_obstacles(
        &self,
        i: usize,
    ) -> impl Iterator<Item = (Isometry3<f64>, &SharedShape, f64)> + '_ {
        let boxes = self.boxes.iter().map(|(pose, shape, r)| (*pose, shape, *r));
        let robots =
            self.robots.iter().enumerate().filter(move |(j, _)| *j != i).flat_map(|(_, r)| {
                r.placed.iter().map(|p| {
                    let piece = &r.pieces[p.piece];
                    (p.pose, &piece.shape, piece.radius)
                })
            });
        boxes.chain(robots)
    }

    fn seen_distance(&self, i: usize, origin: &Vector3<f64>) -> Option<f64> {
        let half = 0.5 * (BASE_AXIS_M.1 - BASE_AXIS_M.0);
        let axis = Isometry3::translation(origin.x, origin.y, BASE_AXIS_M.0 + half);
        self.seen_obstacles(i)
            .filter_map(|(pose, shape, _)| {
                query::distance(
                    &pose_to_glam(&axis),
                    self.base_axis.as_ref(),
                    &pose_to_glam(&pose),
                    shape.as_ref(),
                )
                .ok()
                .map(|d| d.distance)
            })
            .reduce(f64::min)
    }

    /// Writes each robot's metrics after its prefix (`NAME.` in a team, empty alone).
    pub fn write(&self, prefixes: &[String], metrics: &mut Metrics) {
        if !self.has_obstacles() {
            return;
        }
        for (robot, prefix) in self.robots.iter().zip(prefixes) {
            metrics.set(format!("{prefix}min_clearance_m"), Some(robot.clearance));
            metrics.set(format!("{prefix}collisions_count"), Some(robot.collisions.into()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{PayloadSpec, RobotSpec};
    use std::sync::Arc;
    use tandem_follower::model::RobotModel;
    use tandem_follower::{Configuration, Vector12};
    use tandem_shared::robot::Leg;

    fn robot(name: &str, x: f64, yaw: f64) -> RobotSpec {
        let mut initial = Configuration::level(Vector12::zeros());
        initial.position = Vector3::new(x, 0.0, 0.5);
        initial.orientation = yaw_rotation(yaw);
        RobotSpec {
            name: name.into(),
            model: Arc::new(RobotModel::go2()),
            initial,
            payloads: vec![],
        }
    }

    fn world(robots: Vec<RobotSpec>, boxes: Vec<BoxSpec>) -> WorldSpec {
        WorldSpec {
            dt: 0.001,
            solver_iterations: 4,
            friction: 0.8,
            gravity: 9.81,
            robots,
            boxes,
            rod: None,
        }
    }

    fn wall(front_x: f64) -> BoxSpec {
        BoxSpec {
            position: Vector3::new(front_x + 0.5, 0.0, 0.5),
            yaw: 0.0,
            half_extents: Vector3::new(0.5, 1.0, 0.5),
        }
    }

    fn metric(m: &Metrics, name: &str) -> f64 {
        m.get(name).flatten().unwrap()
    }

    fn run(world: &WorldSpec, steps: &[Vec<Configuration>]) -> Metrics {
        let mut clearance = Clearance::new(world, None);
        let fallen = vec![false; world.robots.len()];
        for configs in steps {
            clearance.step(configs, None, &fallen);
        }
        let prefixes: Vec<String> = world.robots.iter().map(|r| format!("{}.", r.name)).collect();
        let mut m = Metrics::default();
        clearance.write(&prefixes, &mut m);
        m
    }

    /// With straight legs, the body reaching furthest forward is the head's lower sphere
    /// (centre 0.293 m ahead of the trunk origin, radius 0.047 m): a wall 1 m ahead is
    /// 1 − 0.34 m away.
    #[test]
    fn the_clearance_to_a_wall_ahead_is_its_distance_from_the_head() {
        let spec = robot("go2", 0.0, 0.0);
        let w = world(vec![spec.clone()], vec![wall(1.0)]);
        let m = run(&w, &[vec![spec.initial]]);
        let clearance = metric(&m, "go2.min_clearance_m");
        assert!((clearance - (1.0 - 0.293 - 0.047)).abs() < 1e-6, "{clearance}");
        assert_eq!(metric(&m, "go2.collisions_count"), 0.0);
        // Turned to face away, its rear is nearest: the trunk box's back face and the rear hips.
        let mut turned = spec.initial;
        turned.orientation = yaw_rotation(std::f64::consts::PI);
        let m = run(&w, &[vec![turned]]);
        assert!(metric(&m, "go2.min_clearance_m") > 1.0 - 0.25, "nothing reaches past 0.25 m back");
    }

    /// A payload is part of the robot: one that sticks out ahead is what comes nearest.
    #[test]
    fn a_payload_sticking_out_is_nearest() {
        let mut spec = robot("go2", 0.0, 0.0);
        spec.payloads.push(PayloadSpec {
            mass: 5.0,
            position: Vector3::new(0.5, 0.0, 0.1),
            half_extents: Vector3::new(0.1, 0.1, 0.05),
        });
        let w = world(vec![spec.clone()], vec![wall(1.0)]);
        let m = run(&w, &[vec![spec.initial]]);
        assert!((metric(&m, "go2.min_clearance_m") - 0.4).abs() < 1e-6);
    }

    /// Contacts are counted at their onsets: walking into the wall, resting on it, leaving and
    /// coming back is two collisions, and the smallest clearance is 0.
    #[test]
    fn collisions_are_counted_once_per_contact() {
        let spec = robot("go2", 0.0, 0.0);
        let w = world(vec![spec.clone()], vec![wall(1.0)]);
        let at = |x: f64| {
            let mut c = spec.initial;
            c.position.x = x;
            vec![c]
        };
        // 0.66 m from the wall at x = 0; touching from x = 0.66 on.
        let xs = [0.0, 0.5, 0.66, 0.67, 0.665, 0.658, 0.5, 0.68, 0.3];
        let m = run(&w, &xs.iter().map(|&x| at(x)).collect::<Vec<_>>());
        assert_eq!(metric(&m, "go2.collisions_count"), 2.0);
        assert_eq!(metric(&m, "go2.min_clearance_m"), 0.0);
    }

    /// A foot on a box is not a collision (feet are for standing on things), but it is the
    /// clearance.
    #[test]
    fn a_foot_on_a_box_is_clearance_zero_but_no_collision() {
        let spec = robot("go2", 0.0, 0.0);
        let kinematics = Quadruped::from_model(&spec.model).unwrap();
        let foot = spec.initial.position
            + kinematics.feet(&spec.initial.joints).positions[Leg::FrontLeft.index()];
        let step = BoxSpec {
            position: foot - Vector3::new(0.0, 0.0, kinematics.foot_radius + 0.01),
            yaw: 0.0,
            half_extents: Vector3::new(0.01, 0.01, 0.01),
        };
        let w = world(vec![spec.clone()], vec![step]);
        let m = run(&w, &[vec![spec.initial]]);
        assert!(metric(&m, "go2.min_clearance_m") < 1e-9);
        assert_eq!(metric(&m, "go2.collisions_count"), 0.0);
    }

    /// Two robots nose to nose: each one's clearance is the gap between the heads; a world with
    /// nothing but one robot has no clearance metrics at all.
    #[test]
    fn robots_keep_clear_of_each_other_and_a_lone_robot_has_no_metric() {
        let (a, b) = (robot("a", 0.0, 0.0), robot("b", 1.0, std::f64::consts::PI));
        let w = world(vec![a.clone(), b.clone()], vec![]);
        let m = run(&w, &[vec![a.initial, b.initial]]);
        for name in ["a.min_clearance_m", "b.min_clearance_m"] {
            assert!((metric(&m, name) - (1.0 - 2.0 * 0.34)).abs() < 1e-6, "{name}");
        }
        let alone = world(vec![a.clone()], vec![]);
        assert_eq!(run(&alone, &[vec![a.initial]]).get("a.min_clearance_m"), None);
    }

    /// The person stands an arm's reach beyond the hand along the rod's direction.
    #[test]
    fn the_person_is_a_body_beyond_the_hand() {
        let spec = robot("go2", 0.0, 0.0);
        let w = world(vec![spec.clone()], vec![]);
        let mut clearance = Clearance::new(&w, Some(Vector3::new(2.0, 0.0, 0.6)));
        clearance.step(&[spec.initial], Some(Vector3::new(1.0, 0.0, 0.7)), &[false]);
        let mut m = Metrics::default();
        clearance.write(&[String::new()], &mut m);
        let expected = 1.0 + PERSON_REACH_M - PERSON_RADIUS_M - 0.34;
        assert!((metric(&m, "min_clearance_m") - expected).abs() < 1e-6);
    }
}
