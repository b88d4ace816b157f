//! Floating-base rigid-body dynamics of the quadruped: the terms of the paper's equation of
//! motion M(q) ν̇ + η(q, ν) = Sᵀτ + Jᵀ(q) F_e (Eq. 1-2).
//!
//! M comes from the composite-rigid-body algorithm and η and inverse dynamics from the recursive
//! Newton-Euler algorithm (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, §6.2 and §5.3),
//! both in body coordinates, so the base's spatial velocity is ν's base part [v, ω] as it stands
//! (the local convention of docs/conventions.md, Generalized coordinates and velocities). Joint
//! armature adds to M's joint diagonal and armature·q̈ to the joint torques, as in MuJoCo.
//! Everything is fixed-size: no call allocates.

use crate::model::quadruped::{Configuration, Matrix18, Quadruped, Vector18};
use crate::model::spatial::{Force, Motion, RigidInertia, Transform};
use nalgebra::Vector3;
use tandem_shared::robot::Leg;

impl Quadruped {
    /// Inverse dynamics by RNEA: the generalized force M(q)ν̇ + η(q, ν) that produces the
    /// acceleration ν̇ at (q, ν) with no contact. The base part is the wrench on the trunk, in B.
    pub fn inverse_dynamics(
        &self,
        config: &Configuration,
        nu: &Vector18,
        nu_dot: &Vector18,
    ) -> Vector18 {
        self.rnea(config, nu, Some(nu_dot), self.gravity)
    }

    /// η(q, ν): Coriolis, centrifugal and gravity terms (RNEA at ν̇ = 0).
    pub fn nonlinear_effects(&self, config: &Configuration, nu: &Vector18) -> Vector18 {
        self.rnea(config, nu, None, self.gravity)
    }

    /// The gravity part of η: η(q, 0).
    pub fn gravity_forces(&self, config: &Configuration) -> Vector18 {
        self.rnea(config, &Vector18::zeros(), None, self.gravity)
    }

    fn rnea(
        &self,
        config: &Configuration,
        nu: &Vector18,
        nu_dot: Option<&Vector18>,
        gravity: f64,
    ) -> Vector18 {
        let zero = Vector18::zeros();
        let nu_dot = nu_dot.unwrap_or(&zero);
        let base_inertia = &self.base_inertia;
        let v0 =
            Motion { linear: nu.fixed_rows::<3>(0).into(), angular: nu.fixed_rows::<3>(3).into() };
        // Gravity as a fictitious upward acceleration of the base (Featherstone §5.3).
        let up = config.rotation().transpose() * Vector3::new(0.0, 0.0, gravity);
        let a0 = Motion {
            linear: Vector3::from(nu_dot.fixed_rows::<3>(0)) + up,
            angular: nu_dot.fixed_rows::<3>(3).into(),
        };
        let mut base_force = base_inertia.apply(&a0) + v0.cross_force(&base_inertia.apply(&v0));
        let mut out = Vector18::zeros();
        for leg in Leg::ALL {
            let model = &self.legs[leg.index()];
            let mut transforms = [Transform::identity(); 3];
            let mut forces = [Force::zero(); 3];
            let (mut v, mut a) = (v0, a0);
            for k in 0..3 {
                let col = 6 + 3 * leg.index() + k;
                let link = &model.links[k];
                let s = Motion { linear: Vector3::zeros(), angular: link.axis };
                transforms[k] = link.transform(config.joints[col - 6]);
                let joint_velocity = s * nu[col];
                v = transforms[k].motion_to_child(&v) + joint_velocity;
                a = transforms[k].motion_to_child(&a)
                    + s * nu_dot[col]
                    + v.cross_motion(&joint_velocity);
                forces[k] = link.inertia.apply(&a) + v.cross_force(&link.inertia.apply(&v));
            }
            for k in (0..3).rev() {
                let col = 6 + 3 * leg.index() + k;
                let link = &model.links[k];
                out[col] = link.axis.dot(&forces[k].angular) + link.armature * nu_dot[col];
                let to_parent = transforms[k].force_to_parent(&forces[k]);
                if k > 0 {
                    forces[k - 1] += to_parent;
                } else {
                    base_force += to_parent;
                }
            }
        }
        out.fixed_rows_mut::<6>(0).copy_from(&base_force.to_vector());
        out
    }

    /// The joint-space inertia matrix M(q) by CRBA, armature on the joint diagonal. Symmetric
    /// positive definite; it does not depend on the base pose, only on the joint angles.
    pub fn mass_matrix(&self, config: &Configuration) -> Matrix18 {
        let mut m = Matrix18::zeros();
        let mut base = self.base_inertia;
        for leg in Leg::ALL {
            let model = &self.legs[leg.index()];
            let offset = 6 + 3 * leg.index();
            let transforms: [Transform; 3] =
                std::array::from_fn(|k| model.links[k].transform(config.joints[offset - 6 + k]));
            // Composite inertias from the calf inwards.
            let mut composite = [RigidInertia::zero(); 3];
            composite[2] = model.links[2].inertia;
            for k in (0..2).rev() {
                composite[k] =
                    model.links[k].inertia + transforms[k + 1].inertia_to_parent(&composite[k + 1]);
            }
            base += transforms[0].inertia_to_parent(&composite[0]);
            for k in 0..3 {
                let link = &model.links[k];
                let col = offset + k;
                let mut f =
                    composite[k].apply(&Motion { linear: Vector3::zeros(), angular: link.axis });
                m[(col, col)] = link.axis.dot(&f.angular) + link.armature;
                for j in (0..k).rev() {
                    f = transforms[j + 1].force_to_parent(&f);
                    let entry = model.links[j].axis.dot(&f.angular);
                    m[(col, offset + j)] = entry;
                    m[(offset + j, col)] = entry;
                }
                let f = transforms[0].force_to_parent(&f).to_vector();
                m.fixed_view_mut::<6, 1>(0, col).copy_from(&f);
                m.fixed_view_mut::<1, 6>(col, 0).copy_from(&f.transpose());
            }
        }
        m.fixed_view_mut::<6, 6>(0, 0).copy_from(&base.to_matrix());
        m
    }
}
