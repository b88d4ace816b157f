//! The world's collision shapes as parry (rapier's geometry library) sees them: conversions
//! between nalgebra and parry's glam math, and the shape of one of the model's geoms. The rapier
//! backend builds its colliders from these shapes, and [`crate::clearance`] measures distances
//! on the same shapes, whatever backend steps the world.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::{Matrix, Pose, Rotation, Vector};
use rapier3d_f64::prelude::SharedShape;
use tandem_follower::model::{Geom, Shape};

/// A vector in parry's math.
pub fn to_glam(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// A vector from parry's math.
pub fn from_glam(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// A rotation in parry's math.
pub fn rotation_to_glam(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i, q.j, q.k, q.w)
}

/// A rotation from parry's math.
pub fn rotation_from_glam(r: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z))
}

/// A pose in parry's math.
pub fn pose_to_glam(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(to_glam(&iso.translation.vector), rotation_to_glam(&iso.rotation))
}

/// A pose from parry's math.
pub fn pose_from_glam(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(from_glam(p.translation)),
        rotation_from_glam(p.rotation),
    )
}

/// A 3×3 matrix in parry's math.
pub fn matrix_to_glam(m: &Matrix3<f64>) -> Matrix {
    Matrix::from_cols(
        Vector::new(m[(0, 0)], m[(1, 0)], m[(2, 0)]),
        Vector::new(m[(0, 1)], m[(1, 1)], m[(2, 1)]),
        Vector::new(m[(0, 2)], m[(1, 2)], m[(2, 2)]),
    )
}

/// A geom's shape and its pose in its body's frame. MJCF cylinders run along their local z,
/// parry's along local y: the pose turns one into the other.
pub fn geom_shape(geom: &Geom) -> (SharedShape, Isometry3<f64>) {
    let pose = Isometry3::from_parts(Translation3::from(geom.position), geom.orientation);
    match geom.shape {
        Shape::Sphere { radius } => (SharedShape::ball(radius), pose),
        Shape::Box { half_extents: h } => (SharedShape::cuboid(h.x, h.y, h.z), pose),
        Shape::Cylinder { radius, half_length } => (
            SharedShape::cylinder(half_length, radius),
            pose * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        ),
        Shape::Capsule { radius, half_length } => {
            (SharedShape::capsule_z(half_length, radius), pose)
        }
    }
}

/// The radius of the smallest ball about the shape's own origin that holds it.
pub fn bounding_radius(shape: &Shape) -> f64 {
    match *shape {
        Shape::Sphere { radius } => radius,
        Shape::Box { half_extents } => half_extents.norm(),
        Shape::Cylinder { radius, half_length } => radius.hypot(half_length),
        Shape::Capsule { radius, half_length } => radius + half_length,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rapier3d_f64::parry::query;
    use tandem_follower::model::RobotModel;

    #[test]
    fn poses_survive_the_round_trip_through_parry() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.1, -2.0, 3.5),
            UnitQuaternion::from_euler_angles(0.3, -0.7, 2.0),
        );
        let back = pose_from_glam(&pose_to_glam(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
    }

    /// Every geom of the Go2 lies within its bounding radius, and a cylinder's pose puts its
    /// axis along the geom's local z: a point on the axis just past the end cap is outside.
    #[test]
    fn model_geoms_keep_their_extent_and_axis() {
        let model = RobotModel::go2();
        for geom in model.bodies.iter().flat_map(|b| &b.geoms) {
            let (shape, pose) = geom_shape(geom);
            let centre = Isometry3::from_parts(Translation3::from(geom.position), geom.orientation);
            let r = bounding_radius(&geom.shape);
            // A probe ball just outside the bounding ball, in six directions, never touches.
            for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
                for sign in [-1.0, 1.0] {
                    let probe = centre * Translation3::from(axis * sign * (r + 0.011));
                    let d = query::distance(
                        &pose_to_glam(&pose),
                        shape.as_ref(),
                        &pose_to_glam(&Isometry3::from_parts(probe.translation, probe.rotation)),
                        &rapier3d_f64::parry::shape::Ball::new(0.01),
                    )
                    .unwrap();
                    assert!(d.distance > 0.0, "{}: {d:?}", geom.name);
                }
            }
            if let Shape::Cylinder { half_length, .. } | Shape::Capsule { half_length, .. } =
                geom.shape
            {
                let inside = centre * Translation3::new(0.0, 0.0, 0.9 * half_length);
                let d = query::distance(
                    &pose_to_glam(&pose),
                    shape.as_ref(),
                    &pose_to_glam(&Isometry3::from_parts(inside.translation, inside.rotation)),
                    &rapier3d_f64::parry::shape::Ball::new(1e-3),
                )
                .unwrap();
                assert_eq!(d.distance, 0.0, "{}: the axis runs along local z", geom.name);
            }
        }
    }
}
