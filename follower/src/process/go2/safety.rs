//! What keeps a real Go2 safe around the controller: the `[go2]` configuration table, the
//! poses the robot is engaged from and left in, the remote's emergency-stop chord, and the
//! battery and motor temperature limits. Plain logic over readings, tested without a robot.

use crate::config::{ConfigError, check, positive};
use crate::port::Sensors;
use tandem_shared::go2::RemoteButtons;
use tandem_shared::robot::{JOINT_COUNT, JOINT_NAMES};

/// The `[go2]` table: the hardware adapter of `tandem-follower run --robot go2`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Go2Params {
    /// Damp when `rt/lowstate` has been silent, or the control loop has sent nothing, for this
    /// long [s].
    pub watchdog_s: f64,
    /// Time of the soft stand-up from lying to the model's `stand` pose [s].
    pub stand_up_s: f64,
    /// Time of lying down again before the damping that ends a run [s].
    pub lie_down_s: f64,
    /// Joint stiffness while standing up and lying down [N·m/rad].
    pub pose_kp: f64,
    /// Joint damping while standing up and lying down [N·m·s/rad].
    pub pose_kd: f64,
    /// The lying pose, per leg: hip, thigh, calf [rad].
    pub lying_pose_rad: [f64; 3],
    /// How far each joint may be from the lying pose for the robot to count as lying [rad].
    pub lying_tolerance_rad: f64,
    /// The buttons of the robot's own remote that, held together, damp it at once.
    pub estop_chord: Vec<String>,
    /// A controlled stop (lie down, damp) at or below this state of charge [%].
    pub battery_min_percent: f64,
    /// A controlled stop when a motor reaches this temperature [°C].
    pub motor_temperature_max_c: f64,
    /// A joint measured beyond its range by more than this damps the robot [rad].
    pub joint_limit_margin_rad: f64,
    /// A joint measured faster than its velocity limit times this damps the robot.
    pub velocity_limit_factor: f64,
    /// How long engaging may wait for the robot's state and the motion switcher [s].
    pub engage_timeout_s: f64,
}

impl Default for Go2Params {
    fn default() -> Self {
        Self {
            watchdog_s: 0.008,
            stand_up_s: 2.0,
            lie_down_s: 2.0,
            pose_kp: 60.0,
            pose_kd: 5.0,
            lying_pose_rad: [0.0, 1.36, -2.65],
            lying_tolerance_rad: 0.35,
            estop_chord: vec!["L2".into(), "B".into()],
            battery_min_percent: 15.0,
            motor_temperature_max_c: 70.0,
            joint_limit_margin_rad: 0.1,
            velocity_limit_factor: 1.5,
            engage_timeout_s: 10.0,
        }
    }
}

impl Go2Params {
    /// Checks each value's range, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            positive(self.watchdog_s) && self.watchdog_s <= 0.1,
            "go2.watchdog_s",
            "expected 0 < t ≤ 0.1 s",
        )?;
        check(positive(self.stand_up_s), "go2.stand_up_s", "expected > 0")?;
        check(positive(self.lie_down_s), "go2.lie_down_s", "expected > 0")?;
        check(positive(self.pose_kp), "go2.pose_kp", "expected > 0")?;
        check(positive(self.pose_kd), "go2.pose_kd", "expected > 0")?;
        check(
            self.lying_pose_rad.iter().all(|q| q.is_finite()),
            "go2.lying_pose_rad",
            "expected finite angles",
        )?;
        check(positive(self.lying_tolerance_rad), "go2.lying_tolerance_rad", "expected > 0")?;
        check(
            !self.estop_chord.is_empty() && self.chord().is_ok(),
            "go2.estop_chord",
            "expected one or more of R1 L1 START SELECT R2 L2 F1 F3 A B X Y UP RIGHT DOWN LEFT",
        )?;
        check(
            (0.0..100.0).contains(&self.battery_min_percent),
            "go2.battery_min_percent",
            "expected 0-100 %",
        )?;
        check(
            positive(self.motor_temperature_max_c),
            "go2.motor_temperature_max_c",
            "expected > 0",
        )?;
        check(positive(self.joint_limit_margin_rad), "go2.joint_limit_margin_rad", "expected > 0")?;
        check(
            self.velocity_limit_factor.is_finite() && self.velocity_limit_factor >= 1.0,
            "go2.velocity_limit_factor",
            "expected ≥ 1",
        )?;
        check(positive(self.engage_timeout_s), "go2.engage_timeout_s", "expected > 0")
    }

    /// The emergency-stop chord as buttons; the first unknown name as the error.
    pub fn chord(&self) -> Result<RemoteButtons, String> {
        self.estop_chord.iter().try_fold(RemoteButtons::default(), |chord, name| {
            RemoteButtons::named(name).map(|b| chord | b).ok_or_else(|| name.clone())
        })
    }

    /// The lying pose of all 12 joints, in tandem's order.
    pub fn lying_pose(&self) -> [f64; JOINT_COUNT] {
        std::array::from_fn(|j| {
            // The right legs' hips mirror the left legs'.
            let side = if (j / 3) % 2 == 1 && j % 3 == 0 { -1.0 } else { 1.0 };
            side * self.lying_pose_rad[j % 3]
        })
    }

    /// Whether the joints are all within the tolerance of the lying pose.
    pub fn is_lying(&self, joints: &[f64; JOINT_COUNT]) -> bool {
        let pose = self.lying_pose();
        joints.iter().zip(pose).all(|(q, p)| (q - p).abs() <= self.lying_tolerance_rad)
    }

    /// Why the robot must stop now (a controlled stop: lie down, then damp), from its battery
    /// state of charge [%] and its motors' temperatures; `None` while it may go on.
    pub fn limit_reached(&self, battery_percent: f64, sensors: &Sensors) -> Option<LimitReached> {
        if battery_percent <= self.battery_min_percent {
            return Some(LimitReached::Battery { percent: battery_percent });
        }
        (0..JOINT_COUNT)
            .find(|&j| sensors.motor_temperature_c[j] >= self.motor_temperature_max_c)
            .map(|j| LimitReached::MotorTemperature {
                joint: JOINT_NAMES[j],
                celsius: sensors.motor_temperature_c[j],
            })
    }
}

/// A limit that ends the run with a controlled stop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitReached {
    /// The battery is nearly empty.
    #[error("battery at {percent:.0} %, at or below go2.battery_min_percent")]
    Battery {
        /// State of charge [%].
        percent: f64,
    },
    /// A motor is too hot.
    #[error("{joint}'s motor at {celsius:.0} °C, at or above go2.motor_temperature_max_c")]
    MotorTemperature {
        /// The joint.
        joint: &'static str,
        /// Its temperature [°C].
        celsius: f64,
    },
}

/// The joint targets of a move from `from` to `to` that takes `duration_s`, at `elapsed_s`: a
/// smooth step (zero velocity at both ends), so that standing up and lying down never jerk.
pub fn blend(
    from: &[f64; JOINT_COUNT],
    to: &[f64; JOINT_COUNT],
    elapsed_s: f64,
    duration_s: f64,
) -> [f64; JOINT_COUNT] {
    let s = (elapsed_s / duration_s).clamp(0.0, 1.0);
    let w = s * s * (3.0 - 2.0 * s);
    std::array::from_fn(|j| from[j] + w * (to[j] - from[j]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_the_chord_is_l2_and_b() {
        let params = Go2Params::default();
        params.validate().unwrap();
        assert_eq!(params.chord().unwrap(), RemoteButtons::L2 | RemoteButtons::B);
    }

    #[test]
    fn an_unknown_button_is_named() {
        let params = Go2Params { estop_chord: vec!["L2".into(), "Z".into()], ..Default::default() };
        assert_eq!(params.chord().unwrap_err(), "Z");
        assert!(params.validate().unwrap_err().to_string().contains("go2.estop_chord"));
    }

    #[test]
    fn lying_is_judged_on_every_joint() {
        let params = Go2Params::default();
        let mut joints = params.lying_pose();
        assert_eq!(joints[3], -0.0, "FR hip mirrors FL's");
        assert!(params.is_lying(&joints));
        joints[11] += 0.36;
        assert!(!params.is_lying(&joints), "RR calf 0.36 rad off");
        let stand = [0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8];
        assert!(!params.is_lying(&stand));
    }

    #[test]
    fn limits_stop_at_the_configured_values() {
        let params = Go2Params::default();
        let mut sensors = Sensors::default();
        assert_eq!(params.limit_reached(50.0, &sensors), None);
        assert!(matches!(params.limit_reached(15.0, &sensors), Some(LimitReached::Battery { .. })));
        sensors.motor_temperature_c[7] = 70.0;
        let reached = params.limit_reached(50.0, &sensors).unwrap();
        assert_eq!(
            reached,
            LimitReached::MotorTemperature { joint: "RL_thigh_joint", celsius: 70.0 }
        );
    }

    #[test]
    fn a_blend_starts_and_ends_at_rest() {
        let (from, to) = ([0.0; 12], [1.0; 12]);
        assert_eq!(blend(&from, &to, 0.0, 2.0), from);
        assert_eq!(blend(&from, &to, 2.0, 2.0), to);
        assert_eq!(blend(&from, &to, 5.0, 2.0), to);
        let h = 1e-6;
        let rate = |t: f64| (blend(&from, &to, t + h, 2.0)[0] - blend(&from, &to, t, 2.0)[0]) / h;
        assert!(rate(0.0).abs() < 1e-5 && rate(2.0 - h).abs() < 1e-5);
        assert!((blend(&from, &to, 1.0, 2.0)[0] - 0.5).abs() < 1e-12);
    }
}
