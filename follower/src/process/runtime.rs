//! `tandem-follower run`: the controller as a process, between a robot port and a leader link
//! over Zenoh (docs/conventions.md, Real-time rules).
//!
//! - The control loop runs on the calling thread, one tick per sensor set from the robot
//!   ([`RobotClient`]), on the robot's clock: every time here is the sensors' `time_s`, so a
//!   simulated robot's clock drives it exactly as a real one's does.
//! - The leader link ([`FollowerLink`]) lives in Zenoh's callbacks: heartbeats and commands go
//!   through a [`LinkMonitor`] behind a mutex held for a few arithmetic operations, and each
//!   heartbeat is echoed back at once for the leader's round trip. While the leader is silent
//!   for longer than `link.heartbeat_timeout_s` the controller gets no command
//!   ([`LeaderInput::NONE`]): the planner's acceleration limit ramps the velocity to zero, and
//!   the robot stands and stays compliant. Heartbeats coming back resume it.
//! - Telemetry (status, estimated wrench, base twist, gait and CBF state) leaves the control
//!   thread as a plain snapshot through a bounded queue (full: dropped and counted) to a
//!   telemetry thread, which publishes it and records it, with every command taken, to MCAP.
//!   The telemetry thread also reads, once a second, how many commands Zenoh's access control
//!   rejected (a peer with a valid certificate of another name): a local query, kept off the
//!   control thread.
//! - However the loop ends (the flag, set by every SIGINT or SIGTERM without ever exiting
//!   the process; the duration; an error; a panic in the tick), the robot is sent a damping
//!   command, the safe state a Go2 keeps until it is commanded again: reliably, and repeated
//!   for a few periods ([`RobotClient::damp`]); only then does the error or panic go on.
//! - Time that no peer steers: liveness and command age run on the robot's clock, which only
//!   the robot's bridge may publish (the transport's access control), and the port refuses
//!   sensor sets stamped off that clock. A clock that goes backwards (a restarted simulator) is
//!   taken after a few sets off the old one, counted, and the controller and the leader link
//!   start afresh.
//! - At most one LiDAR cloud per tick, the newest; older ones are dropped and counted.
//! - The tick itself allocates nothing (`scenarios/tests/follower.rs` proves it); around it,
//!   this loop copies the joint command into Zenoh's buffer when it sends it, and a LiDAR cloud
//!   arrives as a decoded `Vec` from Zenoh's thread. Neither waits.

use crate::config::FollowerConfig;
use crate::controller::{Follower, FollowerError, TickReport};
use crate::model::RobotModel;
use crate::port::{Controller, LeaderInput, Sensors, Telemetry, TickCounters};
use crate::process::go2::{Go2Options, Go2Robot};
use crate::process::robot::RobotPort;
use crate::process::robot_port::{
    self, MAX_SENSOR_LEAP_S, RobotClient, imu, joint_command_message, joint_state, vector3,
};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tandem_shared::command::{JointCommand, VelocityCommand};
use tandem_shared::keys::Topic;
use tandem_shared::link::{CommandVerdict, LinkCounts, LinkMonitor};
use tandem_shared::live::LiveServer;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{Twist, TwistStamped, Wrench, WrenchStamped};
use tandem_shared::msg::sensor_msgs::{Imu, JointState};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::{self, CbfState, CommandReceived, GaitState, Heartbeat};
use tandem_shared::recorder::{
    Channel, McapRecorder, RecorderError, RecorderHandle, RecorderOptions, RecorderThread,
};
use tandem_shared::transport::{
    Node, Publisher, RejectedCommands, Subscription, TransportConfig, TransportError,
};

/// The follower configuration's `[link]` table: the leader link and telemetry of
/// `tandem-follower run`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    /// The leader counts as lost after this long without a heartbeat [s].
    pub heartbeat_timeout_s: f64,
    /// Rate of the status and telemetry messages [Hz].
    pub telemetry_hz: f64,
}

impl Default for LinkParams {
    fn default() -> Self {
        Self { heartbeat_timeout_s: 0.3, telemetry_hz: 50.0 }
    }
}

impl LinkParams {
    /// Checks the timeout and the telemetry rate against the control rate `rate_hz`, naming the
    /// key.
    pub fn validate(&self, rate_hz: f64) -> Result<(), crate::config::ConfigError> {
        use crate::config::{check, positive};
        check(positive(self.heartbeat_timeout_s), "link.heartbeat_timeout_s", "expected > 0")?;
        check(
            positive(self.telemetry_hz) && self.telemetry_hz <= rate_hz,
            "link.telemetry_hz",
            "expected 0 < rate ≤ control.rate_hz",
        )
    }
}

/// Why the follower process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The controller could not be built from the configuration.
    #[error(transparent)]
    Follower(#[from] FollowerError),
    /// The network.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The recording.
    #[error(transparent)]
    Recorder(#[from] RecorderError),
    /// The live view could not start (the port is taken, the certificate unreadable).
    #[error(transparent)]
    Live(#[from] tandem_shared::live::LiveError),
    /// The robot port: the robot cannot be reached or driven (a DDS error, a refused
    /// engagement, the watchdog, a guard).
    #[error("robot: {0}")]
    Robot(Box<dyn std::error::Error + Send + Sync>),
    /// The telemetry thread could not start, or panicked.
    #[error("telemetry thread: {0}")]
    Telemetry(String),
}

/// How the process runs.
#[derive(Debug, Clone)]
pub struct RuntimeOptions {
    /// This robot's name: the keys it answers on.
    pub robot: String,
    /// The network.
    pub transport: TransportConfig,
    /// Where to record the run (MCAP), if anywhere.
    pub record: Option<PathBuf>,
    /// Stop after this long on the robot's clock (a scripted trial); forever when `None` [s].
    pub duration_s: Option<f64>,
    /// Record the sensors and joint command of every this-many-th tick (1: all; 0: none).
    pub record_every: u64,
    /// Serve the recording as it is written to a live view (Foxglove), if given.
    pub live: Option<tandem_shared::live::LiveOptions>,
    /// The robot port: a robot over Zenoh, or a Go2 over DDS.
    pub port: RobotChoice,
}

/// Which robot port `tandem-follower run` drives.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotChoice {
    /// A robot over Zenoh (the scenario runner's simulated robots).
    Zenoh,
    /// A Go2 over DDS on its wired interface (the real robot, or its twin).
    Go2(Go2Options),
}

/// What a run did, for the exit message.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunReport {
    /// The controller's counters (ticks, fallbacks, MPC and QP failures, overloads), summed
    /// over every controller of the run (one more after each robot clock reset).
    pub counters: TickCounters,
    /// The leader link's counters.
    pub link: LinkCounts,
    /// Payloads that did not decode.
    pub malformed: u64,
    /// Puts and deletes refused by access control (another certificate's name, a wildcard key).
    pub rejected: u64,
    /// Telemetry snapshots dropped because the telemetry thread was behind.
    pub telemetry_dropped: u64,
    /// LiDAR clouds handed to the CBF.
    pub clouds: u64,
    /// LiDAR clouds dropped unused (a newer one came within the tick).
    pub clouds_dropped: u64,
    /// Sensor sets refused (off the robot's clock, or not tandem's 12 joints).
    pub sensors_refused: u64,
    /// Times the robot's clock went backwards.
    pub robot_clock_resets: u64,
    /// Answers sent again because the robot repeated its sensors (a lost joint command).
    pub answers_repeated: u64,
    /// Robot time at the end [s].
    pub time_s: f64,
    /// The live view's messages published and dropped (its queue full), with `--live`.
    pub live: Option<(u64, u64)>,
    /// The wall time between one tick's start and the next's: the loop's period and its
    /// jitter.
    pub periods: PeriodHistogram,
}

/// Loop periods in 10 µs bins up to 50 ms (longer ones in the last bin): quantiles without
/// keeping every sample, and nothing allocated per tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodHistogram {
    bins: [u32; PERIOD_BINS],
    count: u64,
    max_s: f64,
}

const PERIOD_BINS: usize = 5000;
const PERIOD_BIN_S: f64 = 10e-6;

impl Default for PeriodHistogram {
    fn default() -> Self {
        Self { bins: [0; PERIOD_BINS], count: 0, max_s: 0.0 }
    }
}

impl PeriodHistogram {
    /// Counts one period [s].
    pub fn record(&mut self, period_s: f64) {
        let bin = ((period_s / PERIOD_BIN_S) as usize).min(PERIOD_BINS - 1);
        self.bins[bin] = self.bins[bin].saturating_add(1);
        self.count += 1;
        self.max_s = self.max_s.max(period_s);
    }

    /// Periods counted.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The longest period [s].
    pub fn max_s(&self) -> f64 {
        self.max_s
    }

    /// The `q` quantile (0-1) [s], to the bin's upper edge; `None` before any period.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (bin, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return Some((bin + 1) as f64 * PERIOD_BIN_S);
            }
        }
        None
    }
}

/// Largest heartbeat or command payload taken; anything longer is malformed.
const MAX_LINK_BYTES: usize = 256;

/// The follower's side of the link to its leader (the leader's side is the leader crate's
/// `LeaderLink`): a [`LinkMonitor`] fed by Zenoh's callbacks.
pub struct FollowerLink {
    monitor: Arc<Mutex<LinkMonitor>>,
    /// The robot clock as f64 bits, for stamping arrivals in the callbacks.
    clock: Arc<AtomicU64>,
    _subscriptions: [Subscription; 2],
}

/// What the leader link records, from Zenoh's callbacks: every command with what was done with
/// it, and every heartbeat, each at its arrival on the robot's clock.
pub struct LinkRecording {
    handle: RecorderHandle,
    commands: Channel<CommandReceived>,
    heartbeats: Channel<Heartbeat>,
}

/// A robot-clock time as a recording's nanoseconds (0 before the first tick).
fn log_time_ns(time_s: f64) -> u64 {
    (time_s * 1e9).max(0.0) as u64
}

impl FollowerLink {
    /// Subscribes to `robot`'s heartbeats (echoing each) and velocity commands, recording both
    /// when `recording` is given.
    pub fn new(
        node: &Node,
        robot: &str,
        config: &FollowerConfig,
        recording: Option<LinkRecording>,
    ) -> Result<Self, TransportError> {
        let monitor = Arc::new(Mutex::new(LinkMonitor::new(
            config.link.heartbeat_timeout_s,
            config.control.command_timeout_s,
        )));
        let clock = Arc::new(AtomicU64::new(f64::NEG_INFINITY.to_bits()));
        let mut echo: Publisher<Heartbeat> = node.publisher(robot, Topic::HeartbeatEcho)?;
        // Each callback records through a handle of its own (a handle's buffers are its own).
        let heartbeat_recording =
            recording.as_ref().map(|r| (r.handle.clone(), r.heartbeats.clone()));
        let (m, c) = (Arc::clone(&monitor), Arc::clone(&clock));
        let heartbeats =
            node.subscribe::<Heartbeat, _>(robot, Topic::Heartbeat, MAX_LINK_BYTES, move |beat| {
                // Echo first: the round trip should not include the bookkeeping.
                let _ = echo.put(&beat);
                // The clock is read under the monitor's lock, which a clock reset holds while it
                // sets the new clock: no arrival is stamped on the old clock after a reset.
                let Ok(mut monitor) = m.lock() else { return };
                let now = f64::from_bits(c.load(Ordering::Relaxed));
                let sent = beat.header.stamp.to_seconds();
                monitor.on_heartbeat(now, sent, beat.sequence, beat.round_trip_s, beat.session);
                drop(monitor);
                if let Some((handle, channel)) = &heartbeat_recording {
                    // A full or failed recording counts its drops; the link goes on.
                    let _ = handle.write(channel, log_time_ns(now), &beat);
                }
            })?;
        let (m, c) = (Arc::clone(&monitor), Arc::clone(&clock));
        let commands =
            node.subscribe::<TwistStamped, _>(robot, Topic::CmdVel, MAX_LINK_BYTES, move |cmd| {
                let command = VelocityCommand::from_twist(&cmd.twist);
                let sent_s = cmd.header.stamp.to_seconds();
                let Ok(mut monitor) = m.lock() else { return };
                let now = f64::from_bits(c.load(Ordering::Relaxed));
                let verdict = monitor.on_command(now, sent_s, command);
                drop(monitor);
                if let Some(r) = &recording {
                    let received = CommandReceived {
                        header: Header::new(Time::from_seconds(now.max(0.0)), ""),
                        sent_s,
                        vx: command.vx,
                        vy: command.vy,
                        yaw_rate: command.yaw_rate,
                        verdict: match verdict {
                            CommandVerdict::Accepted => CommandReceived::VERDICT_ACCEPTED,
                            CommandVerdict::Stale => CommandReceived::VERDICT_STALE,
                            CommandVerdict::OutOfOrder => CommandReceived::VERDICT_OUT_OF_ORDER,
                            CommandVerdict::Future => CommandReceived::VERDICT_FUTURE,
                        },
                    };
                    let _ = r.handle.write(&r.commands, log_time_ns(now), &received);
                }
            })?;
        Ok(Self { monitor, clock, _subscriptions: [heartbeats, commands] })
    }

    /// Sets the clock the callbacks stamp arrivals with, and returns the leader's input at
    /// `time_s` and whether the leader is alive.
    pub fn input(&self, time_s: f64) -> (LeaderInput, bool) {
        self.clock.store(time_s.to_bits(), Ordering::Relaxed);
        let Ok(monitor) = self.monitor.lock() else { return (LeaderInput::NONE, false) };
        let input = monitor
            .command(time_s)
            .map_or(LeaderInput::NONE, |(command, age_s)| LeaderInput { command, age_s });
        (input, monitor.leader_alive(time_s))
    }

    /// The robot's clock changed, to `time_s` ([`LinkMonitor::clock_reset`]): the new clock is
    /// set under the monitor's lock, so every arrival from here on is stamped on it.
    pub fn clock_reset(&self, time_s: f64) {
        if let Ok(mut monitor) = self.monitor.lock() {
            self.clock.store(time_s.to_bits(), Ordering::Relaxed);
            monitor.clock_reset();
        }
    }

    /// Counters, latency and loss.
    pub fn health(&self) -> (LinkCounts, Option<f64>, f64) {
        self.monitor
            .lock()
            .map_or((LinkCounts::default(), None, 0.0), |m| (m.counts(), m.latency_s(), m.loss()))
    }
}

/// What the control thread hands the telemetry thread.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    time_s: f64,
    mode: u8,
    leader_alive: bool,
    status: TickReport,
    /// The counters of every controller of the run so far.
    counters: TickCounters,
    telemetry: Telemetry,
    stance_fraction: f64,
    link: LinkCounts,
    latency_s: Option<f64>,
    loss: f64,
    malformed: u64,
    ticks_over_budget: u64,
    tick_mean_s: f64,
    tick_max_s: f64,
    robot_clock_resets: u64,
    sensors_refused: u64,
    clouds_dropped: u64,
}

/// Telemetry snapshots waiting for the telemetry thread.
const TELEMETRY_QUEUE: usize = 64;

/// Ticks waiting to be recorded: a second at 500 Hz.
const TICK_QUEUE: usize = 512;

/// How often the telemetry thread asks Zenoh for the count of rejected commands.
const REJECTED_EVERY: Duration = Duration::from_secs(1);

/// The telemetry side: publishers and the recording, on their own thread.
struct TelemetrySink {
    status: Publisher<tandem_msgs::FollowerStatus>,
    wrench: Publisher<WrenchStamped>,
    twist: Publisher<TwistStamped>,
    gait: Publisher<GaitState>,
    cbf: Publisher<CbfState>,
    recorder: Option<Recording>,
    rejected: RejectedCommands,
    /// The last count read, and when it was asked for.
    rejected_count: u64,
    rejected_read_at: Option<Instant>,
}

/// The run's MCAP file, enough to reconstruct an incident: the telemetry, every command with
/// what was done with it and every heartbeat ([`LinkRecording`]), and the sensors and joint
/// commands of every [`RuntimeOptions::record_every`]-th tick. Written on the recorder's own
/// thread, flushed and synced to disk every second, so that even a killed run or a power cut
/// leaves its complete chunks; an existing file is never overwritten.
struct Recording {
    thread: RecorderThread,
    handle: RecorderHandle,
    status: Channel<tandem_msgs::FollowerStatus>,
    wrench: Channel<WrenchStamped>,
    twist: Channel<TwistStamped>,
    gait: Channel<GaitState>,
    cbf: Channel<CbfState>,
    joint_states: Channel<JointState>,
    imu: Channel<Imu>,
    tick_input: Channel<tandem_msgs::TickInput>,
    joint_command: Channel<tandem_msgs::JointCommand>,
    commands: Channel<CommandReceived>,
    heartbeats: Channel<Heartbeat>,
}

impl Recording {
    /// Opens the file (which must not exist), records what replaying it needs of the
    /// controller ([`robot_port::follower_metadata`]), and feeds `live` too if given.
    fn open(
        path: &Path,
        robot: &str,
        config: &FollowerConfig,
        live: Option<&mut LiveServer>,
    ) -> Result<Self, RecorderError> {
        let options = RecorderOptions { sync: true, create_new: true, ..Default::default() };
        let mut recorder = McapRecorder::create_new(path)?;
        let metadata = robot_port::follower_metadata(robot, "go2", config);
        recorder.metadata(robot_port::FOLLOWER_METADATA, metadata)?;
        if let Some(sink) = live.and_then(LiveServer::sink) {
            recorder.live(sink)?;
        }
        let thread = RecorderThread::start(recorder, options)?;
        let handle = thread.handle();
        let topic = |t: &str| format!("/{robot}/{t}");
        Ok(Recording {
            status: handle.channel(&topic("status"))?,
            wrench: handle.channel(&topic("estimated_wrench"))?,
            twist: handle.channel(&topic("base_twist"))?,
            gait: handle.channel(&topic("gait_state"))?,
            cbf: handle.channel(&topic("cbf_state"))?,
            joint_states: handle.channel(&topic("joint_states"))?,
            imu: handle.channel(&topic("imu"))?,
            tick_input: handle.channel(&topic("tick_input"))?,
            joint_command: handle.channel(&topic("joint_command"))?,
            commands: handle.channel(&topic("cmd_vel_received"))?,
            heartbeats: handle.channel(&topic("heartbeat"))?,
            handle,
            thread,
        })
    }

    /// What the leader link's callbacks record through.
    fn link(&self) -> LinkRecording {
        LinkRecording {
            handle: self.handle.clone(),
            commands: self.commands.clone(),
            heartbeats: self.heartbeats.clone(),
        }
    }

    /// Records one tick's sensors and joint command.
    fn tick(&self, tick: &TickSample) {
        let t = log_time_ns(tick.time_s);
        let _ = self.handle.write(
            &self.joint_states,
            t,
            &joint_state(tick.time_s, &tick.sensors.joints),
        );
        let _ = self.handle.write(&self.imu, t, &imu(tick.time_s, &tick.sensors.imu));
        let input = robot_port::tick_input(&tick.sensors, &tick.leader);
        let _ = self.handle.write(&self.tick_input, t, &input);
        let command = joint_command_message(tick.time_s, &tick.command);
        let _ = self.handle.write(&self.joint_command, t, &command);
    }
}

/// One tick's input and output, for the recording.
#[derive(Debug, Clone, Copy)]
struct TickSample {
    time_s: f64,
    sensors: Sensors,
    leader: LeaderInput,
    command: JointCommand,
}

/// What the control thread hands the telemetry thread, in two queues so that a burst of ticks
/// to record never crowds out the status.
struct Queues {
    snapshots: SyncSender<Snapshot>,
    ticks: SyncSender<TickSample>,
}

impl TelemetrySink {
    fn new(node: &Node, robot: &str, recorder: Option<Recording>) -> Result<Self, RuntimeError> {
        Ok(Self {
            status: node.publisher(robot, Topic::Status)?,
            wrench: node.publisher(robot, Topic::EstimatedWrench)?,
            twist: node.publisher(robot, Topic::BaseTwist)?,
            gait: node.publisher(robot, Topic::GaitState)?,
            cbf: node.publisher(robot, Topic::CbfState)?,
            recorder,
            rejected: node.rejected_commands(),
            rejected_count: 0,
            rejected_read_at: None,
        })
    }

    /// Publishes and records one snapshot. Neither a network error (the link may come back)
    /// nor a full recorder queue (counted in the recording's summary) stops the run.
    fn publish(&mut self, s: &Snapshot) {
        if self.rejected_read_at.is_none_or(|at| at.elapsed() >= REJECTED_EVERY) {
            self.rejected_read_at = Some(Instant::now());
            // A failed read keeps the last count; the next one will tell.
            if let Ok(count) = self.rejected.count() {
                self.rejected_count = count;
            }
        }
        let header = |frame: &str| Header::new(Time::from_seconds(s.time_s), frame);
        let status = tandem_msgs::FollowerStatus {
            header: header(""),
            mode: s.mode,
            leader_alive: s.leader_alive,
            link_latency_s: s.latency_s.unwrap_or(-1.0),
            link_loss: s.loss,
            heartbeats_received: s.link.heartbeats_received,
            heartbeats_missed: s.link.heartbeats_missed,
            commands_accepted: s.link.commands_accepted,
            commands_stale: s.link.commands_stale,
            commands_out_of_order: s.link.commands_out_of_order,
            commands_rejected: self.rejected_count,
            messages_malformed: s.malformed,
            ticks: s.counters.ticks,
            fallbacks: s.counters.fallbacks,
            mpc_solves: s.counters.mpc_solves,
            mpc_failures: s.counters.mpc_failures,
            mpc_posts_dropped: s.counters.mpc_posts_dropped,
            qp_unconverged: s.counters.qp_unconverged,
            overloads: s.counters.overloads,
            ticks_over_budget: s.ticks_over_budget,
            tick_mean_s: s.tick_mean_s,
            tick_max_s: s.tick_max_s,
            recording_failed: self.recorder.as_ref().is_some_and(|r| r.handle.is_failed()),
            recording_dropped: self.recorder.as_ref().map_or(0, |r| r.handle.dropped()),
            commands_future: s.link.commands_future,
            heartbeats_future: s.link.heartbeats_future,
            leader_sessions: s.link.leader_sessions,
            robot_clock_resets: s.robot_clock_resets,
            sensors_refused: s.sensors_refused,
            clouds_dropped: s.clouds_dropped,
        };
        let wrench = WrenchStamped {
            header: header("world"),
            wrench: Wrench {
                force: vector3(&s.telemetry.base_force),
                torque: vector3(&Vector3::zeros()),
            },
        };
        let twist = TwistStamped {
            header: header("world"),
            twist: Twist {
                linear: vector3(&s.telemetry.velocity),
                angular: vector3(&Vector3::zeros()),
            },
        };
        let taps = &s.status.taps;
        let gait = GaitState {
            header: header(""),
            period_s: s.telemetry.gait_period_s,
            stance_fraction: s.stance_fraction,
            target_height_m: taps.height_m,
            stability_margin_m: taps.margin_m,
            taps_branch: match taps.branch {
                crate::locomotion::taps::TapsBranch::Stable => GaitState::BRANCH_STABLE,
                crate::locomotion::taps::TapsBranch::Marginal => GaitState::BRANCH_MARGINAL,
                crate::locomotion::taps::TapsBranch::Unstable => GaitState::BRANCH_UNSTABLE,
            },
            scheduled_stance: s.status.stance,
            contact: s.status.contact_probability.map(|p| p >= 0.5),
        };
        let barrier = &s.status.cbf;
        let position = s.status.pose.translation.vector;
        let obstacle = position.xy() + barrier.direction * barrier.distance_m.min(1e6);
        let cbf = CbfState {
            header: header("world"),
            has_obstacle: barrier.obstacle,
            stale: barrier.stale,
            distance_m: if barrier.obstacle { barrier.distance_m } else { -1.0 },
            obstacle: vector3(&Vector3::new(obstacle.x, obstacle.y, position.z)),
            barrier: if barrier.obstacle { barrier.h } else { 0.0 },
            correction_mps2: barrier.correction,
            points_in_crop: u32::try_from(s.status.cloud.in_crop).unwrap_or(u32::MAX),
            points_self_filtered: u32::try_from(s.status.cloud.self_filtered).unwrap_or(u32::MAX),
        };
        let _ = self.status.put(&status);
        let _ = self.wrench.put(&wrench);
        let _ = self.twist.put(&twist);
        let _ = self.gait.put(&gait);
        let _ = self.cbf.put(&cbf);
        if let Some(r) = &self.recorder {
            let t = (s.time_s * 1e9).max(0.0) as u64;
            let _ = r.handle.write(&r.status, t, &status);
            let _ = r.handle.write(&r.wrench, t, &wrench);
            let _ = r.handle.write(&r.twist, t, &twist);
            let _ = r.handle.write(&r.gait, t, &gait);
            let _ = r.handle.write(&r.cbf, t, &cbf);
        }
    }

    fn run(
        mut self,
        snapshots: &Receiver<Snapshot>,
        ticks: &Receiver<TickSample>,
    ) -> Result<(), RecorderError> {
        use std::sync::mpsc::RecvTimeoutError;
        loop {
            let ended = match snapshots.recv_timeout(Duration::from_millis(20)) {
                Ok(snapshot) => {
                    self.publish(&snapshot);
                    false
                }
                Err(RecvTimeoutError::Timeout) => false,
                Err(RecvTimeoutError::Disconnected) => true,
            };
            for tick in ticks.try_iter() {
                if let Some(r) = &self.recorder {
                    r.tick(&tick);
                }
            }
            if ended {
                break;
            }
        }
        if let Some(r) = self.recorder {
            r.thread.finish()?;
        }
        Ok(())
    }
}

/// Runs the follower until `shutdown` is set (or `duration_s` of robot time has passed).
pub fn run(
    config: FollowerConfig,
    model: &RobotModel,
    options: &RuntimeOptions,
    shutdown: &AtomicBool,
) -> Result<RunReport, RuntimeError> {
    let follower = Follower::new(config.clone(), model)?;
    let node = Node::open(&options.transport)?;
    // Everything that can fail before the robot port exists: a failure later is damped.
    let mut live = options.live.as_ref().map(LiveServer::start).transpose()?;
    if let Some(live) = &live {
        eprintln!("tandem-follower: live view at {}", live.url());
    }
    let recording = match &options.record {
        Some(path) => Some(Recording::open(path, &options.robot, &config, live.as_mut())?),
        None => None,
    };
    let link_recording = recording.as_ref().map(Recording::link);
    let sink = TelemetrySink::new(&node, &options.robot, recording)?;
    let (snapshots, receiver) = std::sync::mpsc::sync_channel(TELEMETRY_QUEUE);
    let (ticks, tick_receiver) = std::sync::mpsc::sync_channel(TICK_QUEUE);
    let queues = Queues { snapshots, ticks };
    let telemetry = std::thread::Builder::new()
        .name("telemetry".into())
        .spawn(move || sink.run(&receiver, &tick_receiver))
        .map_err(|e| RuntimeError::Telemetry(e.to_string()))?;
    let leader = FollowerLink::new(&node, &options.robot, &config, link_recording)?;
    let parts = Parts { config: &config, model, leader: &leader, node: &node, options, shutdown };
    let driven = match &options.port {
        RobotChoice::Zenoh => RobotClient::new(&node, &options.robot)
            .map_err(RuntimeError::Transport)
            .and_then(|robot| drive(robot, follower, &parts, queues)),
        RobotChoice::Go2(go2) => Go2Robot::open(go2, &config, model, shutdown)
            .map_err(robot_error)
            .and_then(|robot| drive(robot, follower, &parts, queues)),
    };
    // The telemetry thread ends when `drive` drops the queues; it has recorded everything.
    let recorded = telemetry.join();
    let mut report = driven?;
    report.link = leader.health().0;
    report.malformed = node.malformed();
    report.rejected = node.rejected_commands().count().unwrap_or(0);
    match recorded {
        Ok(result) => result?,
        Err(_) => {
            return Err(RuntimeError::Telemetry("it panicked".into()));
        }
    }
    let _ = node.close();
    report.live = live.map(|live| {
        let counts = (live.published(), live.dropped());
        live.stop();
        counts
    });
    Ok(report)
}

fn robot_error(error: impl std::error::Error + Send + Sync + 'static) -> RuntimeError {
    RuntimeError::Robot(Box::new(error))
}

/// What the control loop borrows from [`run`].
struct Parts<'a> {
    config: &'a FollowerConfig,
    model: &'a RobotModel,
    leader: &'a FollowerLink,
    node: &'a Node,
    options: &'a RuntimeOptions,
    shutdown: &'a AtomicBool,
}

/// Drives `robot` until the flag or the duration, then leaves it damped, whatever ended the
/// loop (the flag, the duration, an error, a panic in the tick); only then does an error or a
/// panic go on. Dropping `queues` at the end lets the telemetry thread finish.
fn drive<P: RobotPort>(
    mut robot: P,
    mut follower: Follower,
    parts: &Parts<'_>,
    queues: Queues,
) -> Result<RunReport, RuntimeError> {
    let config = parts.config;
    let damping = JointCommand { kd: [config.control.fallback_damping; 12], ..JointCommand::OFF };
    let mut report = RunReport::default();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        control_loop(&mut follower, &mut robot, parts, &queues, &mut report)
    }));
    let damped = robot.damp(report.time_s, &damping);
    // The recording is finished before a panic goes on: it holds what led to it.
    drop(queues);
    let outcome = match outcome {
        Ok(outcome) => outcome,
        Err(panic) => std::panic::resume_unwind(panic),
    };
    report.counters = report.counters.plus(&follower.report().counters);
    let stats = robot.stats();
    report.answers_repeated = stats.answers_repeated;
    report.clouds_dropped = stats.clouds_dropped;
    report.sensors_refused = stats.sensors_refused;
    outcome?;
    damped.map_err(robot_error)?;
    Ok(report)
}

/// The control loop of [`run`]: one tick per new sensor set, until the flag or the duration.
fn control_loop<P: RobotPort>(
    follower: &mut Follower,
    robot: &mut P,
    parts: &Parts<'_>,
    queues: &Queues,
    report: &mut RunReport,
) -> Result<(), RuntimeError> {
    let Parts { config, model, leader, node, options, shutdown } = *parts;
    let period_s = 1.0 / config.control.rate_hz;
    let telemetry_every =
        (config.control.rate_hz / config.link.telemetry_hz).round().max(1.0) as u64;
    let mut command = JointCommand::OFF;
    let (mut tick_sum_s, mut tick_max_s, mut ticks_in_window, mut over_budget) =
        (0.0, 0.0f64, 0u64, 0u64);
    let mut start_s = None;
    let mut last_s: Option<f64> = None;
    let mut last_began: Option<Instant> = None;
    while !shutdown.load(Ordering::Relaxed) {
        let Some(sensors) = robot.next(Duration::from_millis(100)).map_err(robot_error)? else {
            continue;
        };
        let now = sensors.time_s;
        if last_s.is_some_and(|last| now < last || now - last > MAX_SENSOR_LEAP_S) {
            // The robot's clock changed (a restarted robot or simulator): the port has taken
            // its new clock after a few sets off the old one, and every time kept on the old
            // one is void: the leader link's, and the controller's (its gait and plans, its filters,
            // the CBF's last cloud). The controller starts afresh, as at start-up: its counts
            // go on in the report.
            report.counters = report.counters.plus(&follower.report().counters);
            *follower = Follower::new(config.clone(), model)?;
            leader.clock_reset(now);
            report.robot_clock_resets += 1;
            start_s = Some(now);
        }
        last_s = Some(now);
        let start = *start_s.get_or_insert(now);
        report.time_s = now;
        // One cloud a tick, the newest (the port keeps only that one): the CBF sees the newest
        // obstacle in this tick.
        if let Some(cloud) = robot.cloud() {
            follower.lidar(cloud.time_s, &cloud.points);
            report.clouds += 1;
        }
        let (input, alive) = leader.input(now);
        let fallbacks_before = follower.report().counters.fallbacks;
        let began = Instant::now();
        if let Some(previous) = last_began.replace(began) {
            report.periods.record((began - previous).as_secs_f64());
        }
        follower.tick(&sensors, &input, &mut command);
        let took_s = began.elapsed().as_secs_f64();
        robot.send(now, &command).map_err(robot_error)?;
        if options.record.is_some()
            && options.record_every > 0
            && follower.report().counters.ticks.is_multiple_of(options.record_every)
        {
            let tick = TickSample { time_s: now, sensors, leader: input, command };
            if queues.ticks.try_send(tick).is_err() {
                report.telemetry_dropped += 1;
            }
        }
        tick_sum_s += took_s;
        tick_max_s = tick_max_s.max(took_s);
        ticks_in_window += 1;
        over_budget += u64::from(took_s > period_s);
        let status = *follower.report();
        if status.counters.ticks.is_multiple_of(telemetry_every) {
            let (link, latency_s, loss) = leader.health();
            let mode = if status.counters.fallbacks > fallbacks_before {
                tandem_msgs::FollowerStatus::MODE_DAMPING
            } else if status.overloaded {
                tandem_msgs::FollowerStatus::MODE_STOPPING
            } else if alive {
                tandem_msgs::FollowerStatus::MODE_FOLLOWING
            } else {
                tandem_msgs::FollowerStatus::MODE_LEADER_LOST
            };
            let snapshot = Snapshot {
                time_s: now,
                mode,
                leader_alive: alive,
                status,
                counters: report.counters.plus(&status.counters),
                telemetry: follower.telemetry_now(),
                stance_fraction: config.gait.stance_fraction,
                link,
                latency_s,
                loss,
                malformed: node.malformed(),
                ticks_over_budget: over_budget,
                tick_mean_s: tick_sum_s / ticks_in_window as f64,
                tick_max_s,
                robot_clock_resets: report.robot_clock_resets,
                sensors_refused: robot.stats().sensors_refused,
                clouds_dropped: robot.stats().clouds_dropped,
            };
            if queues.snapshots.try_send(snapshot).is_err() {
                report.telemetry_dropped += 1;
            }
            (tick_sum_s, tick_max_s, ticks_in_window) = (0.0, 0.0, 0);
        }
        if options.duration_s.is_some_and(|d| now - start >= d) {
            break;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::PeriodHistogram;

    #[test]
    fn period_quantiles_come_from_the_bins() {
        let mut periods = PeriodHistogram::default();
        assert_eq!(periods.quantile(0.5), None);
        for _ in 0..99 {
            periods.record(0.002_005);
        }
        periods.record(0.020_5);
        periods.record(1.0); // beyond the last bin: counted there, and its maximum kept
        assert_eq!(periods.count(), 101);
        let near = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-9;
        assert!(near(periods.quantile(0.5), 0.002_01));
        assert!(near(periods.quantile(0.98), 0.002_01));
        assert!(near(periods.quantile(0.99), 0.020_51));
        assert!(near(periods.quantile(1.0), 0.05));
        assert_eq!(periods.max_s(), 1.0);
    }
}
