//! The CBF's self filter against an independent geometry: for random joint angles and random
//! points around the robot, a point is the robot's own (dropped) exactly when parry, on the
//! model's own collision shapes posed by the kinematics, puts it within the margin of the body.
//! So every point outside the body (beyond the margin) survives, whatever the legs do, and
//! nothing in front of the robot is cut by a box.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use tandem_follower::compliance::self_shape::SelfShape;
use tandem_follower::model::kinematics::pose_slot;
use tandem_follower::model::{PayloadParams, RobotModel};
use tandem_follower::{Configuration, Quadruped, Vector12};
use tandem_scenarios::geometry::{geom_shape, pose_to_glam, to_glam};
use tandem_scenarios::random::Rng;

#[test]
fn a_point_is_the_robots_own_exactly_when_it_is_within_the_margin_of_its_body() {
    let model = RobotModel::go2();
    let quadruped = Quadruped::go2();
    let payload = PayloadParams {
        mass_kg: 3.0,
        position_m: [-0.05, 0.0, 0.1],
        half_extents_m: [0.1, 0.08, 0.05],
    };
    let margin = 0.03;
    let mut body = SelfShape::new(&model, &payload, margin);
    let mut rng = Rng::new(7, 1);
    let (mut own, mut world, mut borderline) = (0, 0, 0);
    for _ in 0..200 {
        // Joint angles across each joint's range.
        let joints = Vector12::from_fn(|i, _| {
            let limits = &quadruped.limits[i];
            limits.lower + rng.uniform() * (limits.upper - limits.lower)
        });
        body.pose(&quadruped, &joints);
        let links = quadruped.body_poses(&Configuration::level(joints));
        let mut shapes = Vec::new();
        for (index, b) in model.bodies.iter().enumerate() {
            let link = &links[pose_slot(&model, index).unwrap()];
            let link = Isometry3::from_parts(
                Translation3::from(link.translation),
                UnitQuaternion::from_matrix(&link.rotation),
            );
            for geom in &b.geoms {
                let (shape, local) = geom_shape(geom);
                shapes.push((link * local, shape));
            }
        }
        let (h, c) = (payload.half_extents_m, payload.position_m);
        shapes.push((
            Isometry3::translation(c[0], c[1], c[2]),
            rapier3d_f64::prelude::SharedShape::cuboid(h[0], h[1], h[2]),
        ));
        for _ in 0..50 {
            let p = nalgebra::Vector3::new(
                rng.uniform() * 1.0 - 0.5,
                rng.uniform() * 0.6 - 0.3,
                rng.uniform() * 0.8 - 0.5,
            );
            let distance = shapes
                .iter()
                .map(|(pose, shape)| {
                    shape.distance_to_point(&pose_to_glam(pose), to_glam(&p), true)
                })
                .fold(f64::INFINITY, f64::min);
            if (distance - margin).abs() < 1e-9 {
                borderline += 1;
                continue;
            }
            let inside = distance < margin;
            assert_eq!(body.contains(&p), inside, "{p} at {distance} m from the body, {joints}");
            if inside { own += 1 } else { world += 1 }
        }
    }
    // Both sides were exercised.
    assert!(own > 500 && world > 5000, "{own} own, {world} world, {borderline} on the margin");
}
