//! Base estimation (paper Section II-C and the state estimator it runs on): joint-signal
//! [`filters`], the [`wrench`] estimator, probabilistic [`contact`] detection (Bledt et al.,
//! ICRA 2018) and the Cheetah-3 Kalman filter [`estimator`] of the trunk position, velocity and
//! feet.

pub mod contact;
pub mod estimator;
pub mod filters;
pub mod wrench;

use crate::config::FollowerConfig;
use crate::estimation::contact::{ContactDetector, ContactEstimate, LegContactInput};
use crate::estimation::estimator::{
    EstimatorInput, EstimatorOutput, LegMeasurement, StateEstimator,
};
use crate::estimation::filters::{Butterworth2, CutoffError};
use crate::estimation::wrench::{WrenchEstimate, WrenchEstimator};
use crate::locomotion::gait::{GaitSchedule, LegPhase};
use crate::locomotion::leg_control;
use crate::model::kinematics::{FootPoint, OperationalJacobian};
use crate::port::Sensors;
use crate::{Configuration, Matrix18, Quadruped, Vector12, Vector18};
use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use tandem_shared::robot::LEG_COUNT;

/// Tilt beyond which the robot is taken as fallen and only damping is safe [rad].
pub const FALLEN_TILT_RAD: f64 = 1.0;

/// Why the tick could make no command (the follower then damps).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickFault {
    /// A sensor reading is not finite.
    NonFiniteSensors,
    /// Roll or pitch beyond [`FALLEN_TILT_RAD`].
    Fallen,
    /// A leg Jacobian is singular, so the wrench estimator has no answer.
    SingularLeg,
    /// The Kalman filter refused its input.
    Estimator,
    /// The reactive QP's forces are not finite.
    NonFiniteForces,
    /// The leg torques are not finite.
    NonFiniteTorques,
    /// The joint command is not finite.
    NonFiniteCommand,
}

/// The base estimation stage's output: the robot's state as the rest of the tick uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseEstimate {
    /// Filtered joint angles [rad].
    pub joint_position: [f64; 12],
    /// Filtered joint velocities [rad/s].
    pub joint_velocity: Vector12,
    /// Trunk orientation (B to G), from the IMU.
    pub orientation: UnitQuaternion<f64>,
    /// The same as a matrix R.
    pub rotation: Matrix3<f64>,
    /// Roll, pitch and yaw of the orientation (yaw as measured, not unwrapped) [rad].
    pub rpy: Vector3<f64>,
    /// Angular velocity in B [rad/s].
    pub angular_velocity_base: Vector3<f64>,
    /// Angular velocity in G [rad/s].
    pub angular_velocity: Vector3<f64>,
    /// J(q) at the feet's contact points.
    pub jacobian: OperationalJacobian,
    /// M(q).
    pub mass_matrix: Matrix18,
    /// The gravity part of η(q).
    pub gravity: Vector18,
    /// The wrench estimator's foot forces and base wrench.
    pub wrench: WrenchEstimate,
    /// Sum of the estimated normal foot forces (unfiltered) [N].
    pub total_normal_n: f64,
    /// The contact detector's estimate.
    pub contact: ContactEstimate,
    /// Which legs are controlled as stance legs: scheduled, or touched down early.
    pub stance: [bool; LEG_COUNT],
    /// The Kalman filter's trunk position, velocity and feet (G).
    pub state: EstimatorOutput,
    /// The whole robot's centre of mass in B [m].
    pub com_in_base: Vector3<f64>,
    /// The centre of mass in G [m].
    pub com: Vector3<f64>,
    /// Its velocity in G [m/s].
    pub com_velocity: Vector3<f64>,
}

impl BaseEstimate {
    /// A foot's contact point in G [m].
    pub fn contact_point(&self, leg: usize) -> Vector3<f64> {
        self.state.position + self.jacobian.rotation * self.jacobian.points[leg]
    }
}

/// The base estimation stage: IMU to base, joint filters, the wrench estimator (paper Section
/// II-C), contact detection and the Kalman filter, which trusts a foot only while it
/// is a stance leg whose contact is detected.
pub struct BaseEstimation {
    imu_in_base: Isometry3<f64>,
    position_filter: Option<Butterworth2<12>>,
    velocity_filter: Option<Butterworth2<12>>,
    torque_filter: Option<Butterworth2<12>>,
    wrench: WrenchEstimator,
    contact: ContactDetector,
    estimator: Option<StateEstimator>,
    estimator_params: crate::estimation::estimator::EstimatorParams,
    estimate: Option<BaseEstimate>,
}

impl BaseEstimation {
    /// The stage for a follower configured by `config`, its IMU mounted at `imu_in_base`.
    pub fn new(config: &FollowerConfig, imu_in_base: Isometry3<f64>) -> Result<Self, CutoffError> {
        let rate = config.control.rate_hz;
        let filter = |hz: f64| -> Result<Option<Butterworth2<12>>, CutoffError> {
            Ok(if hz > 0.0 { Some(Butterworth2::new(hz, rate)?) } else { None })
        };
        Ok(Self {
            imu_in_base,
            position_filter: filter(config.filters.joint_position_hz)?,
            velocity_filter: filter(config.filters.joint_velocity_hz)?,
            torque_filter: filter(config.filters.joint_torque_hz)?,
            wrench: WrenchEstimator::new(config.wrench, rate)?,
            contact: ContactDetector::new(config.contact),
            estimator: None,
            estimator_params: config.estimator,
            estimate: None,
        })
    }

    /// One tick, `dt` after the last.
    pub fn update(
        &mut self,
        model: &Quadruped,
        sensors: &Sensors,
        schedule: &GaitSchedule,
        dt: f64,
    ) -> Result<&BaseEstimate, TickFault> {
        // Filtered joint signals.
        let mut q = sensors.joints.position;
        let mut qd = sensors.joints.velocity;
        let mut tau = sensors.joints.torque;
        for (filter, signal) in [
            (&mut self.position_filter, &mut q),
            (&mut self.velocity_filter, &mut qd),
            (&mut self.torque_filter, &mut tau),
        ] {
            if let Some(f) = filter {
                let raw = *signal;
                f.filter(&raw, signal);
            }
        }

        // Orientation and angular velocity of the base from the IMU.
        let site = self.imu_in_base;
        let orientation: UnitQuaternion<f64> = sensors.imu.orientation * site.rotation.inverse();
        let rotation = orientation.to_rotation_matrix().into_inner();
        let omega_b = site.rotation * sensors.imu.angular_velocity;
        let (roll, pitch, yaw) = orientation.euler_angles();
        if roll.abs() > FALLEN_TILT_RAD || pitch.abs() > FALLEN_TILT_RAD {
            return Err(TickFault::Fallen);
        }
        // Trunk-origin acceleration: the IMU's specific force less gravity and the centripetal
        // acceleration of the IMU's lever arm (the angular-acceleration term is left out).
        let lever = site.translation.vector;
        let accel_b =
            site.rotation * sensors.imu.specific_force - omega_b.cross(&omega_b.cross(&lever));
        let acceleration = rotation * accel_b - Vector3::new(0.0, 0.0, model.gravity);

        let joints = Vector12::from(q);
        let qd_v = Vector12::from(qd);
        let params = self.estimator_params;
        let estimator = self.estimator.get_or_insert_with(|| {
            // Start on the ground: the trunk above the mean foot height, at the origin in x, y.
            let config = Configuration { position: Vector3::zeros(), orientation, joints };
            let jac = OperationalJacobian::new(model, &config, FootPoint::Contact);
            let feet_rel = jac.points.map(|p| rotation * p);
            let height = -feet_rel.iter().map(|p| p.z).sum::<f64>() / 4.0;
            let position = Vector3::new(0.0, 0.0, height);
            StateEstimator::new(params, position, feet_rel.map(|p| p + position))
        });
        let previous = *estimator.output();
        let config = Configuration { position: previous.position, orientation, joints };
        let jac = OperationalJacobian::new(model, &config, FootPoint::Contact);
        let centres = OperationalJacobian::new(model, &config, FootPoint::Centre);

        // Foot forces by the wrench estimator, inertial term included.
        let mut nu = Vector18::zeros();
        nu.fixed_rows_mut::<3>(0).copy_from(&(rotation.transpose() * previous.velocity));
        nu.fixed_rows_mut::<3>(3).copy_from(&omega_b);
        nu.fixed_rows_mut::<12>(6).copy_from(&qd_v);
        let mass_matrix = model.mass_matrix(&config);
        let bias = model.nonlinear_effects(&config, &nu);
        let gravity = model.gravity_forces(&config);
        // The torque that reaches the links: the motors' less the joints' passive damping and
        // friction.
        let net_torque: [f64; 12] =
            std::array::from_fn(|j| tau[j] - leg_control::passive_torque(model, j, qd[j]));
        let wrench = *self
            .wrench
            .update(&jac, &mass_matrix, &bias, &nu, &net_torque, &rotation, &acceleration, dt)
            .map_err(|_| TickFault::SingularLeg)?;

        // Contact detection, then the estimator with feet trusted by contact.
        let contact_inputs: [LegContactInput; LEG_COUNT] = std::array::from_fn(|i| {
            let (scheduled_stance, progress) = match schedule.phases[i] {
                // Standing is the middle of an endless stance.
                LegPhase::Stance(_) if schedule.standing => (true, 0.5),
                LegPhase::Stance(c) => (true, c),
                LegPhase::Swing(c) => (false, c),
            };
            LegContactInput {
                scheduled_stance,
                progress,
                foot_height_m: previous.position.z + (rotation * jac.points[i]).z,
                normal_force_n: wrench.feet[i].z,
            }
        });
        let contact = *self.contact.update(&contact_inputs);
        let stance: [bool; LEG_COUNT] = std::array::from_fn(|i| match schedule.phases[i] {
            LegPhase::Stance(_) => true,
            LegPhase::Swing(_) => contact.early_touchdown[i],
        });
        let legs: [LegMeasurement; LEG_COUNT] = std::array::from_fn(|i| {
            let qd_leg = qd_v.fixed_rows::<3>(3 * i);
            let material = jac.legs[i] * qd_leg;
            LegMeasurement {
                position_in_base: jac.points[i],
                velocity_in_base: material,
                roll_velocity_in_base: centres.legs[i] * qd_leg - material,
                // Trusted while it is a stance leg whose contact is detected: a scheduled-stance
                // foot slips in hard pushes (docs/decisions.md, Estimator contact trust). A
                // fractional trust would inflate a planted foot's noise by
                // (1 − w)·swing_noise_scale, so it is all or nothing.
                trust: if stance[i] && contact.contact[i] { 1.0 } else { 0.0 },
            }
        });
        let state = *estimator
            .update(&EstimatorInput {
                dt,
                orientation,
                angular_velocity_base: omega_b,
                acceleration_world: acceleration,
                legs,
            })
            .map_err(|_| TickFault::Estimator)?;
        let omega = rotation * omega_b;
        let com_in_base = model.com_in_base(&joints);
        Ok(self.estimate.insert(BaseEstimate {
            joint_position: q,
            joint_velocity: qd_v,
            orientation,
            rotation,
            rpy: Vector3::new(roll, pitch, yaw),
            angular_velocity_base: omega_b,
            angular_velocity: omega,
            jacobian: jac,
            mass_matrix,
            gravity,
            total_normal_n: wrench.feet.iter().map(|f| f.z).sum(),
            wrench,
            contact,
            stance,
            state,
            com_in_base,
            com: state.position + rotation * com_in_base,
            com_velocity: state.velocity + omega.cross(&(rotation * com_in_base)),
        }))
    }
}
