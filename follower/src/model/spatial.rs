//! Spatial (6-D) vector algebra for rigid-body dynamics (Featherstone, *Rigid Body Dynamics
//! Algorithms*, 2008, ch. 2), written over fixed-size nalgebra types.
//!
//! Ordering is linear part first, angular part second, as in tandem's generalized velocity
//! ν = [v, ω, q̇] (docs/conventions.md, Generalized coordinates and velocities): a [`Motion`] is
//! (v, ω) with v the velocity of the frame's origin; a [`Force`] is (f, n) with n the moment
//! about the frame's origin. Their pairing f·v + n·ω is power.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// A spatial motion vector (twist or spatial acceleration) in some body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Linear part: velocity (or acceleration) of the frame origin.
    pub linear: Vector3<f64>,
    /// Angular part.
    pub angular: Vector3<f64>,
}

/// A spatial force vector (wrench) in some body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Force.
    pub linear: Vector3<f64>,
    /// Moment about the frame origin.
    pub angular: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub fn zero() -> Self {
        Self::default()
    }

    /// From a 6-vector ordered (linear, angular).
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Self { linear: v.fixed_rows::<3>(0).into(), angular: v.fixed_rows::<3>(3).into() }
    }

    /// Motion cross product `self × m` (Featherstone's ×, Eq. 2.31).
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            linear: self.angular.cross(&m.linear) + self.linear.cross(&m.angular),
            angular: self.angular.cross(&m.angular),
        }
    }

    /// Force cross product `self ×* f` (Featherstone's ×*, Eq. 2.32).
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            linear: self.angular.cross(&f.linear),
            angular: self.angular.cross(&f.angular) + self.linear.cross(&f.linear),
        }
    }

    /// The pairing with a force: power `f·v + n·ω`.
    pub fn dot(&self, f: &Force) -> f64 {
        self.linear.dot(&f.linear) + self.angular.dot(&f.angular)
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    fn add(self, o: Motion) -> Motion {
        Motion { linear: self.linear + o.linear, angular: self.angular + o.angular }
    }
}

impl std::ops::Mul<f64> for Motion {
    type Output = Motion;
    fn mul(self, s: f64) -> Motion {
        Motion { linear: self.linear * s, angular: self.angular * s }
    }
}

impl Force {
    /// The zero force.
    pub fn zero() -> Self {
        Self::default()
    }

    /// As a 6-vector ordered (force, moment).
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.linear.x,
            self.linear.y,
            self.linear.z,
            self.angular.x,
            self.angular.y,
            self.angular.z,
        )
    }
}

impl std::ops::Add for Force {
    type Output = Force;
    fn add(self, o: Force) -> Force {
        Force { linear: self.linear + o.linear, angular: self.angular + o.angular }
    }
}

impl std::ops::AddAssign for Force {
    fn add_assign(&mut self, o: Force) {
        self.linear += o.linear;
        self.angular += o.angular;
    }
}

/// A rigid transform from a parent frame λ to a child frame i: the child's origin sits at
/// `translation` in λ coordinates, and `rotation` maps child coordinates to λ coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Child-to-parent rotation.
    pub rotation: Matrix3<f64>,
    /// Child origin in parent coordinates.
    pub translation: Vector3<f64>,
}

impl Transform {
    /// The identity transform.
    pub fn identity() -> Self {
        Self { rotation: Matrix3::identity(), translation: Vector3::zeros() }
    }

    /// A motion given in the parent frame, expressed in the child frame (Featherstone's X).
    pub fn motion_to_child(&self, m: &Motion) -> Motion {
        let rt = self.rotation.transpose();
        Motion {
            linear: rt * (m.linear + m.angular.cross(&self.translation)),
            angular: rt * m.angular,
        }
    }

    /// A force given in the child frame, expressed in the parent frame (Featherstone's Xᵀ).
    pub fn force_to_parent(&self, f: &Force) -> Force {
        let linear = self.rotation * f.linear;
        Force { linear, angular: self.rotation * f.angular + self.translation.cross(&linear) }
    }

    /// A child-frame inertia expressed in the parent frame: `Xᵀ I X`.
    pub fn inertia_to_parent(&self, inertia: &RigidInertia) -> RigidInertia {
        let e = &self.rotation;
        let t = &self.translation;
        let eh = e * inertia.first_moment;
        let tx = t.cross_matrix();
        let ehx = eh.cross_matrix();
        RigidInertia {
            mass: inertia.mass,
            first_moment: eh + t * inertia.mass,
            rotational: e * inertia.rotational * e.transpose()
                - ehx * tx
                - tx * ehx
                - tx * tx * inertia.mass,
        }
    }

    /// Composition: `self` maps frame b to a, `inner` maps c to b; the result maps c to a.
    pub fn compose(&self, inner: &Transform) -> Transform {
        Transform {
            rotation: self.rotation * inner.rotation,
            translation: self.translation + self.rotation * inner.translation,
        }
    }

    /// A point given in child coordinates, in parent coordinates.
    pub fn point_to_parent(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.translation + self.rotation * p
    }
}

/// A rigid body's spatial inertia about a frame's origin, in that frame: mass m, first moment
/// h = m·c (c the centre of mass) and rotational inertia Ī about the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidInertia {
    /// Mass [kg].
    pub mass: f64,
    /// First moment of mass m·c [kg·m].
    pub first_moment: Vector3<f64>,
    /// Rotational inertia about the frame origin [kg·m²].
    pub rotational: Matrix3<f64>,
}

impl RigidInertia {
    /// No mass.
    pub fn zero() -> Self {
        Self { mass: 0.0, first_moment: Vector3::zeros(), rotational: Matrix3::zeros() }
    }

    /// From mass, centre of mass and the rotational inertia about the centre of mass
    /// (parallel-axis theorem: Ī = I_c − m [c]×[c]×).
    pub fn from_com(mass: f64, com: Vector3<f64>, inertia_about_com: Matrix3<f64>) -> Self {
        let cx = com.cross_matrix();
        Self { mass, first_moment: com * mass, rotational: inertia_about_com - cx * cx * mass }
    }

    /// Centre of mass (the origin when the mass is zero).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 { self.first_moment / self.mass } else { Vector3::zeros() }
    }

    /// Momentum `I·m` of a motion (or the inertial force `I·a` of an acceleration).
    pub fn apply(&self, m: &Motion) -> Force {
        Force {
            linear: m.linear * self.mass + m.angular.cross(&self.first_moment),
            angular: self.first_moment.cross(&m.linear) + self.rotational * m.angular,
        }
    }

    /// The 6×6 matrix in (linear, angular) ordering.
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let hx = self.first_moment.cross_matrix();
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * self.mass));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-hx));
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx);
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rotational);
        out
    }
}

impl std::ops::Add for RigidInertia {
    type Output = RigidInertia;
    fn add(self, o: RigidInertia) -> RigidInertia {
        RigidInertia {
            mass: self.mass + o.mass,
            first_moment: self.first_moment + o.first_moment,
            rotational: self.rotational + o.rotational,
        }
    }
}

impl std::ops::AddAssign for RigidInertia {
    fn add_assign(&mut self, o: RigidInertia) {
        *self = *self + o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector6};

    fn sample_transform() -> Transform {
        Transform {
            rotation: *Rotation3::from_euler_angles(0.3, -0.7, 1.1).matrix(),
            translation: Vector3::new(0.1, -0.2, 0.35),
        }
    }

    fn sample_inertia() -> RigidInertia {
        let i = Matrix3::new(0.02, 0.001, -0.002, 0.001, 0.03, 0.0005, -0.002, 0.0005, 0.015);
        RigidInertia::from_com(1.3, Vector3::new(0.05, -0.01, 0.12), i)
    }

    /// X as a 6×6 matrix, built column by column from `motion_to_child`.
    fn motion_matrix(x: &Transform) -> Matrix6<f64> {
        let mut out = Matrix6::zeros();
        for k in 0..6 {
            let m = Motion::from_vector(&Vector6::from_fn(|i, _| if i == k { 1.0 } else { 0.0 }));
            let c = x.motion_to_child(&m);
            out.fixed_view_mut::<3, 1>(0, k).copy_from(&c.linear);
            out.fixed_view_mut::<3, 1>(3, k).copy_from(&c.angular);
        }
        out
    }

    #[test]
    fn power_is_frame_invariant() {
        // (X m)·f_child = m·(Xᵀ f_child): the force transform is the dual of the motion one.
        let x = sample_transform();
        let m =
            Motion { linear: Vector3::new(0.3, -1.0, 0.2), angular: Vector3::new(1.5, 0.1, -0.4) };
        let f =
            Force { linear: Vector3::new(4.0, 2.0, -9.0), angular: Vector3::new(0.2, -0.3, 0.9) };
        let lhs = x.motion_to_child(&m).dot(&f);
        let rhs = m.dot(&x.force_to_parent(&f));
        assert!((lhs - rhs).abs() < 1e-12, "{lhs} vs {rhs}");
    }

    #[test]
    fn inertia_transform_is_congruence() {
        let x = sample_transform();
        let inertia = sample_inertia();
        let xm = motion_matrix(&x);
        let expected = xm.transpose() * inertia.to_matrix() * xm;
        let got = x.inertia_to_parent(&inertia).to_matrix();
        assert!((expected - got).norm() < 1e-12, "{expected} vs {got}");
    }

    #[test]
    fn apply_matches_matrix() {
        let inertia = sample_inertia();
        let m =
            Motion { linear: Vector3::new(0.3, -1.0, 0.2), angular: Vector3::new(1.5, 0.1, -0.4) };
        let v = Vector6::new(0.3, -1.0, 0.2, 1.5, 0.1, -0.4);
        assert!((inertia.apply(&m).to_vector() - inertia.to_matrix() * v).norm() < 1e-14);
    }

    #[test]
    fn inertia_matrix_is_positive_definite() {
        let eig = sample_inertia().to_matrix().symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "{eig}");
    }

    #[test]
    fn cross_products_are_dual() {
        // (v × m)·f = −m·(v ×* f)
        let v =
            Motion { linear: Vector3::new(0.1, 0.4, -0.3), angular: Vector3::new(-0.2, 0.9, 0.5) };
        let m =
            Motion { linear: Vector3::new(1.0, -2.0, 0.5), angular: Vector3::new(0.3, 0.3, -0.1) };
        let f =
            Force { linear: Vector3::new(3.0, 1.0, 2.0), angular: Vector3::new(-1.0, 0.5, 0.25) };
        let lhs = v.cross_motion(&m).dot(&f);
        let rhs = -m.dot(&v.cross_force(&f));
        assert!((lhs - rhs).abs() < 1e-12);
    }
}
