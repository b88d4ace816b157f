//! The robot's own body as the CBF's self filter sees it: every collision primitive of the model
//! (the trunk, the head, the hips, thighs, calves and feet at their current joint angles) and a
//! payload strapped on the trunk, each inflated by a margin. A LiDAR point inside it is the
//! robot's own; every other point is the world's, however close (docs/decisions.md, CBF self
//! filter from the body).

use crate::model::kinematics::pose_slot;
use crate::model::{PayloadParams, RobotModel, Shape};
use crate::{Configuration, Quadruped, Vector12};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// One primitive: its shape, where it sits on its link, and its pose in B now.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    slot: usize,
    shape: Shape,
    local: Isometry3<f64>,
    in_base: Isometry3<f64>,
}

/// The body, posed in B.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfShape {
    pieces: Vec<Piece>,
    margin_m: f64,
}

impl SelfShape {
    /// The body of `model` with `payload` (ignored when massless), inflated by `margin_m`,
    /// posed at zero joint angles until [`SelfShape::pose`].
    pub fn new(model: &RobotModel, payload: &PayloadParams, margin_m: f64) -> Self {
        let mut pieces = Vec::new();
        for (index, body) in model.bodies.iter().enumerate() {
            let Some(slot) = pose_slot(model, index) else { continue };
            for geom in &body.geoms {
                let local =
                    Isometry3::from_parts(Translation3::from(geom.position), geom.orientation);
                pieces.push(Piece { slot, shape: geom.shape, local, in_base: local });
            }
        }
        if payload.mass_kg > 0.0 {
            let local = Isometry3::from_parts(
                Translation3::from(Vector3::from(payload.position_m)),
                UnitQuaternion::identity(),
            );
            let shape = Shape::Box { half_extents: Vector3::from(payload.half_extents_m) };
            pieces.push(Piece { slot: 0, shape, local, in_base: local });
        }
        let mut body = Self { pieces, margin_m };
        body.pose(&Quadruped::from_model(model).expect("a quadruped model"), &Vector12::zeros());
        body
    }

    /// Poses every primitive in B at the joint angles `joints`. Allocates nothing.
    pub fn pose(&mut self, model: &Quadruped, joints: &Vector12) {
        let links = model.body_poses(&Configuration::level(*joints));
        for piece in &mut self.pieces {
            let link = &links[piece.slot];
            let link = Isometry3::from_parts(
                Translation3::from(link.translation),
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                    link.rotation,
                )),
            );
            piece.in_base = link * piece.local;
        }
    }

    /// Whether the point `p` (in B) is within the margin of the body.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        self.pieces.iter().any(|piece| {
            let q = piece.in_base.inverse_transform_point(&(*p).into()).coords;
            distance_outside(&piece.shape, &q) <= self.margin_m
        })
    }
}

/// The distance from `q` (in the shape's own frame) to the solid shape, 0 inside.
fn distance_outside(shape: &Shape, q: &Vector3<f64>) -> f64 {
    match *shape {
        Shape::Sphere { radius } => (q.norm() - radius).max(0.0),
        Shape::Box { half_extents } => (q.abs() - half_extents).map(|d| d.max(0.0)).norm(),
        Shape::Cylinder { radius, half_length } => {
            let radial = (q.xy().norm() - radius).max(0.0);
            let axial = (q.z.abs() - half_length).max(0.0);
            radial.hypot(axial)
        }
        Shape::Capsule { radius, half_length } => {
            let on_axis = Vector3::new(0.0, 0.0, q.z.clamp(-half_length, half_length));
            ((q - on_axis).norm() - radius).max(0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PayloadParams;

    fn go2(margin: f64) -> (SelfShape, Quadruped) {
        let model = RobotModel::go2();
        (SelfShape::new(&model, &PayloadParams::default(), margin), Quadruped::go2())
    }

    /// Each primitive's distance is its closed form: a point 1 cm beyond the margin survives,
    /// 1 mm inside it does not.
    #[test]
    fn the_primitives_measure_their_closed_forms() {
        let cases = [
            (Shape::Sphere { radius: 0.1 }, Vector3::new(0.3, 0.0, 0.0), 0.2),
            (
                Shape::Box { half_extents: Vector3::new(0.1, 0.2, 0.3) },
                Vector3::new(0.4, 0.5, 0.0),
                (0.3f64).hypot(0.3),
            ),
            (
                Shape::Cylinder { radius: 0.05, half_length: 0.1 },
                Vector3::new(0.0, 0.15, 0.3),
                (0.1f64).hypot(0.2),
            ),
            (Shape::Capsule { radius: 0.05, half_length: 0.1 }, Vector3::new(0.0, 0.0, 0.35), 0.2),
            (Shape::Capsule { radius: 0.05, half_length: 0.1 }, Vector3::new(0.0, 0.02, 0.05), 0.0),
        ];
        for (shape, q, expected) in cases {
            assert!((distance_outside(&shape, &q) - expected).abs() < 1e-12, "{shape:?} {q}");
        }
    }

    /// The head and a calf are the robot's own, a point 5 cm off the head's front is not; a
    /// point on the calf moves with the knee.
    #[test]
    fn the_body_follows_the_legs() {
        let (mut body, model) = go2(0.02);
        // The head's lower sphere: centre 0.293 m ahead, radius 0.047 m.
        assert!(body.contains(&Vector3::new(0.293 + 0.047 + 0.015, 0.0, -0.06)));
        assert!(!body.contains(&Vector3::new(0.293 + 0.047 + 0.05, 0.0, -0.06)));
        let stand = Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
        body.pose(&model, &stand);
        let feet = model.feet(&stand);
        let fl_foot = feet.positions[0];
        assert!(body.contains(&fl_foot));
        let mut bent = stand;
        bent[2] = -2.5;
        body.pose(&model, &bent);
        assert!(!body.contains(&fl_foot), "the foot has moved away with the knee");
        assert!(body.contains(&model.feet(&bent).positions[0]));
    }

    /// A declared payload is part of the body.
    #[test]
    fn a_payload_is_the_robots_own() {
        let model = RobotModel::go2();
        let payload = PayloadParams {
            mass_kg: 5.0,
            position_m: [0.0, 0.0, 0.2],
            half_extents_m: [0.15, 0.1, 0.05],
        };
        let body = SelfShape::new(&model, &payload, 0.0);
        assert!(body.contains(&Vector3::new(0.14, 0.09, 0.24)));
        assert!(
            !SelfShape::new(&model, &PayloadParams::default(), 0.0)
                .contains(&Vector3::new(0.14, 0.09, 0.24))
        );
    }
}
