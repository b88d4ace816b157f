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

#[cfg(test)]
mod tests {
    use super::*;

    fn standing() -> (JointCommand, JointReadings) {
        let pose: [f64; 12] = std::array::from_fn(|j| [0.0, 0.9, -1.8][j % 3]);
        let command = JointCommand {
            position: pose,
            kp: [30.0; 12],
            kd: [1.0; 12],
            effort: std::array::from_fn(|j| j as f64 * 0.1),
            ..JointCommand::OFF
        };
        (command, JointReadings { position: pose, ..JointReadings::default() })
    }

    #[test]
    fn a_command_lands_in_the_sdk_slots_signed() {
        let limits = JointLimits::of(&RobotModel::go2());
        let (command, joints) = standing();
        let mut out = LowCmd::new();
        low_cmd(&command, &joints, &limits, &mut out).unwrap();
        assert!(out.crc_ok());
        // FL hip is joint 0 and SDK slot 3; FR calf is joint 5 and slot 2.
        assert_eq!(out.motor_cmd[3].tau, 0.0);
        assert_eq!(out.motor_cmd[2].tau, 0.5);
        assert_eq!(out.motor_cmd[2].q, -1.8);
        assert!(out.motor_cmd.iter().take(12).all(|m| m.mode == MODE_SERVO && m.kp == 30.0));
        // The unused slots keep the stop values.
        assert_eq!(out.motor_cmd[12].q, go2::POS_STOP_F);
    }

    #[test]
    fn a_value_that_is_not_finite_on_the_wire_is_refused_and_left_unsigned() {
        let limits = JointLimits::of(&RobotModel::go2());
        for bad in [f64::NAN, f64::INFINITY, 1e300] {
            let (mut command, joints) = standing();
            command.kd[7] = bad;
            let mut out = LowCmd::new();
            out.sign();
            let error = low_cmd(&command, &joints, &limits, &mut out).unwrap_err();
            assert_eq!(error, GuardError::NonFinite { joint: "RL_thigh_joint" });
            assert!(!out.crc_ok(), "a refused command cannot pass the robot's CRC check");
        }
    }

    #[test]
    fn targets_stay_in_range_and_torques_at_the_limits() {
        let model = RobotModel::go2();
        let limits = JointLimits::of(&model);
        let (mut command, joints) = standing();
        command.position[2] = -3.5; // FL calf, below its −2.72 rad
        command.effort[1] = 100.0; // FL thigh, beyond its 23.7 N·m
        let mut out = LowCmd::new();
        low_cmd(&command, &joints, &limits, &mut out).unwrap();
        let (lower, _) = limits.range[2];
        assert_eq!(out.motor_cmd[go2::sdk_slot(2)].q, lower as f32);
        // The motor's torque at the measured state is the limit exactly.
        let thigh = &out.motor_cmd[go2::sdk_slot(1)];
        let torque = f64::from(thigh.tau) + f64::from(thigh.kp) * (f64::from(thigh.q) - 0.9);
        assert!((torque - limits.torque[1]).abs() < 1e-4, "{torque}");
    }

    #[test]
    fn readings_beyond_the_limits_are_named() {
        let limits = JointLimits::of(&RobotModel::go2());
        let (_, mut joints) = standing();
        assert!(limits.check_readings(&joints, 0.1, 1.5).is_ok());
        joints.velocity[11] = 15.7 * 1.6;
        let error = limits.check_readings(&joints, 0.1, 1.5).unwrap_err();
        assert!(matches!(error, GuardError::Velocity { joint: "RR_calf_joint", .. }), "{error}");
        joints.velocity[11] = 0.0;
        joints.position[0] = 1.2;
        assert!(matches!(
            limits.check_readings(&joints, 0.1, 1.5).unwrap_err(),
            GuardError::JointLimit { joint: "FL_hip_joint", .. }
        ));
    }

    #[test]
    fn a_low_state_reads_in_tandems_joint_order() {
        let mut state = LowState::default();
        for slot in 0..12 {
            state.motor_state[slot].q = slot as f32;
            state.motor_state[slot].temperature = 40 + slot as u8;
        }
        state.imu_state.quaternion = [1.0, 0.0, 0.0, 0.0];
        state.foot_force = [10, 11, 12, 13];
        let sensors = sensors(&state, 1.5);
        // FL hip is slot 3, FR hip slot 0, RL hip slot 9, RR calf slot 8.
        assert_eq!(sensors.joints.position[0], 3.0);
        assert_eq!(sensors.joints.position[3], 0.0);
        assert_eq!(sensors.joints.position[6], 9.0);
        assert_eq!(sensors.joints.position[11], 8.0);
        assert_eq!(sensors.motor_temperature_c[11], 48.0);
        // FL's foot is the SDK's second leg.
        assert_eq!(sensors.foot_force, [11.0, 10.0, 13.0, 12.0]);
        assert_eq!(sensors.time_s, 1.5);
    }
}
