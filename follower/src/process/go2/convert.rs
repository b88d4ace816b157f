//! The Go2's messages as the follower's values: `LowState` into [`Sensors`], a [`JointCommand`]
//! into a signed `LowCmd`, through the motor order of `tandem_shared::go2` (the SDK's FR, FL,
//! RR, RL against tandem's FL, FR, RL, RR), and the guards a command passes on its way out.

use crate::model::RobotModel;
use crate::port::{ImuReading, JointReadings, Sensors};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use tandem_shared::command::JointCommand;
use tandem_shared::go2::{self, MODE_SERVO};
use tandem_shared::msg::unitree_go::{LowCmd, LowState};
use tandem_shared::robot::{JOINT_COUNT, JOINT_NAMES, LEG_COUNT};

/// A command or a reading the robot must not act on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GuardError {
    /// A command value that is not finite (never sent: the robot is damped instead).
    #[error("the joint command for {joint} is not finite")]
    NonFinite {
        /// The joint's name.
        joint: &'static str,
    },
    /// A joint measured beyond its range by more than the margin.
    #[error("{joint} is at {angle_rad:.3} rad, beyond its range [{lower:.3}, {upper:.3}] rad")]
    JointLimit {
        /// The joint's name.
        joint: &'static str,
        /// The measured angle [rad].
        angle_rad: f64,
        /// The range [rad].
        lower: f64,
        /// The range [rad].
        upper: f64,
    },
    /// A joint measured faster than its velocity limit.
    #[error("{joint} turns at {rate:.2} rad/s, beyond its limit of {limit:.2} rad/s")]
    Velocity {
        /// The joint's name.
        joint: &'static str,
        /// The measured rate [rad/s].
        rate: f64,
        /// The limit [rad/s].
        limit: f64,
    },
}

/// The joint limits the guards hold the robot to, in tandem's joint order, from the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Position range [rad].
    pub range: [(f64, f64); JOINT_COUNT],
    /// Velocity limit [rad/s].
    pub velocity: [f64; JOINT_COUNT],
    /// Torque limit [N·m].
    pub torque: [f64; JOINT_COUNT],
}

impl JointLimits {
    /// The limits of `model`'s 12 hinges (in tandem's joint order, as the model lists them).
    pub fn of(model: &RobotModel) -> Self {
        let mut limits = Self { range: [(0.0, 0.0); 12], velocity: [0.0; 12], torque: [0.0; 12] };
        for (i, (_, joint)) in model.hinges().take(JOINT_COUNT).enumerate() {
            limits.range[i] = joint.range;
            limits.velocity[i] = joint.velocity_limit;
            limits.torque[i] = joint.torque_limit;
        }
        limits
    }

    /// Checks measured joints: beyond a range by more than `margin_rad`, or faster than the
    /// velocity limit times `velocity_factor`, is an error naming the joint.
    pub fn check_readings(
        &self,
        joints: &JointReadings,
        margin_rad: f64,
        velocity_factor: f64,
    ) -> Result<(), GuardError> {
        for i in 0..JOINT_COUNT {
            let (lower, upper) = self.range[i];
            let angle_rad = joints.position[i];
            if angle_rad < lower - margin_rad || angle_rad > upper + margin_rad {
                return Err(GuardError::JointLimit {
                    joint: JOINT_NAMES[i],
                    angle_rad,
                    lower,
                    upper,
                });
            }
            let limit = self.velocity[i] * velocity_factor;
            if joints.velocity[i].abs() > limit {
                let rate = joints.velocity[i];
                return Err(GuardError::Velocity { joint: JOINT_NAMES[i], rate, limit });
            }
        }
        Ok(())
    }
}

/// The follower's sensors from a `LowState` received at `time_s` on the port's clock: joints
/// and motor temperatures from the 12 leg slots in tandem's order, the IMU (the quaternion is w
/// first on the wire), the foot force sensors. The foot sensors' leg order is not documented;
/// they are taken in the motor slots' leg order (FR, FL, RR, RL), as everything else in the
/// message is.
pub fn sensors(state: &LowState, time_s: f64) -> Sensors {
    let slot = |joint: usize| &state.motor_state[go2::sdk_slot(joint)];
    let imu = &state.imu_state;
    let [w, x, y, z] = imu.quaternion.map(f64::from);
    let vector = |v: [f32; 3]| Vector3::from(v.map(f64::from));
    Sensors {
        time_s,
        joints: JointReadings {
            position: std::array::from_fn(|j| f64::from(slot(j).q)),
            velocity: std::array::from_fn(|j| f64::from(slot(j).dq)),
            torque: std::array::from_fn(|j| f64::from(slot(j).tau_est)),
        },
        imu: ImuReading {
            // A zero or NaN quaternion stays non-finite and is caught where sensors enter the
            // tick.
            orientation: UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z).normalize()),
            angular_velocity: vector(imu.gyroscope),
            specific_force: vector(imu.accelerometer),
        },
        foot_force: std::array::from_fn(|leg| f64::from(state.foot_force[sdk_leg(leg)])),
        motor_temperature_c: std::array::from_fn(|j| f64::from(slot(j).temperature)),
    }
}

/// The SDK's leg index (FR, FL, RR, RL) of tandem's leg `leg` (FL, FR, RL, RR): its hip's slot
/// over three.
fn sdk_leg(leg: usize) -> usize {
    debug_assert!(leg < LEG_COUNT);
    go2::sdk_slot(3 * leg) / 3
}

/// Writes `command` into the 12 leg slots of `out` (mode servo; slots 12-19 keep what they
/// hold, the stop values of [`LowCmd::new`]) and signs it. Position targets are held inside the
/// joints' ranges, and each feed-forward torque is cut so that the torque the motor computes
/// at the measured state `joints` stays within its limit (the motor would saturate there
/// anyway; a command then says what the robot will do). A value that is not finite is an
/// error and leaves `out` unsigned, so that it cannot pass the robot's CRC check.
pub fn low_cmd(
    command: &JointCommand,
    joints: &JointReadings,
    limits: &JointLimits,
    out: &mut LowCmd,
) -> Result<(), GuardError> {
    if let Some(j) = (0..JOINT_COUNT).find(|&j| {
        ![command.position[j], command.velocity[j], command.effort[j], command.kp[j], command.kd[j]]
            .iter()
            // Finite as the f32 the wire carries: 1e300 is finite, but not on the robot.
            .all(|&v| (v as f32).is_finite())
    }) {
        out.crc = !out.compute_crc();
        return Err(GuardError::NonFinite { joint: JOINT_NAMES[j] });
    }
    for j in 0..JOINT_COUNT {
        let (lower, upper) = limits.range[j];
        let q = command.position[j].clamp(lower, upper);
        let feedback = command.kp[j] * (q - joints.position[j])
            + command.kd[j] * (command.velocity[j] - joints.velocity[j]);
        let limit = limits.torque[j];
        let tau = (command.effort[j] + feedback).clamp(-limit, limit) - feedback;
        let motor = &mut out.motor_cmd[go2::sdk_slot(j)];
        motor.mode = MODE_SERVO;
        motor.q = q as f32;
        motor.dq = command.velocity[j] as f32;
        motor.tau = tau as f32;
        motor.kp = command.kp[j] as f32;
        motor.kd = command.kd[j] as f32;
    }
    out.sign();
    Ok(())
}
