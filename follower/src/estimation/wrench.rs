//! Proprioceptive external-wrench estimation (paper Section II-C).
//!
//! The floating-base dynamics M(q)ν̇ + η(q, ν) = Sᵀτ + J(q)ᵀ F_e give, with J square and
//! invertible (block-triangular, see [`crate::model::kinematics`]):
//!
//! F̂_e = −(J(q)ᵀ)⁻¹ (Sᵀτ − η(q, ν) − M(q)ν̇)
//!
//! F̂_e = [F̂_b; F̂_c]: the wrench on the base (force and moment in B, as ν's base rows) and the
//! forces at the four foot points (in G, the ground reaction on the robot, +z pushing up). The
//! paper drops M(q)ν̇; a trotting robot needs it (the gait's own inertial forces otherwise read
//! as tens of newtons, swing feet up to 175 N: docs/decisions.md, Wrench estimator inertial
//! term), so it is an input here: pass ν̇ = 0 for the paper's form.

use crate::config::ConfigError;
use crate::estimation::filters::{Butterworth2, CutoffError};
use crate::model::kinematics::{OperationalJacobian, SingularLeg};
use crate::model::quadruped::{Matrix18, Vector18};
use nalgebra::{Matrix3, Vector3, Vector6};
use tandem_shared::robot::LEG_COUNT;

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

/// How the estimator runs: the follower configuration's `[wrench]` table, as is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchParams {
    /// Include M(q)ν̇ (ν̇ by backward difference); false is the paper's form.
    pub inertial_terms: bool,
    /// Butterworth cutoff on the base wrench [Hz]; 0: unfiltered.
    pub cutoff_hz: f64,
    /// The estimator's own bias on the base force, in B, subtracted from every estimate [N]:
    /// what a model that is not exactly the robot leaves behind (the paper's Fig. 10 shows such
    /// a pre-load). Measured once, as the mean estimate of a still stand with nothing attached;
    /// never taken at start, where it would hide a load already there (a rod's share, a
    /// payload strapped on). Zero in simulation, where the model is the robot.
    pub bias_force_n: [f64; 3],
    /// The same for the base moment about the trunk origin, in B [N·m].
    pub bias_moment_nm: [f64; 3],
}

impl Default for WrenchParams {
    /// With the inertial term, a 3 Hz low-pass and no bias (docs/decisions.md, Wrench
    /// estimator inertial term, Wrench estimator filtering and Loads present at start).
    fn default() -> Self {
        Self {
            inertial_terms: true,
            cutoff_hz: 3.0,
            bias_force_n: [0.0; 3],
            bias_moment_nm: [0.0; 3],
        }
    }
}

impl WrenchParams {
    /// Rejects a cutoff the low-pass cannot have at a tick rate of `rate_hz`.
    pub fn validate(&self, rate_hz: f64) -> Result<(), ConfigError> {
        for (key, bias) in [
            ("wrench.bias_force_n", &self.bias_force_n),
            ("wrench.bias_moment_nm", &self.bias_moment_nm),
        ] {
            if !bias.iter().all(|b| b.is_finite()) {
                return Err(ConfigError::Invalid {
                    key,
                    problem: "expected finite numbers".into(),
                });
            }
        }
        let c = self.cutoff_hz;
        if c.is_finite() && c >= 0.0 && c < rate_hz / 2.0 {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                key: "wrench.cutoff_hz",
                problem: "expected 0 (off) or a cutoff below half the control rate".into(),
            })
        }
    }
}

/// One estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WrenchEstimate {
    /// F̂_b's force, less the bias and filtered, in G [N].
    pub base_force: Vector3<f64>,
    /// F̂_b's moment about the trunk origin, less the bias and filtered, in B [N·m].
    pub base_moment: Vector3<f64>,
    /// F̂_c: the ground reaction at each foot, unfiltered (the contact detector wants it fast),
    /// in G [N].
    pub feet: [Vector3<f64>; LEG_COUNT],
}

/// The estimator of the module doc with a low-pass on the base wrench and the configured bias
/// subtracted (in B, where a model error is fixed). Whatever acts on the trunk from the first
/// tick on, a load already attached included, is estimated like any later force.
#[derive(Debug, Clone)]
pub struct WrenchEstimator {
    settings: WrenchParams,
    filter: Option<Butterworth2<6>>,
    previous_nu: Option<Vector18>,
    bias: Vector6<f64>,
    estimate: WrenchEstimate,
}

impl WrenchEstimator {
    /// An estimator updated at `rate_hz`.
    pub fn new(settings: WrenchParams, rate_hz: f64) -> Result<Self, CutoffError> {
        let filter = if settings.cutoff_hz > 0.0 {
            Some(Butterworth2::new(settings.cutoff_hz, rate_hz)?)
        } else {
            None
        };
        Ok(Self {
            settings,
            filter,
            previous_nu: None,
            bias: Vector6::new(
                settings.bias_force_n[0],
                settings.bias_force_n[1],
                settings.bias_force_n[2],
                settings.bias_moment_nm[0],
                settings.bias_moment_nm[1],
                settings.bias_moment_nm[2],
            ),
            estimate: WrenchEstimate::default(),
        })
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &WrenchEstimate {
        &self.estimate
    }

    /// One update at (q, ν) with the torque reaching the links, `dt` after the last; `rotation`
    /// is R (B to G) and `base_acceleration` the trunk origin's measured acceleration in G (the
    /// IMU's): the base's linear part of ν̇ comes from it, v̇_B = Rᵀ a − ω_B × v_B, because a
    /// difference of the estimated velocity lags and a 15 kg trunk turns every m/s² of error
    /// into 15 N; the angular and joint parts are backward differences.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        jacobian: &OperationalJacobian,
        mass_matrix: &Matrix18,
        bias: &Vector18,
        nu: &Vector18,
        torques: &[f64; 12],
        rotation: &Matrix3<f64>,
        base_acceleration: &Vector3<f64>,
        dt: f64,
    ) -> Result<&WrenchEstimate, SingularLeg> {
        let nu_dot = match self.previous_nu {
            Some(previous) if self.settings.inertial_terms => {
                let mut nu_dot = (nu - previous) / dt;
                let v_b: Vector3<f64> = nu.fixed_rows::<3>(0).into();
                let omega_b: Vector3<f64> = nu.fixed_rows::<3>(3).into();
                nu_dot
                    .fixed_rows_mut::<3>(0)
                    .copy_from(&(rotation.transpose() * base_acceleration - omega_b.cross(&v_b)));
                nu_dot
            }
            _ => Vector18::zeros(),
        };
        self.previous_nu = Some(*nu);
        let raw = external_wrench(jacobian, mass_matrix, bias, &nu_dot, torques)?;
        let mut base: Vector6<f64> = raw.fixed_rows::<6>(0).into();
        base -= self.bias;
        if let Some(filter) = &mut self.filter {
            let input: [f64; 6] = base.into();
            let mut output = [0.0; 6];
            filter.filter(&input, &mut output);
            base = Vector6::from(output);
        }
        self.estimate = WrenchEstimate {
            base_force: rotation * Vector3::new(base[0], base[1], base[2]),
            base_moment: Vector3::new(base[3], base[4], base[5]),
            feet: std::array::from_fn(|i| raw.fixed_rows::<3>(6 + 3 * i).into()),
        };
        Ok(&self.estimate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kinematics::FootPoint;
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
