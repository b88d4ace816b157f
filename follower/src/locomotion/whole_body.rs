//! The whole-body stage of the tick (paper Section III, Eq. `didc_optimization`): the feedback
//! wrench τ_b on the base, the reactive QP that blends it with the MPC's forces under exact
//! friction cones (solved by GPGD), then leg control: stance legs realise their forces, swing
//! legs follow their targets, and the guards clamp every torque.

use crate::compliance::base_planner::BaseReference;
use crate::config::FollowerConfig;
use crate::estimation::{BaseEstimate, TickFault};
use crate::locomotion::gait_planning::LegPlan;
use crate::locomotion::leg_control::LegParams;
use crate::locomotion::leg_control::{self, LegState, LegTask};
use crate::locomotion::mpc::MpcSettings;
use crate::locomotion::reactive_qp::{
    FeedbackGains, FeedbackLaw, FeedbackState, FeedbackTarget, FrictionCone, Gpgd, GpgdSettings,
    QpWeights, ReactiveQp, wrench_map,
};
use crate::locomotion::swing::SwingParams;
use crate::{Quadruped, Vector12};
use nalgebra::Vector3;
use tandem_shared::command::JointCommand;
use tandem_shared::robot::LEG_COUNT;

/// The whole-body stage.
pub struct WholeBody {
    feedback: FeedbackLaw,
    qp: Gpgd,
    weights: QpWeights,
    cone: FrictionCone,
    swing: SwingParams,
    leg: LegParams,
    qp_unconverged: u64,
}

impl WholeBody {
    /// The stage for a follower configured by `config`, with the mass and trunk inertia the
    /// MPC plans with.
    pub fn new(config: &FollowerConfig, mpc: &MpcSettings) -> Self {
        let q = &config.qp;
        Self {
            feedback: FeedbackLaw {
                gains: FeedbackGains {
                    kp_linear: q.kp_linear.into(),
                    kd_linear: q.kd_linear.into(),
                    kp_angular: q.kp_angular.into(),
                    kd_angular: q.kd_angular.into(),
                },
                mass_kg: mpc.mass,
                inertia: mpc.inertia,
                gravity: mpc.gravity,
            },
            qp: Gpgd::new(GpgdSettings::new(q)),
            weights: QpWeights::diagonal(q.wrench_weights, q.force_weight, q.mpc_weight),
            cone: FrictionCone {
                friction: config.ground.friction,
                max_normal_force: q.max_normal_force_n,
            },
            swing: config.swing.clone(),
            leg: config.leg.clone(),
            qp_unconverged: 0,
        }
    }

    /// Reactive QP solves that did not converge within the iteration cap.
    pub fn qp_unconverged(&self) -> u64 {
        self.qp_unconverged
    }

    /// Writes the joint command that realises `legs` for the base at `estimate` steered to
    /// `reference`; an error leaves `command` as it was.
    pub fn command(
        &mut self,
        model: &Quadruped,
        estimate: &BaseEstimate,
        reference: &BaseReference,
        legs: &LegPlan,
        command: &mut JointCommand,
    ) -> Result<(), TickFault> {
        let target = FeedbackTarget {
            com: Vector3::new(reference.position.x, reference.position.y, legs.com_height_m),
            com_velocity: Vector3::new(reference.velocity.x, reference.velocity.y, 0.0),
            com_acceleration: Vector3::new(reference.acceleration.x, reference.acceleration.y, 0.0),
            yaw: reference.yaw,
            yaw_rate: reference.yaw_rate,
        };
        let state = FeedbackState {
            rotation: estimate.rotation,
            angular_velocity_base: estimate.angular_velocity_base,
            com: estimate.com,
            com_velocity: estimate.com_velocity,
            com_in_base: estimate.com_in_base,
            external_force_z_n: estimate.wrench.base_force.z,
        };
        let mut mpc_forces = Vector12::zeros();
        for i in 0..LEG_COUNT {
            if estimate.stance[i] {
                mpc_forces.fixed_rows_mut::<3>(3 * i).copy_from(&legs.mpc_forces[i]);
            }
        }
        let problem = ReactiveQp {
            wrench_map: wrench_map(&estimate.jacobian),
            desired_wrench: self.feedback.wrench(&state, &target),
            mpc_forces,
            weights: self.weights,
            cone: self.cone,
            stance: estimate.stance,
        };
        let solution = self.qp.solve(&problem);
        if !solution.converged() {
            self.qp_unconverged += 1;
        }
        if !solution.forces.iter().all(|f| f.is_finite()) {
            return Err(TickFault::NonFiniteForces);
        }
        let mut tasks = legs.tasks;
        for i in 0..LEG_COUNT {
            if estimate.stance[i] {
                tasks[i] = LegTask::Stance(solution.forces.fixed_rows::<3>(3 * i).into());
            }
        }

        let state = LegState {
            jacobian: &estimate.jacobian,
            base_position: estimate.state.position,
            base_velocity: estimate.state.velocity,
            base_angular_velocity: estimate.angular_velocity_base,
            joint_velocity: &estimate.joint_velocity,
            mass_matrix: &estimate.mass_matrix,
            gravity: &estimate.gravity,
        };
        let mut torques = [0.0; 12];
        leg_control::leg_torques(
            model,
            &self.swing,
            self.leg.friction_compensation,
            &state,
            &tasks,
            &mut torques,
        );
        leg_control::guard(model, &self.leg, &estimate.joint_position, &mut torques);
        if !torques.iter().all(|t| t.is_finite()) {
            return Err(TickFault::NonFiniteTorques);
        }
        leg_control::torque_command(&torques, command);
        Ok(())
    }
}
