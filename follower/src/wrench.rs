//! Proprioceptive external-wrench estimation (paper Section II-C).
//!
//! The floating-base dynamics M(q)ν̇ + η(q, ν) = Sᵀτ + J(q)ᵀ F_e give, with J square and
//! invertible (block-triangular, see [`crate::kinematics`]):
//!
//! F̂_e = −(J(q)ᵀ)⁻¹ (Sᵀτ − η(q, ν) − M(q)ν̇)
//!
//! F̂_e = [F̂_b; F̂_c]: the wrench on the base (force and moment in B, as ν's base rows) and the
//! forces at the four foot points (in G, the ground reaction on the robot, +z pushing up). The
//! paper drops M(q)ν̇; ecosystem.md measured that a trotting robot needs it (the gait's own
//! inertial forces otherwise read as tens of newtons, swing feet up to 175 N), so it is an input
//! here: pass ν̇ = 0 for the paper's form.

use crate::kinematics::{OperationalJacobian, SingularLeg};
use crate::quadruped::{Matrix18, Vector18};

/// F̂_e of the module doc, from the actuated torques τ (12), η(q, ν), M(q) and ν̇.
pub fn external_wrench(
    jacobian: &OperationalJacobian,
    mass_matrix: &Matrix18,
    bias: &Vector18,
    nu_dot: &Vector18,
    torques: &[f64; 12],
) -> Result<Vector18, SingularLeg> {
    let mut generalized = -bias - mass_matrix * nu_dot;
    for (j, tau) in torques.iter().enumerate() {
        generalized[6 + j] += tau;
    }
    Ok(-jacobian.solve_transpose(&generalized)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::FootPoint;
    use crate::{Configuration, Quadruped, Vector12};
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn recovers_the_forces_that_produced_the_motion() {
        // Build τ from chosen contact forces and accelerations by the dynamics themselves, then
        // read the forces back: Sᵀτ = Mν̇ + η − Jᵀ F.
        let model = Quadruped::go2();
        let joints = Vector12::from_fn(|i, _| [0.1, 0.8, -1.7][i % 3]);
        let config = Configuration {
            position: Vector3::new(0.0, 0.0, 0.3),
            orientation: UnitQuaternion::from_euler_angles(0.05, -0.1, 0.4),
            joints,
        };
        let jac = OperationalJacobian::new(&model, &config, FootPoint::Contact);
        let nu = Vector18::from_fn(|i, _| 0.1 * (i as f64).sin());
        let nu_dot = Vector18::from_fn(|i, _| 0.5 * (i as f64 * 0.7).cos());
        let mut wanted = Vector18::zeros();
        for i in 0..4 {
            wanted.fixed_rows_mut::<3>(6 + 3 * i).copy_from(&Vector3::new(
                2.0,
                -1.0,
                37.0 + i as f64,
            ));
        }
        let m = model.mass_matrix(&config);
        let eta = model.nonlinear_effects(&config, &nu);
        // Only joint torques act, so the base rows of Mν̇ + η − Jᵀ F_e must vanish: J's base block
        // is I₆, so the base wrench that makes them vanish is known in closed form.
        let dynamics = m * nu_dot + eta;
        let feet_only = jac.apply_transpose(&wanted);
        for r in 0..6 {
            wanted[r] = dynamics[r] - feet_only[r];
        }
        let generalized = dynamics - jac.apply_transpose(&wanted);
        assert!(generalized.fixed_rows::<6>(0).norm() < 1e-9);
        let torques: [f64; 12] = std::array::from_fn(|j| generalized[6 + j]);
        let estimate = external_wrench(&jac, &m, &eta, &nu_dot, &torques).unwrap();
        assert!((estimate - wanted).norm() < 1e-9, "{}", estimate - wanted);
        // The paper's form (ν̇ = 0) misses exactly the inertial forces (Jᵀ)⁻¹ M ν̇.
        let paper = external_wrench(&jac, &m, &eta, &Vector18::zeros(), &torques).unwrap();
        let inertial = jac.solve_transpose(&(m * nu_dot)).unwrap();
        assert!((wanted - paper - inertial).norm() < 1e-9);
    }
}
