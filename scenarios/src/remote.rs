//! A simulated robot served over Zenoh to a real `tandem-follower run` process (the robot port
//! of `tandem_follower::process::robot_port`), for `tandem-scenarios run --distributed`.
//!
//! [`RemoteFollower`] is a [`Controller`] to the runner: each tick it publishes the sensors and
//! waits for the joint command that answers them (the same stamp), sending the sensors again
//! every [`RESEND`] until it comes; the simulation is therefore in lock-step with the process,
//! however fast either runs. LiDAR clouds are published as they are taken, and the follower's
//! telemetry (estimated wrench, base twist, gait and CBF state) comes back for the metrics.

use crate::controller::{Controller, LeaderInput, Sensors};
use nalgebra::Vector3;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tandem_follower::port::{ControllerFailure, Telemetry, TickCounters};
use tandem_follower::process::robot_port::{self, joint_command};
use tandem_shared::command::{JointCommand, VelocityCommand};
use tandem_shared::keys::Topic;
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{TwistStamped, WrenchStamped};
use tandem_shared::msg::sensor_msgs::{Imu, JointState, PointCloud2};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::{self, CbfState, FollowerStatus, GaitState};
use tandem_shared::transport::{Node, Publisher, Subscription, TransportError};

/// How often unanswered sensors are sent again.
pub const RESEND: Duration = Duration::from_millis(100);

/// How long the first answer may take: the follower's process starts and connects.
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);

/// Largest telemetry payload taken.
const MAX_TELEMETRY_BYTES: usize = 1024;

/// The follower's telemetry as last received.
#[derive(Debug, Clone, Copy)]
struct Latest {
    telemetry: Telemetry,
    received: bool,
}

/// Subscribes to one telemetry topic of robot `name`, applying each message to `latest`.
fn keep<M: Message + Send + 'static>(
    node: &Node,
    name: &str,
    topic: Topic,
    latest: &Arc<Mutex<Latest>>,
    apply: fn(&mut Telemetry, &M),
) -> Result<Subscription, TransportError> {
    let latest = Arc::clone(latest);
    node.subscribe::<M, _>(name, topic, MAX_TELEMETRY_BYTES, move |message| {
        if let Ok(mut l) = latest.lock() {
            apply(&mut l.telemetry, &message);
            l.received = true;
        }
    })
}

/// A follower process's telemetry, as it last published it (estimated wrench, base twist, gait,
/// status, CBF state), for the runner's metrics.
pub struct FollowerTelemetry {
    latest: Arc<Mutex<Latest>>,
    _subscriptions: Vec<Subscription>,
}

impl FollowerTelemetry {
    /// Subscribes to follower `name`'s telemetry on `node`.
    pub fn new(node: &Node, name: &str) -> Result<Self, TransportError> {
        let latest =
            Arc::new(Mutex::new(Latest { telemetry: Telemetry::unknown(), received: false }));
        let subscriptions = vec![
            keep(node, name, Topic::EstimatedWrench, &latest, |t, m: &WrenchStamped| {
                let f = &m.wrench.force;
                t.base_force = Vector3::new(f.x, f.y, f.z);
            })?,
            keep(node, name, Topic::BaseTwist, &latest, |t, m: &TwistStamped| {
                let l = &m.twist.linear;
                t.velocity = Vector3::new(l.x, l.y, l.z);
            })?,
            keep(node, name, Topic::GaitState, &latest, |t, m: &GaitState| {
                t.gait_period_s = m.period_s;
                t.target_height_m = m.target_height_m;
                t.stability_margin_m = m.stability_margin_m;
            })?,
            keep(node, name, Topic::Status, &latest, |t, m: &FollowerStatus| {
                t.controlled_stop = m.mode == FollowerStatus::MODE_STOPPING;
                t.counters = TickCounters {
                    ticks: m.ticks,
                    fallbacks: m.fallbacks,
                    mpc_solves: m.mpc_solves,
                    mpc_failures: m.mpc_failures,
                    mpc_posts_dropped: m.mpc_posts_dropped,
                    qp_unconverged: m.qp_unconverged,
                    overloads: m.overloads,
                };
            })?,
            keep(node, name, Topic::CbfState, &latest, |t, m: &CbfState| {
                t.obstacle_distance_m = if m.has_obstacle { m.distance_m } else { f64::INFINITY };
            })?,
        ];
        Ok(Self { latest, _subscriptions: subscriptions })
    }

    /// The telemetry last received (`None` before any).
    pub fn latest(&self) -> Option<Telemetry> {
        self.latest.lock().ok().filter(|l| l.received).map(|l| l.telemetry)
    }
}

/// The runner's stand-in for a follower that runs in another process.
pub struct RemoteFollower {
    rate_hz: f64,
    timeout: Duration,
    joint_states: Publisher<JointState>,
    imu: Publisher<Imu>,
    lidar: Publisher<PointCloud2>,
    clock: Publisher<Time>,
    commands: Receiver<tandem_msgs::JointCommand>,
    telemetry: FollowerTelemetry,
    failure: Option<ControllerFailure>,
    answered: bool,
    _subscription: Subscription,
}

impl RemoteFollower {
    /// Serves robot `name` on `node`, ticking at `rate_hz`; a follower silent for `timeout`
    /// fails the run ([`STARTUP_TIMEOUT`] for its first answer, while its process starts).
    pub fn new(
        node: &Node,
        name: &str,
        rate_hz: f64,
        timeout: Duration,
    ) -> Result<Self, TransportError> {
        let (sender, commands) = std::sync::mpsc::sync_channel(16);
        let on_command = node.subscribe::<tandem_msgs::JointCommand, _>(
            name,
            Topic::JointCommand,
            2048,
            move |command| {
                let _ = sender.try_send(command);
            },
        )?;
        Ok(Self {
            rate_hz,
            timeout,
            joint_states: node.publisher(name, Topic::JointStates)?,
            imu: node.publisher(name, Topic::Imu)?,
            lidar: node.publisher(name, Topic::Lidar)?,
            clock: node.clock_publisher()?,
            commands,
            telemetry: FollowerTelemetry::new(node, name)?,
            failure: None,
            answered: false,
            _subscription: on_command,
        })
    }

    fn exchange(&mut self, sensors: &Sensors) -> Result<JointCommand, ControllerFailure> {
        let joints = robot_port::joint_state(sensors.time_s, &sensors.joints);
        let imu = robot_port::imu(sensors.time_s, &sensors.imu);
        let wanted = Time::from_seconds(sensors.time_s);
        let give_up = Instant::now() + if self.answered { self.timeout } else { STARTUP_TIMEOUT };
        loop {
            let send = |e: TransportError| ControllerFailure::Send(e.to_string());
            self.clock.put(&wanted).map_err(send)?;
            self.joint_states.put(&joints).map_err(send)?;
            self.imu.put(&imu).map_err(send)?;
            let resend_at = Instant::now() + RESEND;
            loop {
                let now = Instant::now();
                if now >= give_up {
                    return Err(ControllerFailure::NoAnswer { time_s: sensors.time_s });
                }
                match self.commands.recv_timeout(resend_at.min(give_up) - now) {
                    Ok(message) if message.header.stamp == wanted => {
                        self.answered = true;
                        return Ok(joint_command(&message));
                    }
                    // An answer to older sensors (a resend crossed it): wait for ours.
                    Ok(_) => {}
                    Err(RecvTimeoutError::Timeout) => break,
                    Err(RecvTimeoutError::Disconnected) => {
                        return Err(ControllerFailure::LinkEnded);
                    }
                }
            }
        }
    }
}

impl Controller for RemoteFollower {
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Sends the sensors and returns the follower's answer. The leader input is not used: the
    /// leader is its own process. After a failure every tick gives no torque, and the runner
    /// reads the failure with [`Controller::failure`].
    fn tick(&mut self, sensors: &Sensors, _leader: &LeaderInput, command: &mut JointCommand) {
        if self.failure.is_some() {
            *command = JointCommand::OFF;
            return;
        }
        match self.exchange(sensors) {
            Ok(answer) => *command = answer,
            Err(problem) => {
                self.failure = Some(problem);
                *command = JointCommand::OFF;
            }
        }
    }

    fn lidar(&mut self, time_s: f64, points: &[[f32; 3]]) {
        let _ = self
            .lidar
            .put(&PointCloud2::from_xyz(Header::new(Time::from_seconds(time_s), "lidar"), points));
    }

    fn telemetry(&self) -> Option<Telemetry> {
        self.telemetry.latest()
    }

    fn failure(&self) -> Option<ControllerFailure> {
        self.failure.clone()
    }
}

/// The velocity commands of a vendor-controlled robot in the simulation, from the leader
/// process that drives it (`tandem-leader run --drive NAME`) on its `vendor_cmd_vel` key: the
/// robot's own controller runs in the simulator, as the vendor's runs on a real robot.
pub struct VendorCommands {
    /// The newest command by stamp: (stamp on the simulation clock [s], command).
    latest: Arc<Mutex<Option<(f64, VelocityCommand)>>>,
    _subscription: Subscription,
}

/// Largest velocity command taken.
const MAX_COMMAND_BYTES: usize = 512;

impl VendorCommands {
    /// Listens for robot `name`'s commands on `node`.
    pub fn new(node: &Node, name: &str) -> Result<Self, TransportError> {
        let latest = Arc::new(Mutex::new(None::<(f64, VelocityCommand)>));
        let l = Arc::clone(&latest);
        let subscription = node.subscribe::<TwistStamped, _>(
            name,
            Topic::VendorCmdVel,
            MAX_COMMAND_BYTES,
            move |message| {
                let stamp = message.header.stamp.to_seconds();
                let command = VelocityCommand::from_twist(&message.twist);
                if let Ok(mut latest) = l.lock() {
                    // A late arrival older than the command in force is dropped.
                    if latest.is_none_or(|(newest, _)| stamp >= newest) && command.is_finite() {
                        *latest = Some((stamp, command));
                    }
                }
            },
        )?;
        Ok(Self { latest, _subscription: subscription })
    }

    /// The command in force at `time_s` (simulation clock), aged by its stamp; none before the
    /// first.
    pub fn input(&self, time_s: f64) -> LeaderInput {
        match self.latest.lock().ok().and_then(|l| *l) {
            Some((stamp, command)) => LeaderInput { command, age_s: (time_s - stamp).max(0.0) },
            None => LeaderInput::NONE,
        }
    }
}
