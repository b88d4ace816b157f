//! Leg control: joint torques from the reactive QP's contact forces and the swing trajectories,
//! then the guards every command passes before it reaches a motor.
//!
//! - A stance leg i realises the ground reaction f_i (on the robot, in G) at its contact point:
//!   τ_i = −J_iᵀ Rᵀ f_i + g_i(q), with J_i the leg Jacobian of the calf point at the contact in B,
//!   R the base rotation and g_i the leg's part of η(q, 0) (its own links' weight). The minus sign:
//!   to receive f_i from the ground the foot pushes with −f_i (the other sign falls at once:
//!   docs/decisions.md, Stance-leg force sign).
//! - A swing leg follows its target by Cartesian impedance in G with the target's acceleration as
//!   feed-forward through the leg's operational-space inertia Λ_i = (J_i M_ii⁻¹ J_iᵀ)⁻¹ (M_ii the
//!   leg's 3×3 joint block of M(q)): τ_i = J_iᵀ [Rᵀ (K_p (p_d − p) + K_d (v_d − v)) + Λ_i Rᵀ a_d]
//!   + g_i(q), where p, v are the foot point's world position and velocity.
//! - Guards: near a joint limit a spring pushes back (and no torque drives further in); every
//!   torque is clamped to its motor's limit. A command that is not finite is replaced by
//!   [`damping`], which holds no position and only resists motion.

use crate::Quadruped;
use crate::config::{ConfigError, check, non_negative};
use crate::locomotion::swing::{FootTarget, SwingParams};
use crate::model::kinematics::OperationalJacobian;
use crate::model::quadruped::{Matrix18, Vector12, Vector18};
use nalgebra::{Matrix3, Vector3};
use tandem_shared::command::JointCommand;
use tandem_shared::robot::LEG_COUNT;

/// The follower configuration's `[leg]` table: the guards and the friction feed-forward.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegParams {
    /// Distance from a joint limit where the guard starts pushing back [rad].
    pub joint_limit_margin_rad: f64,
    /// Stiffness of the joint-limit guard [N·m/rad].
    pub joint_limit_stiffness: f64,
    /// Fraction of each motor's torque limit the controller may use.
    pub torque_limit_fraction: f64,
    /// Fraction of the model's joint damping and friction loss fed forward.
    pub friction_compensation: f64,
}

impl Default for LegParams {
    fn default() -> Self {
        Self {
            joint_limit_margin_rad: 0.05,
            joint_limit_stiffness: 100.0,
            torque_limit_fraction: 1.0,
            friction_compensation: 1.0,
        }
    }
}

impl LegParams {
    /// Checks the guard and the fractions, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            non_negative(self.joint_limit_margin_rad),
            "leg.joint_limit_margin_rad",
            "expected ≥ 0",
        )?;
        check(
            non_negative(self.joint_limit_stiffness),
            "leg.joint_limit_stiffness",
            "expected ≥ 0",
        )?;
        check(
            self.torque_limit_fraction > 0.0 && self.torque_limit_fraction <= 1.0,
            "leg.torque_limit_fraction",
            "expected in (0, 1]",
        )?;
        check(
            (0.0..=1.0).contains(&self.friction_compensation),
            "leg.friction_compensation",
            "expected in [0, 1]",
        )
    }
}

/// What one leg is asked to do this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LegTask {
    /// Realise this ground reaction force on the robot (G) [N].
    Stance(Vector3<f64>),
    /// Follow this foot target (G).
    Swing(FootTarget),
}

/// The base and joint state the torques are computed at.
#[derive(Debug, Clone, Copy)]
pub struct LegState<'a> {
    /// J(q) at the feet's contact points.
    pub jacobian: &'a OperationalJacobian,
    /// Trunk-origin position in G.
    pub base_position: Vector3<f64>,
    /// Trunk-origin velocity in G.
    pub base_velocity: Vector3<f64>,
    /// Angular velocity in B.
    pub base_angular_velocity: Vector3<f64>,
    /// Joint rates.
    pub joint_velocity: &'a Vector12,
    /// M(q).
    pub mass_matrix: &'a Matrix18,
    /// η(q, 0).
    pub gravity: &'a Vector18,
}

impl LegState<'_> {
    /// A foot point's position and velocity in G.
    pub fn foot(&self, leg: usize) -> (Vector3<f64>, Vector3<f64>) {
        let j = self.jacobian;
        let p = j.points[leg];
        let qd = self.joint_velocity.fixed_rows::<3>(3 * leg);
        let relative = self.base_angular_velocity.cross(&p) + j.legs[leg] * qd;
        (self.base_position + j.rotation * p, self.base_velocity + j.rotation * relative)
    }
}

/// Joint rates below this count as "at rest" for the dry-friction model [rad/s].
const FRICTION_SMOOTHING_RADPS: f64 = 0.1;

/// The model's passive joint torque at joint rate `rate`: viscous damping plus dry friction
/// (smoothed through zero), which the motor torque must overcome.
pub fn passive_torque(model: &Quadruped, joint: usize, rate: f64) -> f64 {
    let link = &model.legs[joint / 3].links[joint % 3];
    link.damping * rate + link.friction_loss * (rate / FRICTION_SMOOTHING_RADPS).tanh()
}

/// The torques of the four legs' tasks (before the guards), plus `friction_compensation` of the
/// model's passive joint torque: for a swing leg at the joint rates its target asks for (feeding
/// the wanted motion forward), for a stance leg at the measured rates (so that a body pushed
/// sideways over planted feet is not rolled by the joints' damping; the wrench estimator
/// subtracts the same passive torque, so the estimate stays consistent).
pub fn leg_torques(
    model: &Quadruped,
    swing: &SwingParams,
    friction_compensation: f64,
    state: &LegState<'_>,
    tasks: &[LegTask; LEG_COUNT],
    torques: &mut [f64; 12],
) {
    let r = state.jacobian.rotation;
    for (leg, task) in tasks.iter().enumerate() {
        let jac = state.jacobian.legs[leg];
        let joint_rate = match task {
            LegTask::Stance(_) => state.joint_velocity.fixed_rows::<3>(3 * leg).into(),
            LegTask::Swing(target) => {
                let p = state.jacobian.points[leg];
                let relative = r.transpose() * (target.velocity - state.base_velocity)
                    - state.base_angular_velocity.cross(&p);
                jac.try_inverse().map_or(Vector3::zeros(), |inv| inv * relative)
            }
        };
        let force_b = match task {
            LegTask::Stance(f) => -(r.transpose() * f),
            LegTask::Swing(target) => {
                let (p, v) = state.foot(leg);
                let pd = (target.position - p) * swing.kp + (target.velocity - v) * swing.kd;
                let m_leg: Matrix3<f64> =
                    state.mass_matrix.fixed_view::<3, 3>(6 + 3 * leg, 6 + 3 * leg).into();
                let feed_forward = m_leg
                    .try_inverse()
                    .map(|m_inv| jac * m_inv * jac.transpose())
                    .and_then(|inv_lambda| inv_lambda.try_inverse())
                    .map_or(Vector3::zeros(), |lambda| {
                        lambda * (r.transpose() * target.acceleration)
                    });
                r.transpose() * pd + feed_forward
            }
        };
        let tau = jac.transpose() * force_b;
        for k in 0..3 {
            let passive = passive_torque(model, 3 * leg + k, joint_rate[k]);
            torques[3 * leg + k] =
                tau[k] + state.gravity[6 + 3 * leg + k] + friction_compensation * passive;
        }
    }
}

/// Applies the joint-limit guard and the torque limits in place.
pub fn guard(model: &Quadruped, leg: &LegParams, q: &[f64; 12], torques: &mut [f64; 12]) {
    for (j, tau) in torques.iter_mut().enumerate() {
        let limit = &model.limits[j];
        let below = limit.lower + leg.joint_limit_margin_rad - q[j];
        let above = q[j] - (limit.upper - leg.joint_limit_margin_rad);
        if below > 0.0 {
            *tau = tau.max(0.0) + leg.joint_limit_stiffness * below;
        } else if above > 0.0 {
            *tau = tau.min(0.0) - leg.joint_limit_stiffness * above;
        }
        let max = limit.torque * leg.torque_limit_fraction;
        *tau = tau.clamp(-max, max);
    }
}

/// Writes pure torque commands (no motor-side PD).
pub fn torque_command(torques: &[f64; 12], command: &mut JointCommand) {
    *command = JointCommand::OFF;
    command.effort = *torques;
}

/// The fallback: every motor damps its joint with `kd` and holds nothing.
pub fn damping(kd: f64) -> JointCommand {
    JointCommand { kd: [kd; 12], ..JointCommand::OFF }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Configuration;
    use crate::model::kinematics::FootPoint;

    fn stand() -> (Quadruped, Configuration) {
        let model = Quadruped::go2();
        let joints = Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
        (model, Configuration::level(joints))
    }

    /// The standing Go2 at rest: its model and what a [`LegState`] borrows (J, M, η(q, 0), q̇).
    fn at_rest() -> (Quadruped, OperationalJacobian, Matrix18, Vector18, Vector12) {
        let (model, config) = stand();
        let jac = OperationalJacobian::new(&model, &config, FootPoint::Contact);
        let (m, g) = (model.mass_matrix(&config), model.gravity_forces(&config));
        (model, jac, m, g, Vector12::zeros())
    }

    fn state<'a>(
        jac: &'a OperationalJacobian,
        m: &'a Matrix18,
        g: &'a Vector18,
        qd: &'a Vector12,
    ) -> LegState<'a> {
        LegState {
            jacobian: jac,
            base_position: Vector3::zeros(),
            base_velocity: Vector3::zeros(),
            base_angular_velocity: Vector3::zeros(),
            joint_velocity: qd,
            mass_matrix: m,
            gravity: g,
        }
    }

    #[test]
    fn stance_torques_realise_the_force_by_virtual_work() {
        // For any joint motion δq, τᵀδq = (−f)ᵀ δp_foot + gᵀδq: the torques do the work of
        // pushing the ground with −f, plus the gravity compensation.
        let (model, jac, m, g, qd) = at_rest();
        let state = state(&jac, &m, &g, &qd);
        let forces = [
            Vector3::new(3.0, -2.0, 40.0),
            Vector3::new(-1.0, 0.5, 30.0),
            Vector3::new(0.0, 4.0, 35.0),
            Vector3::new(2.0, 2.0, 38.0),
        ];
        let tasks = forces.map(LegTask::Stance);
        let mut tau = [0.0; 12];
        leg_torques(
            &model,
            &SwingParams { apex_m: 0.0, kp: 0.0, kd: 0.0 },
            1.0,
            &state,
            &tasks,
            &mut tau,
        );
        for leg in 0..4 {
            let dq = Vector3::new(0.3, -0.7, 0.2);
            let dp = jac.rotation * jac.legs[leg] * dq;
            let work: f64 = (0..3).map(|k| (tau[3 * leg + k] - g[6 + 3 * leg + k]) * dq[k]).sum();
            assert!((work - (-forces[leg]).dot(&dp)).abs() < 1e-9);
        }
    }

    #[test]
    fn swing_torques_pull_the_foot_to_its_target() {
        let (model, jac, m, g, qd) = at_rest();
        let state = state(&jac, &m, &g, &qd);
        let swing = SwingParams { apex_m: 0.05, kp: 500.0, kd: 15.0 };
        let (foot, _) = state.foot(0);
        let offset = Vector3::new(0.02, -0.01, 0.03);
        let target = FootTarget {
            position: foot + offset,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        };
        let mut tau = [0.0; 12];
        let tasks = [
            LegTask::Swing(target),
            LegTask::Stance(Vector3::zeros()),
            LegTask::Stance(Vector3::zeros()),
            LegTask::Stance(Vector3::zeros()),
        ];
        leg_torques(&model, &swing, 1.0, &state, &tasks, &mut tau);
        // The leg's joint acceleration (base held) moves the foot towards the target.
        let m_leg: Matrix3<f64> = m.fixed_view::<3, 3>(6, 6).into();
        let tau_net = Vector3::new(tau[0] - g[6], tau[1] - g[7], tau[2] - g[8]);
        let foot_acceleration = jac.legs[0] * m_leg.try_inverse().unwrap() * tau_net;
        assert!(foot_acceleration.dot(&offset) > 0.0);
        // With the stiffness alone the foot is pushed by exactly K_p · offset.
        let expected = jac.legs[0].transpose() * (offset * 500.0);
        assert!((tau_net - expected).norm() < 1e-9);
    }

    #[test]
    fn guards_clamp_and_push_back_from_limits() {
        let (model, _) = stand();
        let leg = LegParams {
            joint_limit_margin_rad: 0.05,
            joint_limit_stiffness: 100.0,
            torque_limit_fraction: 1.0,
            friction_compensation: 1.0,
        };
        let mut q = [0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8];
        q[2] = model.limits[2].lower + 0.01; // calf near its lower limit
        let mut tau = [1e4; 12];
        tau[2] = -30.0; // would drive the calf further in
        guard(&model, &leg, &q, &mut tau);
        assert!((tau[2] - 100.0 * 0.04).abs() < 1e-9, "pushed back, not further in");
        for j in [0, 1, 3] {
            assert_eq!(tau[j], model.limits[j].torque);
        }
        let d = damping(2.0);
        let torque = d.torques(&q, &[1.0; 12]);
        assert!(torque.iter().all(|&t| t == -2.0));
    }
}
