//! A DDS twin of the Go2 (`tandem-scenarios run FILE --go2-dds`): each simulated follower is
//! served on the robot's own topics, types, QoS and CRC, so that the unchanged
//! `tandem-follower run --robot go2` drives it as it drives a real Go2.
//!
//! [`Go2Twin`] is a [`Controller`] to the runner. Each control tick, paced to the robot's 500 Hz
//! of wall time, it publishes the simulated sensors as a signed `LowState` on `rt/lowstate`,
//! takes every `LowCmd` that came on `rt/lowcmd` since, and applies the newest valid one
//! until a newer comes, as the robot's motors do: a command whose CRC does not match is
//! refused and counted, as the robot refuses it, and so is one sent while the vendor
//! controller still holds the motors. A [`MotionSwitcher`] answers the motion-switcher
//! service as the robot does. LiDAR clouds go out on `rt/utlidar/cloud`.
//!
//! Unlike the Zenoh robot port, the twin does not wait for the follower: a late command
//! misses its tick, as on the robot. When the machine cannot keep the pace, the ticks that
//! started late are counted ([`Go2Twin::late_ticks`]) and the runner says so.

use crate::controller::{Controller, LeaderInput, Sensors};
use crate::remote::FollowerTelemetry;
use crate::runner::RunError;
use crate::scenario::{ControllerSpec, ValidScenario};
use crate::sim::{RobotState, WorldSpec};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tandem_follower::config::FollowerConfig;
use tandem_follower::port::{ControllerFailure, Telemetry};
use tandem_follower::{Quadruped, Vector12};
use tandem_shared::command::{JointCommand, VelocityCommand};
use tandem_shared::dds::{DdsConfig, DdsError, Participant, Reader, Writer, sport_command};
use tandem_shared::go2::{self, MODE_PASSIVE, POS_STOP_F, VEL_STOP_F};
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::sensor_msgs::PointCloud2;
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::unitree_api::{Request, Response, ResponseHeader, ResponseStatus};
use tandem_shared::msg::unitree_go::{LowCmd, LowState, SportModeState, TimeSpec};
use tandem_shared::transport::{Node, Publisher, TransportError};

/// How long the follower may leave the twin without a command once it has sent one, before
/// the run fails.
pub const SILENCE_TIMEOUT: Duration = Duration::from_secs(5);

/// The Go2's low-level rate [Hz].
pub const ROBOT_RATE_HZ: f64 = 500.0;

/// A tick that starts this far behind its time counts as late.
const LATE: Duration = Duration::from_millis(2);

/// Where the twin serves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TwinOptions {
    /// The network interface (loopback for a simulation).
    pub interface: String,
    /// The first robot's DDS domain; each further follower takes the next.
    pub domain: u16,
}

impl Default for TwinOptions {
    /// Loopback, domain 1: the vendor's simulator's choice, away from a real robot's 0.
    fn default() -> Self {
        Self { interface: "lo".into(), domain: 1 }
    }
}

/// Why the twin could not start.
#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    /// DDS.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// The follower's telemetry over Zenoh.
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// The twin's counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TwinCounts {
    /// `LowState`s published.
    pub states: u64,
    /// `LowCmd`s applied.
    pub commands: u64,
    /// `LowCmd`s refused for their CRC.
    pub bad_crc: u64,
    /// `LowCmd`s refused because the vendor controller held the motors.
    pub while_vendor: u64,
    /// Ticks that started late.
    pub late_ticks: u64,
}

/// The motion-switcher service of one robot: CheckMode, SelectMode, ReleaseMode, answered on
/// its own thread. The robot starts under the vendor's `normal` mode.
pub struct MotionSwitcher {
    mode: Arc<Mutex<String>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl MotionSwitcher {
    /// Serves on `participant`.
    pub fn serve(participant: &Participant) -> Result<Self, DdsError> {
        let mut requests: Reader<Request> =
            participant.reader(&go2::request_topic(go2::MOTION_SWITCHER_SERVICE))?;
        let mut responses: Writer<Response> =
            participant.writer(&go2::response_topic(go2::MOTION_SWITCHER_SERVICE))?;
        let mode = Arc::new(Mutex::new(String::from("normal")));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, s) = (Arc::clone(&mode), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("twin-switcher".into())
            .spawn(move || {
                while !s.load(Ordering::Acquire) {
                    let Ok(Some(request)) = requests.wait(Duration::from_millis(20)) else {
                        continue;
                    };
                    let response = answer(&m, &request);
                    let _ = responses.write(&response);
                }
            })
            .map_err(|e| DdsError::Thread(e.to_string()))?;
        Ok(Self { mode, stop, thread: Some(thread) })
    }

    /// The active mode ("" when released).
    pub fn mode(&self) -> String {
        self.mode.lock().map(|m| m.clone()).unwrap_or_default()
    }
}

impl Drop for MotionSwitcher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The robot's answer to one motion-switcher request; an unknown API is answered with a
/// non-zero status, as the robot's services do.
fn answer(mode: &Mutex<String>, request: &Request) -> Response {
    let identity = request.header.identity;
    let mut mode = mode.lock().unwrap_or_else(|e| e.into_inner());
    let (code, data) = match identity.api_id {
        go2::MOTION_SWITCHER_CHECK_MODE => {
            (0, serde_json::json!({ "form": "0", "name": *mode }).to_string())
        }
        go2::MOTION_SWITCHER_SELECT_MODE => {
            match serde_json::from_str::<serde_json::Value>(&request.parameter)
                .ok()
                .and_then(|p| p.get("name").and_then(|n| n.as_str()).map(String::from))
            {
                Some(name) => {
                    *mode = name;
                    (0, String::new())
                }
                None => (3102, String::new()),
            }
        }
        go2::MOTION_SWITCHER_RELEASE_MODE => {
            mode.clear();
            (0, String::new())
        }
        _ => (3203, String::new()),
    };
    Response {
        header: ResponseHeader { identity, status: ResponseStatus { code } },
        data,
        binary: Vec::new(),
    }
}

/// One simulated Go2 served over DDS.
pub struct Go2Twin {
    rate_hz: f64,
    state: LowState,
    states: Writer<LowState>,
    commands: Reader<LowCmd>,
    clouds: Writer<PointCloud2>,
    /// The simulation clock over Zenoh, for the leader processes.
    clock: Publisher<Time>,
    switcher: MotionSwitcher,
    applied: JointCommand,
    telemetry: FollowerTelemetry,
    pace: Option<(Instant, u64)>,
    last_command: Option<Instant>,
    counts: TwinCounts,
    failure: Option<ControllerFailure>,
    name: String,
    // Last: the writers and readers above must go before their participant.
    _participant: Participant,
}

impl Drop for Go2Twin {
    /// Says when the machine could not keep the robot's pace.
    fn drop(&mut self) {
        let c = &self.counts;
        if c.late_ticks > 0 {
            eprintln!(
                "go2 twin {}: {} of {} ticks started more than {} ms late (this machine did not keep the robot's pace)",
                self.name,
                c.late_ticks,
                c.states,
                LATE.as_millis()
            );
        }
        if c.bad_crc > 0 || c.while_vendor > 0 {
            eprintln!(
                "go2 twin {}: refused {} LowCmd with a bad CRC and {} sent while the vendor controller held the motors",
                self.name, c.bad_crc, c.while_vendor
            );
        }
    }
}

impl Go2Twin {
    /// Serves robot `name` on `options`' interface in `domain`, at the robot's 500 Hz
    /// ([`Go2Twin::with_rate`] for another); the follower's telemetry comes over Zenoh on
    /// `node`.
    pub fn new(
        node: &Node,
        name: &str,
        options: &TwinOptions,
        domain: u16,
    ) -> Result<Self, TwinError> {
        let participant =
            Participant::new(&DdsConfig { domain, interface: Some(options.interface.clone()) })?;
        Ok(Self {
            rate_hz: ROBOT_RATE_HZ,
            state: LowState::default(),
            states: participant.writer(go2::LOWSTATE_TOPIC)?,
            commands: participant.reader(go2::LOWCMD_TOPIC)?,
            clouds: participant.writer(go2::LIDAR_CLOUD_TOPIC)?,
            clock: node.clock_publisher()?,
            switcher: MotionSwitcher::serve(&participant)?,
            applied: JointCommand::OFF,
            telemetry: FollowerTelemetry::new(node, name)?,
            pace: None,
            last_command: None,
            counts: TwinCounts::default(),
            failure: None,
            name: name.into(),
            _participant: participant,
        })
    }

    /// The twin ticking at `rate_hz` (its follower's control rate).
    pub fn with_rate(mut self, rate_hz: f64) -> Self {
        self.rate_hz = rate_hz;
        self
    }

    /// What the twin counted so far.
    pub fn counts(&self) -> TwinCounts {
        self.counts
    }

    /// Whether the follower's controller runs (its telemetry reports ticks): before, it is
    /// engaging the robot (releasing the vendor controller, standing up).
    pub fn engaged(&self) -> bool {
        self.telemetry.latest().is_some_and(|t| t.counters.ticks > 0)
    }

    /// Waits for this tick's time on the wall clock: one period after the last.
    fn pace(&mut self) {
        let period = Duration::from_secs_f64(1.0 / self.rate_hz);
        let (start, ticks) = self.pace.get_or_insert_with(|| (Instant::now(), 0));
        let due = *start + period * u32::try_from(*ticks).unwrap_or(u32::MAX);
        *ticks += 1;
        let now = Instant::now();
        if let Some(wait) = due.checked_duration_since(now) {
            std::thread::sleep(wait);
        } else if now - due > LATE {
            self.counts.late_ticks += 1;
        }
    }

    /// Publishes `sensors` as the robot's signed `LowState`.
    pub fn publish(&mut self, sensors: &Sensors) -> Result<(), DdsError> {
        fill_low_state(&mut self.state, sensors);
        self.states.write(&self.state)?;
        self.counts.states += 1;
        Ok(())
    }

    /// Takes every command that came; the newest valid one is applied from now on.
    pub fn take_commands(&mut self) {
        let vendor = !self.switcher.mode().is_empty();
        while let Ok(Some(command)) = self.commands.take() {
            if !command.crc_ok() {
                self.counts.bad_crc += 1;
            } else if vendor {
                self.counts.while_vendor += 1;
            } else {
                self.applied = joint_command(&command);
                self.counts.commands += 1;
                self.last_command = Some(Instant::now());
            }
        }
    }
}

/// The robot's `LowState` for `sensors`: the 12 leg motors in the SDK's slots, the IMU
/// quaternion w first, a full battery, the tick in milliseconds, signed.
fn fill_low_state(state: &mut LowState, sensors: &Sensors) {
    for j in 0..12 {
        let motor = &mut state.motor_state[go2::sdk_slot(j)];
        motor.mode = go2::MODE_SERVO;
        motor.q = sensors.joints.position[j] as f32;
        motor.dq = sensors.joints.velocity[j] as f32;
        motor.tau_est = sensors.joints.torque[j] as f32;
        motor.temperature = sensors.motor_temperature_c[j].clamp(0.0, 255.0) as u8;
    }
    let imu = &sensors.imu;
    let q = imu.orientation.quaternion();
    state.imu_state.quaternion = [q.w, q.i, q.j, q.k].map(|v| v as f32);
    state.imu_state.gyroscope = imu.angular_velocity.map(|v| v as f32).into();
    state.imu_state.accelerometer = imu.specific_force.map(|v| v as f32).into();
    let (roll, pitch, yaw) = imu.orientation.euler_angles();
    state.imu_state.rpy = [roll, pitch, yaw].map(|v| v as f32);
    state.bms_state.soc = 100;
    state.tick = (sensors.time_s * 1e3) as u32;
    state.sign();
}

/// The torque law's terms of a `LowCmd`, in tandem's joint order: a passive motor gives none,
/// and the stop values (no position or no velocity target) turn that term off.
pub fn joint_command(command: &LowCmd) -> JointCommand {
    let mut out = JointCommand::OFF;
    for j in 0..12 {
        let motor = &command.motor_cmd[go2::sdk_slot(j)];
        if motor.mode == MODE_PASSIVE {
            continue;
        }
        let position = motor.q != POS_STOP_F;
        let velocity = motor.dq != VEL_STOP_F;
        out.position[j] = if position { f64::from(motor.q) } else { 0.0 };
        out.kp[j] = if position { f64::from(motor.kp) } else { 0.0 };
        out.velocity[j] = if velocity { f64::from(motor.dq) } else { 0.0 };
        out.kd[j] = f64::from(motor.kd);
        out.effort[j] = f64::from(motor.tau);
    }
    out
}

impl Controller for Go2Twin {
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Publishes the sensors at this tick's wall time and applies the newest command.
    fn tick(&mut self, sensors: &Sensors, _leader: &LeaderInput, command: &mut JointCommand) {
        self.pace();
        if let Err(error) = self.clock.put(&Time::from_seconds(sensors.time_s)) {
            self.failure = Some(ControllerFailure::Send(error.to_string()));
        }
        if let Err(error) = self.publish(sensors) {
            self.failure = Some(ControllerFailure::Send(error.to_string()));
        }
        self.take_commands();
        if self.last_command.is_some_and(|at| at.elapsed() > SILENCE_TIMEOUT) {
            self.failure.get_or_insert(ControllerFailure::NoAnswer { time_s: sensors.time_s });
        }
        *command = self.applied;
    }

    fn lidar(&mut self, time_s: f64, points: &[[f32; 3]]) {
        let header = Header::new(Time::from_seconds(time_s), "utlidar_lidar");
        let _ = self.clouds.write(&PointCloud2::from_xyz(header, points));
    }

    fn telemetry(&self) -> Option<Telemetry> {
        self.telemetry.latest()
    }

    fn ready(&self) -> bool {
        self.engaged()
    }

    fn failure(&self) -> Option<ControllerFailure> {
        self.failure.clone()
    }
}

/// The scenario's world with each follower lying where it would stand: its joints at the
/// lying pose of its configuration (`go2.lying_pose_rad`), its trunk lowered until the
/// lowest foot touches the ground. A Go2 is engaged only so.
pub fn lying_world(scenario: &ValidScenario) -> Result<WorldSpec, RunError> {
    let mut world = scenario.world().clone();
    for (spec, robot) in world.robots.iter_mut().zip(&scenario.robots) {
        let ControllerSpec::Follower { config } = &robot.controller else { continue };
        let layers = [("scenario", config.clone())];
        let config = FollowerConfig::layered(&layers).map_err(|e| RunError::Twin(e.to_string()))?;
        let quad = Quadruped::from_model(&spec.model).map_err(|e| RunError::Twin(e.to_string()))?;
        let joints = Vector12::from(config.go2.lying_pose());
        let lowest = quad.feet(&joints).positions.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        spec.initial.joints = joints;
        // 5 mm above the ground: the robot settles onto its feet.
        spec.initial.position.z = -lowest + FOOT_RADIUS_M + 0.005;
    }
    Ok(world)
}

/// The Go2's foot sphere radius [m].
const FOOT_RADIUS_M: f64 = 0.022;

/// How far a leader robot's twin domain is from its follower's: the two robots of a pair
/// never share `rt/…` topics.
pub const LEADER_DOMAIN_OFFSET: u16 = 100;

/// A vendor-controlled leader robot served as a Go2 in sport mode: its sport service takes
/// Move and StopMove requests (answering those that want an answer), its motion switcher
/// answers as the robot's does, and its `rt/sportmodestate` is published from the simulator's
/// truth each control tick. The runner's vendor controller walks the robot at the velocity
/// of the last Move.
pub struct SportTwin {
    latest: Arc<Mutex<Option<(Instant, VelocityCommand)>>>,
    states: Writer<SportModeState>,
    state: SportModeState,
    _switcher: MotionSwitcher,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    // Last: the writer above must go before its participant.
    _participant: Participant,
}

impl SportTwin {
    /// Serves the leader robot on `options`' interface in `domain`.
    pub fn new(options: &TwinOptions, domain: u16) -> Result<Self, TwinError> {
        let participant =
            Participant::new(&DdsConfig { domain, interface: Some(options.interface.clone()) })?;
        let mut requests: Reader<Request> =
            participant.reader(&go2::request_topic(go2::SPORT_SERVICE))?;
        let mut responses: Writer<Response> =
            participant.writer(&go2::response_topic(go2::SPORT_SERVICE))?;
        let latest = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let (l, s) = (Arc::clone(&latest), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("twin-sport".into())
            .spawn(move || {
                while !s.load(Ordering::Acquire) {
                    let Ok(Some(request)) = requests.wait(Duration::from_millis(20)) else {
                        continue;
                    };
                    let code = match sport_command(&request) {
                        Some(command) => {
                            if let Ok(mut latest) = l.lock() {
                                *latest = Some((Instant::now(), command));
                            }
                            0
                        }
                        None => 3203,
                    };
                    if !request.header.policy.noreply {
                        let response = Response {
                            header: ResponseHeader {
                                identity: request.header.identity,
                                status: ResponseStatus { code },
                            },
                            data: String::new(),
                            binary: Vec::new(),
                        };
                        let _ = responses.write(&response);
                    }
                }
            })
            .map_err(|e| DdsError::Thread(e.to_string()))?;
        Ok(Self {
            latest,
            states: participant.writer(go2::SPORT_MODE_STATE_TOPIC)?,
            state: SportModeState::default(),
            _switcher: MotionSwitcher::serve(&participant)?,
            stop,
            thread: Some(thread),
            _participant: participant,
        })
    }

    /// The velocity of the last Move (zero after StopMove), aged by its arrival; none before
    /// the first.
    pub fn input(&self) -> LeaderInput {
        match self.latest.lock().ok().and_then(|l| *l) {
            Some((at, command)) => LeaderInput { command, age_s: at.elapsed().as_secs_f64() },
            None => LeaderInput::NONE,
        }
    }

    /// Publishes the robot's sport-mode state at `time_s`: its trunk's position, world
    /// velocity, yaw rate and attitude.
    pub fn publish(&mut self, time_s: f64, robot: &RobotState) -> Result<(), DdsError> {
        let c = &robot.config;
        let s = &mut self.state;
        s.stamp = TimeSpec { sec: time_s.floor() as i32, nanosec: (time_s.fract() * 1e9) as u32 };
        s.position = c.position.map(|v| v as f32).into();
        s.body_height = c.position.z as f32;
        s.velocity = robot.world_linear_velocity().map(|v| v as f32).into();
        s.yaw_speed = robot.world_angular_velocity().z as f32;
        let q = c.orientation.quaternion();
        s.imu_state.quaternion = [q.w, q.i, q.j, q.k].map(|v| v as f32);
        let (roll, pitch, yaw) = c.orientation.euler_angles();
        s.imu_state.rpy = [roll, pitch, yaw].map(|v| v as f32);
        // Locomotion, trotting: the vendor controller walking.
        (s.mode, s.gait_type) = (3, 1);
        self.states.write(&self.state)
    }
}

impl Drop for SportTwin {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}
