//! The robot port over Zenoh (docs/conventions.md, Ports): a robot (the scenario runner's
//! simulated one now, a bridge to hardware later) publishes `sensor_msgs/JointState` and
//! `sensor_msgs/Imu` under `tandem/<team>/<robot>/robot/…` stamped on its own clock, and takes a
//! `tandem_msgs/JointCommand` stamped with the time of the sensors it answers. The messages'
//! conversions to and from the port's plain values are here, for both sides.
//!
//! A simulated robot in lock-step waits for the command that answers its sensors, and sends its
//! sensors again until it comes. Either side's first message may be lost: the robot's sensors
//! when they go out before the follower subscribed, the follower's answer when it goes out
//! before the robot's command subscription has reached the follower (Zenoh sends a put only to
//! the subscribers it knows). The follower therefore runs the controller once per stamp, and
//! answers a repeat of the sensors it last answered by sending the same answer again
//! ([`RobotClient::next`]).
//!
//! The robot's stamps are the follower's clock, so the port guards them: a set stamped behind
//! the newest, or more than [`MAX_SENSOR_LEAP_S`] ahead of it, is refused and counted, until
//! [`CLOCK_CHANGE_AFTER`] sets in a row have been off it (a restarted simulator); then the port
//! takes the new clock. Clouds wait in a one-place slot: a tick takes
//! the newest, and one replaced unseen is counted as dropped.

use crate::port::{ImuReading, JointReadings, Sensors};
use crate::process::robot::{Cloud, CloudSlot, PortStats, RobotPort};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tandem_shared::command::JointCommand;
use tandem_shared::keys::Topic;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs;
use tandem_shared::msg::sensor_msgs::{Imu, JointState, PointCloud2};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs;
use tandem_shared::robot::{JOINT_COUNT, JOINT_NAMES};
use tandem_shared::transport::{Node, Publisher, Subscription, TransportError};

/// A message that does not fit the port.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PortError {
    /// A joint state without exactly the 12 joints, in tandem's order.
    #[error("joint state: {0}")]
    Joints(String),
}

/// A vector as a message.
pub fn vector3(v: &Vector3<f64>) -> geometry_msgs::Vector3 {
    geometry_msgs::Vector3 { x: v.x, y: v.y, z: v.z }
}

fn from_vector3(v: &geometry_msgs::Vector3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// The joint readings as a `JointState` stamped `time_s`.
pub fn joint_state(time_s: f64, joints: &JointReadings) -> JointState {
    JointState {
        header: Header::new(Time::from_seconds(time_s), ""),
        name: JOINT_NAMES.iter().map(|name| name.to_string()).collect(),
        position: joints.position.to_vec(),
        velocity: joints.velocity.to_vec(),
        effort: joints.torque.to_vec(),
    }
}

/// The IMU reading as an `Imu` stamped `time_s` in frame `imu` (the accelerometer reports
/// specific force, as a real one does).
pub fn imu(time_s: f64, reading: &ImuReading) -> Imu {
    let q = reading.orientation.quaternion();
    Imu {
        header: Header::new(Time::from_seconds(time_s), "imu"),
        orientation: geometry_msgs::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
        orientation_covariance: [0.0; 9],
        angular_velocity: vector3(&reading.angular_velocity),
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: vector3(&reading.specific_force),
        linear_acceleration_covariance: [0.0; 9],
    }
}

/// The port's sensors from a joint state and an IMU message (the joint state's stamp is the
/// time). Names, when given, must be tandem's 12 in order; values must number 12.
pub fn sensors(joints: &JointState, imu: &Imu) -> Result<Sensors, PortError> {
    if !joints.name.is_empty() && joints.name.iter().map(String::as_str).ne(JOINT_NAMES) {
        return Err(PortError::Joints(format!(
            "names {:?} are not tandem's joint order",
            joints.name
        )));
    }
    let array = |values: &[f64], what: &str| -> Result<[f64; JOINT_COUNT], PortError> {
        values.try_into().map_err(|_| {
            PortError::Joints(format!("{} {what} values, expected {JOINT_COUNT}", values.len()))
        })
    };
    let o = &imu.orientation;
    Ok(Sensors {
        time_s: joints.header.stamp.to_seconds(),
        joints: JointReadings {
            position: array(&joints.position, "position")?,
            velocity: array(&joints.velocity, "velocity")?,
            torque: array(&joints.effort, "effort")?,
        },
        imu: ImuReading {
            // A non-unit quaternion is normalised; a zero or NaN one stays non-finite and is
            // caught by the sensor check where sensors enter the tick.
            orientation: UnitQuaternion::new_unchecked(
                Quaternion::new(o.w, o.x, o.y, o.z).normalize(),
            ),
            angular_velocity: from_vector3(&imu.angular_velocity),
            specific_force: from_vector3(&imu.linear_acceleration),
        },
        ..Sensors::default()
    })
}

/// What a tick took in, as the message that records it exactly
/// (`tandem_msgs/TickInput`): no value is rounded or renormalised.
pub fn tick_input(sensors: &Sensors, leader: &crate::port::LeaderInput) -> tandem_msgs::TickInput {
    let q = sensors.imu.orientation.quaternion();
    let c = &leader.command;
    tandem_msgs::TickInput {
        header: Header::new(Time::from_seconds(sensors.time_s), ""),
        time_s: sensors.time_s,
        joint_position: sensors.joints.position,
        joint_velocity: sensors.joints.velocity,
        joint_torque: sensors.joints.torque,
        imu_orientation: geometry_msgs::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
        imu_angular_velocity: vector3(&sensors.imu.angular_velocity),
        imu_specific_force: vector3(&sensors.imu.specific_force),
        foot_force: sensors.foot_force,
        motor_temperature_c: sensors.motor_temperature_c,
        leader_command: geometry_msgs::Vector3 { x: c.vx, y: c.vy, z: c.yaw_rate },
        leader_age_s: leader.age_s,
    }
}

/// The name of the MCAP metadata record that says which controller a log's ticks ran
/// ([`follower_metadata`]).
pub const FOLLOWER_METADATA: &str = "tandem.follower";

/// What a log records of a follower besides its ticks, so that a replay builds the same
/// controller: its robot's name, its model (`go2`, or a model file's path) and its whole
/// configuration as TOML (every key, so that later defaults do not change a replay).
pub fn follower_metadata(
    robot: &str,
    model: &str,
    config: &crate::config::FollowerConfig,
) -> std::collections::BTreeMap<String, String> {
    let toml = toml::to_string(config).expect("a configuration is plain TOML data");
    [("robot", robot.to_owned()), ("model", model.to_owned()), ("config", toml)]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect()
}

/// The sensors and leader input a recorded tick took in ([`tick_input`]'s inverse, exactly).
pub fn from_tick_input(input: &tandem_msgs::TickInput) -> (Sensors, crate::port::LeaderInput) {
    let o = &input.imu_orientation;
    let sensors = Sensors {
        time_s: input.time_s,
        joints: JointReadings {
            position: input.joint_position,
            velocity: input.joint_velocity,
            torque: input.joint_torque,
        },
        imu: ImuReading {
            orientation: UnitQuaternion::new_unchecked(Quaternion::new(o.w, o.x, o.y, o.z)),
            angular_velocity: from_vector3(&input.imu_angular_velocity),
            specific_force: from_vector3(&input.imu_specific_force),
        },
        foot_force: input.foot_force,
        motor_temperature_c: input.motor_temperature_c,
    };
    let c = &input.leader_command;
    let command = tandem_shared::command::VelocityCommand { vx: c.x, vy: c.y, yaw_rate: c.z };
    (sensors, crate::port::LeaderInput { command, age_s: input.leader_age_s })
}

/// The joint command as a message stamped `time_s`.
pub fn joint_command_message(time_s: f64, command: &JointCommand) -> tandem_msgs::JointCommand {
    tandem_msgs::JointCommand {
        header: Header::new(Time::from_seconds(time_s), ""),
        position: command.position,
        velocity: command.velocity,
        effort: command.effort,
        kp: command.kp,
        kd: command.kd,
    }
}

/// The joint command of a message.
pub fn joint_command(message: &tandem_msgs::JointCommand) -> JointCommand {
    JointCommand {
        position: message.position,
        velocity: message.velocity,
        effort: message.effort,
        kp: message.kp,
        kd: message.kd,
    }
}

/// Largest joint state or IMU payload taken (12 names and 36 values are about 700 bytes).
const MAX_SENSOR_BYTES: usize = 4096;

/// Sensor sets waiting for the control thread; the port drops and counts beyond it.
const SENSOR_QUEUE: usize = 4;

/// Largest LiDAR cloud taken: 100,000 points of 16 bytes, with room for the header.
const MAX_CLOUD_BYTES: usize = 1_700_000;

/// How far a sensor set may be stamped ahead of the newest one taken [s]. A real robot sends
/// every 2 ms and a simulator in lock-step one step ahead, so a leap of a second is a forged or
/// broken stamp: taken, it would make every honest set "older" and dropped.
pub const MAX_SENSOR_LEAP_S: f64 = 1.0;

/// Sensor sets in a row off the clock (each a leap ahead beyond [`MAX_SENSOR_LEAP_S`] or a
/// step back from the newest taken) before the port believes the robot's clock changed (a
/// restarted robot or simulator) and takes the last of them.
/// In lock-step the simulator repeats unanswered sensors every 100 ms, so this is half a second
/// there; on a Go2 at 500 Hz, 10 ms.
pub const CLOCK_CHANGE_AFTER: u32 = 5;

/// New sensor sets the damping that ends a run answers ([`RobotClient::damp`]).
pub const DAMPING_REPEATS: usize = 5;

/// How long [`RobotClient::damp`] waits for sensors to answer before sending again: a few
/// control periods.
pub const DAMPING_WAIT: Duration = Duration::from_millis(10);

/// How long [`RobotClient::damp`] goes on answering at most: long enough for a simulator on a
/// loaded machine to send its next sensors, short enough that a stop stays prompt.
pub const DAMPING_DEADLINE: Duration = Duration::from_millis(500);

/// What the port's subscriptions hand the control thread.
#[expect(clippy::large_enum_variant, reason = "boxing would allocate for every sensor set")]
enum Arrival {
    /// A sensor set newer than any before.
    Sensors(Sensors),
    /// The newest sensor set once more: the robot has not had its answer.
    Repeat(Time),
}

/// Pairs joint states with the IMU sample of the same stamp.
#[derive(Default)]
struct Pairing {
    joints: Option<JointState>,
    imu: Option<Imu>,
    /// The newest stamp handed on as new sensors.
    last_stamp: Option<Time>,
    /// A repeat waits in the queue: the control thread answers it once, so one is enough.
    repeat_queued: Arc<AtomicBool>,
    /// Sets in a row stamped beyond [`MAX_SENSOR_LEAP_S`] ahead, or behind, the newest.
    off_clock_streak: u32,
    /// Counters the control thread reads without a lock.
    counts: Arc<PortCounts>,
}

/// The port's counters, read by the control thread without a lock.
#[derive(Default)]
struct PortCounts {
    dropped: AtomicU64,
    refused: AtomicU64,
}

impl Pairing {
    /// Hands on a complete pair: new sensors, or a repeat of the newest; a pair is used once,
    /// so a robot sending both messages again makes one repeat. Stamps compare as nanoseconds.
    fn offer(&mut self, sender: &SyncSender<Arrival>) {
        let (Some(joints), Some(imu)) = (&self.joints, &self.imu) else { return };
        let stamp = joints.header.stamp;
        if stamp.to_nanos() != imu.header.stamp.to_nanos() {
            return;
        }
        let last = self.last_stamp.map(Time::to_nanos);
        let leap_ns = (MAX_SENSOR_LEAP_S * 1e9) as i128;
        let off_clock = last.is_some_and(|last| {
            let step = i128::from(stamp.to_nanos()) - i128::from(last);
            step < 0 || step > leap_ns
        });
        if off_clock {
            self.off_clock_streak += 1;
            if self.off_clock_streak < CLOCK_CHANGE_AFTER {
                (self.joints, self.imu) = (None, None);
                self.counts.refused.fetch_add(1, Ordering::Relaxed);
                return;
            }
            // The robot's clock did change: every set for a while has been off the old one. Take
            // this one, and the new clock from here on; the control thread sees its time step
            // back (or ahead), starts its controller afresh and counts it.
            self.last_stamp = None;
        }
        self.off_clock_streak = 0;
        let last = self.last_stamp.map(Time::to_nanos);
        if last == Some(stamp.to_nanos()) {
            (self.joints, self.imu) = (None, None);
            if !self.repeat_queued.swap(true, Ordering::AcqRel)
                && sender.try_send(Arrival::Repeat(stamp)).is_err()
            {
                self.repeat_queued.store(false, Ordering::Release);
            }
            return;
        }
        let arrival = match sensors(joints, imu) {
            Ok(sensors) => Arrival::Sensors(sensors),
            Err(_) => {
                self.counts.refused.fetch_add(1, Ordering::Relaxed);
                return;
            }
        };
        (self.joints, self.imu) = (None, None);
        match sender.try_send(arrival) {
            Ok(()) => self.last_stamp = Some(stamp),
            // Not taken, so not the newest: the robot's next sending of it is new sensors again.
            Err(TrySendError::Full(_)) => {
                self.counts.dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

/// The follower's side of the robot port over Zenoh.
pub struct RobotClient {
    arrivals: Receiver<Arrival>,
    clouds: Arc<CloudSlot>,
    counts: Arc<PortCounts>,
    commands: Publisher<tandem_msgs::JointCommand>,
    /// The same key, for the damping that ends a run: never dropped for congestion.
    last_commands: Publisher<tandem_msgs::JointCommand>,
    command_message: tandem_msgs::JointCommand,
    /// Whether `command_message` has been sent: then it answers its header's stamp.
    answered: bool,
    answers_repeated: u64,
    /// Shared with [`Pairing`]: cleared when a repeat is taken from the queue.
    repeat_queued: Arc<AtomicBool>,
    _subscriptions: [Subscription; 3],
}

impl RobotClient {
    /// Subscribes to `robot`'s sensors and prepares its command publisher.
    pub fn new(node: &Node, robot: &str) -> Result<Self, TransportError> {
        let (sender, arrivals) = std::sync::mpsc::sync_channel(SENSOR_QUEUE);
        let repeat_queued = Arc::new(AtomicBool::new(false));
        let counts = Arc::new(PortCounts::default());
        let pairing = Arc::new(Mutex::new(Pairing {
            repeat_queued: Arc::clone(&repeat_queued),
            counts: Arc::clone(&counts),
            ..Pairing::default()
        }));
        let (p, s) = (Arc::clone(&pairing), sender.clone());
        let joints = node.subscribe::<JointState, _>(
            robot,
            Topic::JointStates,
            MAX_SENSOR_BYTES,
            move |m| {
                if let Ok(mut pairing) = p.lock() {
                    pairing.joints = Some(m);
                    pairing.offer(&s);
                }
            },
        )?;
        let p = Arc::clone(&pairing);
        let imu = node.subscribe::<Imu, _>(robot, Topic::Imu, MAX_SENSOR_BYTES, move |m| {
            if let Ok(mut pairing) = p.lock() {
                pairing.imu = Some(m);
                pairing.offer(&sender);
            }
        })?;
        let clouds = Arc::new(CloudSlot::default());
        let slot = Arc::clone(&clouds);
        let lidar =
            node.subscribe::<PointCloud2, _>(robot, Topic::Lidar, MAX_CLOUD_BYTES, move |m| {
                // A cloud whose layout has no x, y, z in float32 is not one the CBF can use.
                if let Ok(points) = m.xyz() {
                    let cloud =
                        Cloud { time_s: m.header.stamp.to_seconds(), points: points.collect() };
                    slot.put(cloud);
                }
            })?;
        Ok(Self {
            arrivals,
            clouds,
            counts,
            commands: node.publisher(robot, Topic::JointCommand)?,
            last_commands: node.reliable_publisher(robot, Topic::JointCommand)?,
            command_message: tandem_msgs::JointCommand::default(),
            answered: false,
            answers_repeated: 0,
            repeat_queued,
            _subscriptions: [joints, imu, lidar],
        })
    }

    /// The next new sensor set, waiting at most `timeout`; `None` when none came. Sensors the
    /// robot sends again, because the answer to them was lost, are answered here with the
    /// same command again.
    fn next_sensors(&mut self, timeout: Duration) -> Result<Option<Sensors>, TransportError> {
        let deadline = Instant::now() + timeout;
        loop {
            let wait = deadline.saturating_duration_since(Instant::now());
            match self.arrivals.recv_timeout(wait) {
                Ok(Arrival::Sensors(sensors)) => return Ok(Some(sensors)),
                Ok(Arrival::Repeat(stamp)) => {
                    self.repeat_queued.store(false, Ordering::Release);
                    let answers = self.command_message.header.stamp.to_nanos() == stamp.to_nanos();
                    if self.answered && answers {
                        self.commands.put(&self.command_message)?;
                        self.answers_repeated += 1;
                    }
                    // A robot repeating without end must not hold the caller past `timeout`.
                    if Instant::now() >= deadline {
                        return Ok(None);
                    }
                }
                Err(_) => return Ok(None),
            }
        }
    }

    fn set_command(&mut self, time_s: f64, command: &JointCommand) {
        self.command_message.header.stamp = Time::from_seconds(time_s);
        self.command_message.position = command.position;
        self.command_message.velocity = command.velocity;
        self.command_message.effort = command.effort;
        self.command_message.kp = command.kp;
        self.command_message.kd = command.kd;
        self.answered = true;
    }

    fn send_reliably(&mut self, time_s: f64, command: &JointCommand) -> Result<(), TransportError> {
        self.set_command(time_s, command);
        self.last_commands.put(&self.command_message)
    }
}

impl RobotPort for RobotClient {
    type Error = TransportError;

    fn next(&mut self, timeout: Duration) -> Result<Option<Sensors>, TransportError> {
        self.next_sensors(timeout)
    }

    /// The newest LiDAR cloud that has arrived since the last call, if any; never waits (a
    /// cloud being delivered right now is taken at the next call).
    fn cloud(&mut self) -> Option<Cloud> {
        self.clouds.take()
    }

    /// Sends `command`, answering the sensors stamped `time_s`. The robot over Zenoh (a
    /// simulator) applies its own limits, as the physics does.
    fn send(&mut self, time_s: f64, command: &JointCommand) -> Result<(), TransportError> {
        self.set_command(time_s, command);
        self.commands.put(&self.command_message)
    }

    /// Leaves the robot in `damping`, the run's last command, whatever ended the run: sent
    /// reliably ([`Node::reliable_publisher`]) answering the last sensors (`time_s`), then as the
    /// answer to each new sensor set, until [`DAMPING_REPEATS`] new sets have been answered or
    /// [`DAMPING_DEADLINE`] has passed; while none comes, the last answer is sent again every
    /// [`DAMPING_WAIT`]. A robot then ends in damping whether it applies any command (a Go2)
    /// or only the answer to its newest sensors (a simulator in lock-step, which has already
    /// had the answer to the last ones). Every put is tried; the first error is returned.
    fn damp(&mut self, time_s: f64, damping: &JointCommand) -> Result<(), TransportError> {
        let mut result = self.send_reliably(time_s, damping);
        let deadline = Instant::now() + DAMPING_DEADLINE;
        let mut answered = 0;
        while answered < DAMPING_REPEATS && Instant::now() < deadline {
            let time_s = match self.next_sensors(DAMPING_WAIT) {
                Ok(Some(sensors)) => {
                    answered += 1;
                    sensors.time_s
                }
                _ => self.command_message.header.stamp.to_seconds(),
            };
            let sent = self.send_reliably(time_s, damping);
            result = result.and(sent);
        }
        result
    }

    fn stats(&self) -> PortStats {
        let counts = &self.counts;
        PortStats {
            sensors_dropped: counts.dropped.load(Ordering::Relaxed),
            sensors_refused: counts.refused.load(Ordering::Relaxed),
            clouds_dropped: self.clouds.dropped(),
            answers_repeated: self.answers_repeated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn readings() -> (JointReadings, ImuReading) {
        let joints = JointReadings {
            position: std::array::from_fn(|i| 0.1 * i as f64),
            velocity: std::array::from_fn(|i| -0.2 * i as f64),
            torque: std::array::from_fn(|i| 1.5 - i as f64),
        };
        let imu = ImuReading {
            orientation: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
            angular_velocity: Vector3::new(0.01, 0.02, -0.03),
            specific_force: Vector3::new(0.1, 0.2, 9.7),
        };
        (joints, imu)
    }

    #[test]
    fn a_tick_input_survives_its_message_bit_for_bit() {
        let (joints, imu) = readings();
        // A time the nanosecond stamp cannot hold, a quaternion off unit length, no leader.
        let sensors = Sensors {
            time_s: 0.1 + 0.2,
            joints,
            imu: ImuReading {
                orientation: UnitQuaternion::new_unchecked(Quaternion::new(0.9, 0.1, 0.2, 0.3)),
                ..imu
            },
            foot_force: [1.0, 2.0, 3.0, 4.0],
            motor_temperature_c: std::array::from_fn(|i| 30.0 + i as f64),
        };
        for leader in [
            crate::port::LeaderInput::NONE,
            crate::port::LeaderInput {
                command: tandem_shared::command::VelocityCommand {
                    vx: 0.3,
                    vy: -0.1,
                    yaw_rate: 1.0 / 3.0,
                },
                age_s: 0.012,
            },
        ] {
            let message = tick_input(&sensors, &leader);
            let decoded = tandem_shared::msg::Message::from_cdr(
                &tandem_shared::msg::Message::to_cdr(&message),
            )
            .unwrap();
            let (back, back_leader) = from_tick_input(&decoded);
            assert_eq!(back.time_s.to_bits(), sensors.time_s.to_bits());
            assert_eq!(back.imu.orientation.coords, sensors.imu.orientation.coords);
            assert_eq!((back, back_leader), (sensors, leader));
        }
    }

    #[test]
    fn sensors_survive_the_messages() {
        let (joints, reading) = readings();
        let back =
            sensors(&joint_state(12.345_678_9, &joints), &imu(12.345_678_9, &reading)).unwrap();
        assert_eq!(back.joints, joints);
        assert!((back.time_s - 12.345_678_9).abs() < 1e-9);
        assert!(back.imu.orientation.angle_to(&reading.orientation) < 1e-12);
        assert_eq!(back.imu.angular_velocity, reading.angular_velocity);
        assert_eq!(back.imu.specific_force, reading.specific_force);
    }

    #[test]
    fn joint_states_that_are_not_tandems_twelve_are_refused() {
        let (joints, reading) = readings();
        let imu = imu(0.0, &reading);
        let mut short = joint_state(0.0, &joints);
        short.velocity.pop();
        assert!(sensors(&short, &imu).unwrap_err().to_string().contains("11 velocity values"));
        let mut swapped = joint_state(0.0, &joints);
        swapped.name.swap(0, 3);
        assert!(sensors(&swapped, &imu).unwrap_err().to_string().contains("joint order"));
        let mut unnamed = joint_state(0.0, &joints);
        unnamed.name.clear();
        assert!(sensors(&unnamed, &imu).is_ok(), "names may be left out");
    }

    #[test]
    fn commands_survive_the_message() {
        let command = JointCommand {
            position: [0.5; 12],
            velocity: [-1.0; 12],
            effort: std::array::from_fn(|i| i as f64),
            kp: [20.0; 12],
            kd: [0.5; 12],
        };
        let message = joint_command_message(3.0, &command);
        assert_eq!(joint_command(&message), command);
        assert_eq!(message.header.stamp, Time::from_seconds(3.0));
    }
}
