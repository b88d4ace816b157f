//! Leg kinematics and the paper's operational-space Jacobian.
//!
//! Section II-B of the paper defines the operational-space coordinates
//! χ = [q_b, r_p1, …, r_p4] (the base and the four foot points in the world frame G) and their
//! Jacobian J(q) = ∂χ/∂q with χ̇ = J ν and χ̈ = J ν̇ + J̇ ν (Eq. 3-4). tandem writes J for its
//! generalized velocity ν = [v, ω, q̇], v and ω in the base frame B (docs/conventions.md,
//! Generalized coordinates and velocities), and takes the base rows of χ̇ to be the base part
//! of ν itself, so J is block lower-triangular:
//!
//! ```text
//!        ⎡ I₆                              0     ⎤        row block of foot i:
//!   J =  ⎢ R  −R[p₁]×   R·J₁   0    0    0     ⎥        ṙ_pi = R (v + ω × p_i + J_i q̇_i)
//!        ⎢ ⋮                  ⋱                ⎥
//!        ⎣ R  −R[p₄]×   0    0    0    R·J₄  ⎦
//! ```
//!
//! with R the base-to-world rotation, p_i the foot point in B and J_i its 3×3 leg Jacobian in B.
//! (Jᵀ)⁻¹ therefore needs four 3×3 solves and no pseudo-inverse: the foot forces come from the
//! leg blocks, and the base wrench is what remains of the base rows.
//!
//! The foot point is the centre of the foot sphere (docs/conventions.md, The foot point). Ground
//! forces act at the contact point below it, so the wrench estimator takes its Jacobians there
//! ([`FootPoint::Contact`]; docs/decisions.md, Wrench Jacobians at the contact point).

use crate::model::quadruped::{Configuration, LegModel, Matrix18, Quadruped, Vector12, Vector18};
use crate::model::spatial::Transform;
use nalgebra::{Matrix3, Vector3};
use tandem_shared::robot::{LEG_COUNT, Leg, LegJoint};

/// Which point of each foot the operational coordinates follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FootPoint {
    /// The centre of the foot sphere (docs/conventions.md, The foot point).
    #[default]
    Centre,
    /// The point of the foot sphere's surface straight below its centre (world −z), where the
    /// ground force acts: the calf point that currently touches a flat floor.
    Contact,
}

/// The frames along one leg for given joint angles, all in the base frame B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegFrames {
    /// Link frames (hip, thigh, calf) relative to B.
    pub links: [Transform; 3],
    /// Joint axes (unit) in B.
    pub axes: [Vector3<f64>; 3],
    /// Centre of the foot sphere in B.
    pub foot: Vector3<f64>,
}

impl LegFrames {
    /// The 3×3 Jacobian, in B, of a point fixed to the calf that is currently at `point` (in B)
    /// with respect to the leg's three joint angles: column k is a_k × (p − o_k).
    pub fn point_jacobian(&self, point: &Vector3<f64>) -> Matrix3<f64> {
        let mut jac = Matrix3::zeros();
        for k in 0..3 {
            jac.set_column(k, &self.axes[k].cross(&(point - self.links[k].translation)));
        }
        jac
    }

    /// The acceleration bias J̇_i q̇_i, in B, of the calf point currently at `point`: its
    /// acceleration relative to the base when the joints move at `qd` with zero joint acceleration.
    pub fn point_acceleration_bias(&self, point: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        let jac = self.point_jacobian(point);
        let point_velocity = jac * qd;
        let mut bias = Vector3::zeros();
        let mut parent_angular = Vector3::zeros();
        let mut origin_velocities = [Vector3::zeros(); 3];
        for k in 0..3 {
            for m in 0..k {
                origin_velocities[k] += (self.axes[m] * qd[m])
                    .cross(&(self.links[k].translation - self.links[m].translation));
            }
            let axis_rate = parent_angular.cross(&self.axes[k]);
            let lever = point - self.links[k].translation;
            bias += (axis_rate.cross(&lever)
                + self.axes[k].cross(&(point_velocity - origin_velocities[k])))
                * qd[k];
            parent_angular += self.axes[k] * qd[k];
        }
        bias
    }
}

/// Foot points and leg Jacobians of all four legs, in B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feet {
    /// Foot sphere centres in B.
    pub positions: [Vector3<f64>; LEG_COUNT],
    /// d foot-in-B / d (that leg's 3 joints); rows x, y, z.
    pub jacobians: [Matrix3<f64>; LEG_COUNT],
}

impl Quadruped {
    /// The frames along one leg at joint angles `q` (hip, thigh, calf).
    pub fn leg_frames(&self, leg: Leg, q: &Vector3<f64>) -> LegFrames {
        let model: &LegModel = &self.legs[leg.index()];
        let mut pose = Transform::identity();
        let mut links = [Transform::identity(); 3];
        let mut axes = [Vector3::zeros(); 3];
        for k in 0..3 {
            pose = pose.compose(&model.links[k].transform(q[k]));
            links[k] = pose;
            axes[k] = pose.rotation * model.links[k].axis;
        }
        LegFrames { links, axes, foot: pose.point_to_parent(&model.foot_in_calf) }
    }

    /// The hip joint's position (the origin of the hip link) in B; it does not move.
    pub fn hip_position(&self, leg: Leg) -> Vector3<f64> {
        self.legs[leg.index()].links[0].origin.translation
    }

    /// The foot point (sphere centre) in B.
    pub fn foot_position(&self, leg: Leg, q: &Vector3<f64>) -> Vector3<f64> {
        self.leg_frames(leg, q).foot
    }

    /// The foot point's 3×3 Jacobian in B with respect to the leg's joints.
    pub fn leg_jacobian(&self, leg: Leg, q: &Vector3<f64>) -> Matrix3<f64> {
        let frames = self.leg_frames(leg, q);
        frames.point_jacobian(&frames.foot)
    }

    /// All foot points and leg Jacobians.
    pub fn feet(&self, joints: &Vector12) -> Feet {
        let mut feet = Feet { positions: [Vector3::zeros(); 4], jacobians: [Matrix3::zeros(); 4] };
        for leg in Leg::ALL {
            let q = joints.fixed_rows::<3>(3 * leg.index()).into();
            let frames = self.leg_frames(leg, &q);
            feet.positions[leg.index()] = frames.foot;
            feet.jacobians[leg.index()] = frames.point_jacobian(&frames.foot);
        }
        feet
    }

    /// Poses in the world of the trunk and of every leg link (FL hip, thigh, calf, FR hip, …);
    /// [`pose_slot`] says which entry is a model body's.
    pub fn body_poses(&self, config: &Configuration) -> [Transform; 1 + 3 * LEG_COUNT] {
        let base = Transform { rotation: config.rotation(), translation: config.position };
        let mut poses = [base; 13];
        for leg in Leg::ALL {
            let frames = self.leg_frames(leg, &config.leg_joints(leg));
            for k in 0..3 {
                poses[1 + 3 * leg.index() + k] = base.compose(&frames.links[k]);
            }
        }
        poses
    }

    /// The whole robot's centre of mass in B.
    pub fn com_in_base(&self, joints: &Vector12) -> Vector3<f64> {
        let poses = self.body_poses(&Configuration::level(*joints));
        let mut moment = self.base_inertia.first_moment;
        for leg in Leg::ALL {
            for k in 0..3 {
                let link = &self.legs[leg.index()].links[k];
                let pose = &poses[1 + 3 * leg.index() + k];
                moment += pose.point_to_parent(&link.inertia.com()) * link.inertia.mass;
            }
        }
        moment / self.total_mass()
    }

    /// The calf-fixed point that each leg's operational coordinates follow, in the calf frame.
    pub fn foot_points_in_calf(
        &self,
        config: &Configuration,
        point: FootPoint,
    ) -> [Vector3<f64>; 4] {
        let world_down_in_base =
            config.rotation().transpose() * Vector3::new(0.0, 0.0, -self.foot_radius);
        std::array::from_fn(|i| {
            let centre = self.legs[i].foot_in_calf;
            match point {
                FootPoint::Centre => centre,
                FootPoint::Contact => {
                    let q = config.leg_joints(Leg::ALL[i]);
                    let calf = self.leg_frames(Leg::ALL[i], &q).links[2];
                    centre + calf.rotation.transpose() * world_down_in_base
                }
            }
        })
    }
}

/// A leg whose Jacobian cannot be inverted (fully stretched knee or a degenerate pose).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "the {leg} leg's Jacobian is singular (det {determinant:.3e} m³): its foot force is undefined"
)]
pub struct SingularLeg {
    /// The leg.
    pub leg: Leg,
    /// det J_i.
    pub determinant: f64,
}

/// Below this |det J_i| [m³] a leg counts as singular. A Go2 leg in a usable pose has
/// |det| ≈ 1e-3; a stretched knee drives it to zero.
const SINGULAR_DETERMINANT: f64 = 1e-9;

/// J(q) of paper Eq. 3-4 (see the module doc), kept in its block form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperationalJacobian {
    /// Base-to-world rotation R.
    pub rotation: Matrix3<f64>,
    /// The operational foot points in B.
    pub points: [Vector3<f64>; LEG_COUNT],
    /// Their leg Jacobians J_i in B.
    pub legs: [Matrix3<f64>; LEG_COUNT],
}

impl OperationalJacobian {
    /// J(q) with the feet at the given kind of point.
    pub fn new(model: &Quadruped, config: &Configuration, point: FootPoint) -> Self {
        let rotation = config.rotation();
        let offset = match point {
            FootPoint::Centre => Vector3::zeros(),
            FootPoint::Contact => rotation.transpose() * Vector3::new(0.0, 0.0, -model.foot_radius),
        };
        let mut points = [Vector3::zeros(); 4];
        let mut legs = [Matrix3::zeros(); 4];
        for leg in Leg::ALL {
            let i = leg.index();
            let frames = model.leg_frames(leg, &config.leg_joints(leg));
            points[i] = frames.foot + offset;
            legs[i] = frames.point_jacobian(&points[i]);
        }
        Self { rotation, points, legs }
    }

    /// J(q) for calf-fixed points given in each calf's frame.
    pub fn at_calf_points(
        model: &Quadruped,
        config: &Configuration,
        in_calf: &[Vector3<f64>; 4],
    ) -> Self {
        let mut points = [Vector3::zeros(); 4];
        let mut legs = [Matrix3::zeros(); 4];
        for leg in Leg::ALL {
            let i = leg.index();
            let frames = model.leg_frames(leg, &config.leg_joints(leg));
            points[i] = frames.links[2].point_to_parent(&in_calf[i]);
            legs[i] = frames.point_jacobian(&points[i]);
        }
        Self { rotation: config.rotation(), points, legs }
    }

    /// The dense 18×18 matrix (for inspection and tests; the methods below never build it).
    pub fn matrix(&self) -> Matrix18 {
        let mut j = Matrix18::zeros();
        j.fixed_view_mut::<6, 6>(0, 0).fill_with_identity();
        for i in 0..LEG_COUNT {
            let row = 6 + 3 * i;
            j.fixed_view_mut::<3, 3>(row, 0).copy_from(&self.rotation);
            j.fixed_view_mut::<3, 3>(row, 3)
                .copy_from(&(-self.rotation * self.points[i].cross_matrix()));
            j.fixed_view_mut::<3, 3>(row, row).copy_from(&(self.rotation * self.legs[i]));
        }
        j
    }

    /// χ̇ = J ν: the base velocity, then the four foot-point velocities in G.
    pub fn apply(&self, nu: &Vector18) -> Vector18 {
        let v: Vector3<f64> = nu.fixed_rows::<3>(0).into();
        let w: Vector3<f64> = nu.fixed_rows::<3>(3).into();
        let mut out = Vector18::zeros();
        out.fixed_rows_mut::<6>(0).copy_from(&nu.fixed_rows::<6>(0));
        for i in 0..LEG_COUNT {
            let qd: Vector3<f64> = nu.fixed_rows::<3>(6 + 3 * i).into();
            let velocity = self.rotation * (v + w.cross(&self.points[i]) + self.legs[i] * qd);
            out.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&velocity);
        }
        out
    }

    /// Jᵀ F: the generalized force of operational forces F = [F_b (wrench in B: force, moment
    /// about the trunk origin), f_1 … f_4 (foot forces in G)].
    pub fn apply_transpose(&self, forces: &Vector18) -> Vector18 {
        let mut out = Vector18::zeros();
        let mut base_force: Vector3<f64> = forces.fixed_rows::<3>(0).into();
        let mut base_moment: Vector3<f64> = forces.fixed_rows::<3>(3).into();
        for i in 0..LEG_COUNT {
            let f_base = self.rotation.transpose() * forces.fixed_rows::<3>(6 + 3 * i);
            base_force += f_base;
            base_moment += self.points[i].cross(&f_base);
            out.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&(self.legs[i].transpose() * f_base));
        }
        out.fixed_rows_mut::<3>(0).copy_from(&base_force);
        out.fixed_rows_mut::<3>(3).copy_from(&base_moment);
        out
    }

    /// Solves Jᵀ F = y for F by back substitution: each foot force from its leg's 3×3 block
    /// (f_i = R J_i⁻ᵀ y_i), then the base wrench F_b = y_b − Σ [Rᵀf_i; p_i × Rᵀf_i].
    /// The paper's (Jᵀ)† is this inverse: J is square and, away from singular legs, invertible.
    pub fn solve_transpose(&self, y: &Vector18) -> Result<Vector18, SingularLeg> {
        let mut out = Vector18::zeros();
        let mut base_force: Vector3<f64> = y.fixed_rows::<3>(0).into();
        let mut base_moment: Vector3<f64> = y.fixed_rows::<3>(3).into();
        for leg in Leg::ALL {
            let i = leg.index();
            let jt = self.legs[i].transpose();
            let determinant = jt.determinant();
            if determinant.abs() < SINGULAR_DETERMINANT || !determinant.is_finite() {
                return Err(SingularLeg { leg, determinant });
            }
            let inverse = jt.try_inverse().ok_or(SingularLeg { leg, determinant })?;
            let f_base = inverse * y.fixed_rows::<3>(6 + 3 * i);
            base_force -= f_base;
            base_moment -= self.points[i].cross(&f_base);
            out.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&(self.rotation * f_base));
        }
        out.fixed_rows_mut::<3>(0).copy_from(&base_force);
        out.fixed_rows_mut::<3>(3).copy_from(&base_moment);
        Ok(out)
    }
}

/// Where the model's body number `body` is in [`Quadruped::body_poses`]: 0 for the root (the
/// trunk), 1 + 3 · leg + k for link k (hip, thigh, calf) of a leg, named as
/// [`Quadruped::from_model`] requires; `None` for any other body.
pub fn pose_slot(model: &crate::model::RobotModel, body: usize) -> Option<usize> {
    let b = model.bodies.get(body)?;
    if b.parent.is_none() {
        return Some(0);
    }
    Leg::ALL.iter().find_map(|leg| {
        LegJoint::ALL
            .iter()
            .position(|joint| b.name == format!("{}_{}", leg.prefix(), joint.suffix()))
            .map(|k| 1 + 3 * leg.index() + k)
    })
}

/// J̇ν of paper Eq. 4 for the calf-fixed points `in_calf`: the operational acceleration at zero
/// ν̇. Base rows are zero (their Jacobian is the identity); for foot i, with u = v + ω×p + J_i q̇_i
/// the point's velocity expressed in B,
/// r̈_pi − R(v̇ + ω̇×p + J_i q̈_i) = R (ω × u + ω × J_i q̇_i + J̇_i q̇_i).
pub fn jdot_nu(
    model: &Quadruped,
    config: &Configuration,
    nu: &Vector18,
    in_calf: &[Vector3<f64>; 4],
) -> Vector18 {
    let v: Vector3<f64> = nu.fixed_rows::<3>(0).into();
    let w: Vector3<f64> = nu.fixed_rows::<3>(3).into();
    let rotation = config.rotation();
    let mut out = Vector18::zeros();
    for leg in Leg::ALL {
        let i = leg.index();
        let frames = model.leg_frames(leg, &config.leg_joints(leg));
        let point = frames.links[2].point_to_parent(&in_calf[i]);
        let qd: Vector3<f64> = nu.fixed_rows::<3>(6 + 3 * i).into();
        let relative = frames.point_jacobian(&point) * qd;
        let u = v + w.cross(&point) + relative;
        let bias = w.cross(&u) + w.cross(&relative) + frames.point_acceleration_bias(&point, &qd);
        out.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&(rotation * bias));
    }
    out
}
