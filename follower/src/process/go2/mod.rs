//! The real Go2 as a robot port (`tandem-follower run --robot go2 --iface IFACE`): DDS on the
//! robot's wired interface, `rt/lowstate` in and `rt/lowcmd` out at the robot's 500 Hz, with
//! the exact types, encoding, QoS and CRC of `tandem_shared::go2` and `msg::unitree_go`.
//!
//! Safety, in the order a run meets it:
//! - **Engaging** ([`Go2Robot::open`]): the robot's state must arrive; the vendor controller is
//!   released through the motion-switcher service (and its release confirmed); the robot must
//!   lie (every joint near [`Go2Params::lying_pose`]) unless the operator says it hangs
//!   (`--hung`); then a soft stand-up to the model's `stand` pose. Only then does the
//!   controller run.
//! - **Every exit damps** ([`RobotPort::damp`]): lying down first when standing, then the
//!   damping command, streamed. The vendor controller comes back only on an explicit
//!   `tandem-follower go2-vendor`, with the robot lying.
//! - **The watchdog** (its own thread): `rt/lowstate` silent, or no command from the control
//!   loop, for [`Go2Params::watchdog_s`] damps the robot at once, and the run ends.
//! - **The emergency stop**: the chord [`Go2Params::estop_chord`] held on the robot's own
//!   remote (seen in `rt/lowstate`'s remote bytes and on `rt/wirelesscontroller`) damps the
//!   robot from the state thread, without the control loop or the leader's link.
//! - **Guards**: a command that is not finite is never sent (the robot is damped); position
//!   targets are held in range and torques at the motors' limits; a joint measured beyond its
//!   range or velocity limit, the battery at its limit or a motor at its temperature limit
//!   end the run with a controlled stop (lie down, damp).
//!
//! Time is the port's own monotonic clock, from [`Go2Robot::open`], stamped at each
//! `LowState`'s arrival: a peer cannot steer it, and the leader link judges commands on it.

pub mod convert;
pub mod safety;

use crate::config::FollowerConfig;
use crate::model::RobotModel;
use crate::port::Sensors;
use crate::process::robot::{Cloud, CloudSlot, PortStats, RobotPort};
use convert::{GuardError, JointLimits};
pub use safety::{Go2Params, LimitReached};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tandem_shared::command::JointCommand;
use tandem_shared::dds::{
    DdsConfig, DdsError, Participant, Reader, RpcClient, RpcError, Writer, motion_switcher_mode,
};
use tandem_shared::go2::{self, RemoteButtons};
use tandem_shared::msg::sensor_msgs::PointCloud2;
use tandem_shared::msg::unitree_go::{LowCmd, LowState, WirelessController};
use tandem_shared::robot::JOINT_COUNT;

/// Where the Go2 is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Go2Options {
    /// The network interface wired to the robot (DDS uses this one only).
    pub interface: String,
    /// The DDS domain: 0 on a real robot, 1 for a simulated one.
    pub domain: u16,
    /// The robot hangs in a harness: engage without the lying check.
    pub hung: bool,
}

/// Why the Go2 cannot be driven, or why a run on it ended.
#[derive(Debug, thiserror::Error)]
pub enum Go2Error {
    /// DDS could not start, or a message could not be sent.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// No `LowState` came while engaging.
    #[error(
        "no rt/lowstate on domain {domain} via {interface} within {timeout_s} s (is the robot on, and wired to this interface?)"
    )]
    NoState {
        /// The interface.
        interface: String,
        /// The domain.
        domain: u16,
        /// How long it waited [s].
        timeout_s: f64,
    },
    /// The motion switcher did not release the vendor controller.
    #[error("the motion switcher did not release the vendor controller: {0}")]
    MotionSwitcher(String),
    /// The robot stands (or sits) instead of lying: engaging would drop it.
    #[error(
        "the robot is not lying down ({joint} at {angle_rad:.2} rad, lying is {lying_rad:.2} ± {tolerance_rad:.2}); lay it down, or hang it and pass --hung"
    )]
    NotLying {
        /// The first joint off the lying pose.
        joint: &'static str,
        /// Its angle [rad].
        angle_rad: f64,
        /// Its lying angle [rad].
        lying_rad: f64,
        /// The tolerance [rad].
        tolerance_rad: f64,
    },
    /// The robot was damped at once, by the watchdog or the emergency stop.
    #[error("damped: {0}")]
    Tripped(Trip),
    /// A command or a reading failed a guard.
    #[error(transparent)]
    Guard(#[from] GuardError),
    /// A battery or temperature limit.
    #[error("controlled stop: {0}")]
    Limit(#[from] LimitReached),
    /// Asked to stop while engaging.
    #[error("stopped while engaging")]
    Interrupted,
    /// The model has no `stand` keyframe to stand up to.
    #[error("the model has no 'stand' keyframe")]
    NoStandPose,
}

/// Why the robot was damped at once.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Trip {
    /// `rt/lowstate` stopped.
    #[error("no rt/lowstate for {silent_ms:.1} ms (watchdog)")]
    StateSilent {
        /// How long it had been silent [ms].
        silent_ms: f64,
    },
    /// The control loop missed its deadline: a state went unanswered.
    #[error("the control loop left rt/lowstate unanswered for {silent_ms:.1} ms (watchdog)")]
    LoopSilent {
        /// How long since the first unanswered state [ms].
        silent_ms: f64,
    },
    /// The emergency-stop chord on the robot's remote.
    #[error("emergency stop on the remote")]
    EmergencyStop,
    /// The run ended and the robot lies damped.
    #[error("the run ended")]
    Ended,
}

/// How often the watchdog looks, and the damping it streams is sent: the robot's period.
const WATCHDOG_PERIOD: Duration = Duration::from_millis(1);

/// Sensor sets waiting for the control loop; beyond it they are dropped and counted.
const STATE_QUEUE: usize = 4;

/// How long a motion-switcher request may take to be answered.
const RPC_TIMEOUT: Duration = Duration::from_secs(2);

/// What the port's threads share.
struct Shared {
    writer: Mutex<Writer<LowCmd>>,
    damping: LowCmd,
    start: Instant,
    /// Nanoseconds since `start` of the last `LowState` (0: none yet).
    last_state_ns: AtomicU64,
    /// Nanoseconds since `start` of the last command written (0: none yet).
    last_command_ns: AtomicU64,
    /// Nanoseconds since `start` of the oldest `LowState` no command has followed (0: none).
    unanswered_ns: AtomicU64,
    /// Set once: from then on only the damping command goes out.
    trip: OnceLock<Trip>,
    stop: AtomicBool,
    chord: RemoteButtons,
    dropped: AtomicU64,
}

impl Shared {
    fn now_ns(&self) -> u64 {
        // At least 1: 0 means "never".
        (self.start.elapsed().as_nanos() as u64).max(1)
    }

    /// Writes `command` unless the robot was tripped; the writer's lock orders it with the
    /// watchdog's damping, so nothing but damping follows a trip.
    fn write(&self, command: &LowCmd) -> Result<(), Go2Error> {
        let mut writer = self.writer.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(trip) = self.trip.get() {
            return Err(Go2Error::Tripped(*trip));
        }
        writer.write(command)?;
        self.last_command_ns.store(self.now_ns(), Ordering::Release);
        self.unanswered_ns.store(0, Ordering::Release);
        Ok(())
    }

    /// Damps from now on: the watchdog streams the damping command.
    fn trip(&self, trip: Trip) {
        let _ = self.trip.set(trip);
        self.write_damping();
    }

    fn write_damping(&self) {
        let mut writer = self.writer.lock().unwrap_or_else(|e| e.into_inner());
        // A failed write is tried again by the watchdog's stream, every 2 ms.
        let _ = writer.write(&self.damping);
    }

    fn remote(&self, buttons: RemoteButtons) {
        if buttons.contains(self.chord) {
            self.trip(Trip::EmergencyStop);
        }
    }
}

/// What a move of [`Go2Robot::move_to`] is.
#[derive(Clone, Copy)]
enum Move<'a> {
    /// Standing up: guarded, and interrupted when the flag is set.
    StandUp(&'a AtomicBool),
    /// Lying down at the end: the guards and limits are what may have ended the run, so it
    /// goes on past them, and nothing interrupts it.
    LieDown,
}

/// A sensor set and the battery's state of charge with it [%].
type StateSample = (Sensors, f64);

/// The Go2 over DDS.
pub struct Go2Robot {
    shared: Arc<Shared>,
    states: Receiver<StateSample>,
    clouds: Arc<CloudSlot>,
    limits: JointLimits,
    params: Go2Params,
    command: LowCmd,
    last: Option<Sensors>,
    standing: bool,
    refused: u64,
    threads: Vec<JoinHandle<()>>,
    participant: Participant,
}

impl Go2Robot {
    /// Opens DDS on `options`' interface and domain and engages the robot (module doc): when
    /// this returns, the robot stands under tandem's control. A failure after the first
    /// command leaves the robot damped.
    pub fn open(
        options: &Go2Options,
        config: &FollowerConfig,
        model: &RobotModel,
        shutdown: &AtomicBool,
    ) -> Result<Self, Go2Error> {
        let params = config.go2.clone();
        let chord = params.chord().map_err(|name| {
            Go2Error::MotionSwitcher(format!("unknown emergency-stop button {name}"))
        })?;
        let participant = Participant::new(&DdsConfig {
            domain: options.domain,
            interface: Some(options.interface.clone()),
        })?;
        let damping_kd = config.control.fallback_damping as f32;
        let shared = Arc::new(Shared {
            writer: Mutex::new(participant.writer(go2::LOWCMD_TOPIC)?),
            damping: LowCmd::damping(damping_kd),
            start: Instant::now(),
            last_state_ns: AtomicU64::new(0),
            last_command_ns: AtomicU64::new(0),
            unanswered_ns: AtomicU64::new(0),
            trip: OnceLock::new(),
            stop: AtomicBool::new(false),
            chord,
            dropped: AtomicU64::new(0),
        });
        let (sender, states) = std::sync::mpsc::sync_channel(STATE_QUEUE);
        let clouds = Arc::new(CloudSlot::default());
        let threads = vec![
            spawn(
                "go2-state",
                state_thread(&shared, participant.reader(go2::LOWSTATE_TOPIC)?, sender),
            )?,
            spawn(
                "go2-remote",
                remote_thread(&shared, participant.reader(go2::WIRELESS_CONTROLLER_TOPIC)?),
            )?,
            spawn(
                "go2-lidar",
                cloud_thread(&shared, participant.reader(go2::LIDAR_CLOUD_TOPIC)?, &clouds),
            )?,
            spawn("go2-watchdog", watchdog_thread(&shared, params.watchdog_s))?,
        ];
        let mut robot = Self {
            shared,
            states,
            clouds,
            limits: JointLimits::of(model),
            params,
            command: LowCmd::new(),
            last: None,
            standing: false,
            refused: 0,
            threads,
            participant,
        };
        match robot.engage(options, model, shutdown) {
            Ok(()) => Ok(robot),
            Err(error) => {
                let damping =
                    JointCommand { kd: [config.control.fallback_damping; 12], ..JointCommand::OFF };
                let _ = robot.damp(0.0, &damping);
                Err(error)
            }
        }
    }

    /// The engaging sequence of the module doc.
    fn engage(
        &mut self,
        options: &Go2Options,
        model: &RobotModel,
        shutdown: &AtomicBool,
    ) -> Result<(), Go2Error> {
        let timeout = Duration::from_secs_f64(self.params.engage_timeout_s);
        let first = self.states.recv_timeout(timeout).map_err(|_| Go2Error::NoState {
            interface: options.interface.clone(),
            domain: options.domain,
            timeout_s: self.params.engage_timeout_s,
        })?;
        release_vendor_controller(&self.participant, timeout)?;
        if !options.hung {
            check_lying(&self.params, &first.0.joints.position)?;
        }
        let stand = model.keyframe("stand").ok_or(Go2Error::NoStandPose)?;
        let target: [f64; JOINT_COUNT] = std::array::from_fn(|j| stand.qpos[7 + j]);
        self.standing = true;
        self.move_to(&target, self.params.stand_up_s, Move::StandUp(shutdown))
    }

    /// Moves the joints from where they are to `target` over `duration_s` with the pose gains,
    /// one command per sensor set ([`Move`] says what may stop it).
    fn move_to(
        &mut self,
        target: &[f64; JOINT_COUNT],
        duration_s: f64,
        kind: Move<'_>,
    ) -> Result<(), Go2Error> {
        let mut from = None;
        let mut start_s = 0.0;
        loop {
            let guarded = match kind {
                Move::StandUp(shutdown) if shutdown.load(Ordering::Relaxed) => {
                    return Err(Go2Error::Interrupted);
                }
                Move::StandUp(_) => true,
                Move::LieDown => false,
            };
            let Some(sensors) = self.next_state(Duration::from_millis(100), guarded)? else {
                continue;
            };
            let from = from.get_or_insert_with(|| {
                start_s = sensors.time_s;
                sensors.joints.position
            });
            let elapsed = sensors.time_s - start_s;
            let q = safety::blend(from, target, elapsed, duration_s);
            let command = JointCommand {
                position: q,
                kp: [self.params.pose_kp; 12],
                kd: [self.params.pose_kd; 12],
                ..JointCommand::OFF
            };
            self.write(&command, &sensors)?;
            if elapsed >= duration_s {
                return Ok(());
            }
        }
    }

    /// The next sensor set from the state thread, checked against the guards and limits when
    /// `guarded`.
    fn next_state(
        &mut self,
        timeout: Duration,
        guarded: bool,
    ) -> Result<Option<Sensors>, Go2Error> {
        if let Some(trip) = self.shared.trip.get() {
            return Err(Go2Error::Tripped(*trip));
        }
        let (sensors, battery) = match self.states.recv_timeout(timeout) {
            Ok(sample) => sample,
            Err(RecvTimeoutError::Timeout) => return Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                return Err(Go2Error::Tripped(
                    self.shared.trip.get().copied().unwrap_or(Trip::Ended),
                ));
            }
        };
        let p = &self.params;
        if !guarded {
            self.last = Some(sensors);
            return Ok(Some(sensors));
        }
        if let Err(guard) = self.limits.check_readings(
            &sensors.joints,
            p.joint_limit_margin_rad,
            p.velocity_limit_factor,
        ) {
            self.refused += 1;
            return Err(guard.into());
        }
        if let Some(limit) = p.limit_reached(battery, &sensors) {
            return Err(limit.into());
        }
        self.last = Some(sensors);
        Ok(Some(sensors))
    }

    /// Converts, guards and sends one command answering `sensors`.
    fn write(&mut self, command: &JointCommand, sensors: &Sensors) -> Result<(), Go2Error> {
        if let Err(guard) =
            convert::low_cmd(command, &sensors.joints, &self.limits, &mut self.command)
        {
            self.shared.trip(Trip::Ended);
            return Err(guard.into());
        }
        self.shared.write(&self.command)
    }
}

impl RobotPort for Go2Robot {
    type Error = Go2Error;

    fn next(&mut self, timeout: Duration) -> Result<Option<Sensors>, Go2Error> {
        self.next_state(timeout, true)
    }

    fn cloud(&mut self) -> Option<Cloud> {
        self.clouds.take()
    }

    fn send(&mut self, _time_s: f64, command: &JointCommand) -> Result<(), Go2Error> {
        let Some(sensors) = self.last else { return Ok(()) };
        self.write(command, &sensors)
    }

    /// Lies down first when standing and not tripped, then leaves the damping command to the
    /// watchdog's stream until the port is dropped.
    fn damp(&mut self, _time_s: f64, _damping: &JointCommand) -> Result<(), Go2Error> {
        let mut result = Ok(());
        if self.standing && self.shared.trip.get().is_none() {
            let lying = self.params.lying_pose();
            result = self.move_to(&lying, self.params.lie_down_s, Move::LieDown);
        }
        self.standing = false;
        self.shared.trip(Trip::Ended);
        match result {
            Err(Go2Error::Tripped(_)) | Ok(()) => Ok(()),
            Err(error) => Err(error),
        }
    }

    fn stats(&self) -> PortStats {
        PortStats {
            sensors_dropped: self.shared.dropped.load(Ordering::Relaxed),
            sensors_refused: self.refused,
            clouds_dropped: self.clouds.dropped(),
            answers_repeated: 0,
        }
    }
}

impl Drop for Go2Robot {
    /// Damps (if nothing did yet), ends the threads: the last commands the robot got are the
    /// damping.
    fn drop(&mut self) {
        self.shared.trip(Trip::Ended);
        self.shared.stop.store(true, Ordering::Release);
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
        self.shared.write_damping();
    }
}

fn spawn(name: &str, body: impl FnOnce() + Send + 'static) -> Result<JoinHandle<()>, Go2Error> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(body)
        .map_err(|e| Go2Error::Dds(DdsError::Thread(e.to_string())))
}

/// Takes each `LowState`: stamps it, watches the remote's chord, hands it on. Its CRC is not
/// checked: the vendor's own simulator does not sign it.
fn state_thread(
    shared: &Arc<Shared>,
    mut reader: Reader<LowState>,
    sender: SyncSender<StateSample>,
) -> impl FnOnce() + Send + 'static {
    let shared = Arc::clone(shared);
    move || {
        while !shared.stop.load(Ordering::Acquire) {
            let Ok(Some(state)) = reader.wait(Duration::from_millis(20)) else { continue };
            let now_ns = shared.now_ns();
            shared.last_state_ns.store(now_ns, Ordering::Release);
            // Kept if older: the loop's deadline runs from the first state it has not answered.
            let _ = shared.unanswered_ns.compare_exchange(
                0,
                now_ns,
                Ordering::AcqRel,
                Ordering::Relaxed,
            );
            shared.remote(RemoteButtons::from_wireless_remote(&state.wireless_remote));
            let sensors = convert::sensors(&state, now_ns as f64 * 1e-9);
            if sender.try_send((sensors, f64::from(state.bms_state.soc))).is_err() {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Watches the remote's own topic for the chord.
fn remote_thread(
    shared: &Arc<Shared>,
    mut reader: Reader<WirelessController>,
) -> impl FnOnce() + Send + 'static {
    let shared = Arc::clone(shared);
    move || {
        while !shared.stop.load(Ordering::Acquire) {
            if let Ok(Some(remote)) = reader.wait(Duration::from_millis(20)) {
                shared.remote(RemoteButtons(remote.keys));
            }
        }
    }
}

/// Takes each cloud into the slot, in the LiDAR's own frame (the CBF places it through
/// `cbf.lidar_mount`), stamped at its arrival.
fn cloud_thread(
    shared: &Arc<Shared>,
    mut reader: Reader<PointCloud2>,
    slot: &Arc<CloudSlot>,
) -> impl FnOnce() + Send + 'static {
    let (shared, slot) = (Arc::clone(shared), Arc::clone(slot));
    move || {
        while !shared.stop.load(Ordering::Acquire) {
            let Ok(Some(cloud)) = reader.wait(Duration::from_millis(50)) else { continue };
            let Ok(points) = cloud.xyz() else { continue };
            // A LiDAR marks missing returns with NaN.
            let points = points.filter(|p| p.iter().all(|v| v.is_finite())).collect();
            slot.put(Cloud { time_s: shared.now_ns() as f64 * 1e-9, points });
        }
    }
}

/// Damps when `rt/lowstate` or the control loop has been silent for `timeout_s`, and streams
/// the damping once tripped.
fn watchdog_thread(shared: &Arc<Shared>, timeout_s: f64) -> impl FnOnce() + Send + 'static {
    let shared = Arc::clone(shared);
    let timeout_ns = (timeout_s * 1e9) as u64;
    move || {
        let mut last_damping = Instant::now();
        while !shared.stop.load(Ordering::Acquire) {
            std::thread::sleep(WATCHDOG_PERIOD);
            if shared.trip.get().is_some() {
                if last_damping.elapsed() >= Duration::from_millis(2) {
                    shared.write_damping();
                    last_damping = Instant::now();
                }
                continue;
            }
            let verdict = watchdog(
                shared.now_ns(),
                shared.last_state_ns.load(Ordering::Acquire),
                shared.unanswered_ns.load(Ordering::Acquire),
                shared.last_command_ns.load(Ordering::Acquire) != 0,
                timeout_ns,
            );
            if let Some(trip) = verdict {
                shared.trip(trip);
            }
        }
    }
}

/// `Ok` when the joints `q` lie ([`Go2Params::is_lying`]); else the error names the joint
/// furthest from the lying pose.
fn check_lying(params: &Go2Params, q: &[f64; JOINT_COUNT]) -> Result<(), Go2Error> {
    if params.is_lying(q) {
        return Ok(());
    }
    let pose = params.lying_pose();
    let off = |j: usize| (q[j] - pose[j]).abs();
    let j = (0..JOINT_COUNT).max_by(|&a, &b| off(a).total_cmp(&off(b))).unwrap_or(0);
    Err(Go2Error::NotLying {
        joint: tandem_shared::robot::JOINT_NAMES[j],
        angle_rad: q[j],
        lying_rad: pose[j],
        tolerance_rad: params.lying_tolerance_rad,
    })
}

/// The watchdog's verdict at `now_ns`: `rt/lowstate` silent since `last_state_ns`, or the
/// state that arrived at `unanswered_ns` (0: none) still unanswered, for longer than
/// `timeout_ns`. Only once `commanding`: before, the robot is the vendor's, or lies passive.
fn watchdog(
    now_ns: u64,
    last_state_ns: u64,
    unanswered_ns: u64,
    commanding: bool,
    timeout_ns: u64,
) -> Option<Trip> {
    let silent_ms = |since: u64| now_ns.saturating_sub(since) as f64 * 1e-6;
    if !commanding {
        None
    } else if now_ns.saturating_sub(last_state_ns) > timeout_ns {
        Some(Trip::StateSilent { silent_ms: silent_ms(last_state_ns) })
    } else if unanswered_ns != 0 && now_ns.saturating_sub(unanswered_ns) > timeout_ns {
        Some(Trip::LoopSilent { silent_ms: silent_ms(unanswered_ns) })
    } else {
        None
    }
}

/// Releases the vendor controller (motion switcher ReleaseMode) and waits until CheckMode
/// says no mode is active.
fn release_vendor_controller(participant: &Participant, timeout: Duration) -> Result<(), Go2Error> {
    let mut switcher = RpcClient::new(participant, go2::MOTION_SWITCHER_SERVICE)?;
    let deadline = Instant::now() + timeout;
    let fail = |e: RpcError| Go2Error::MotionSwitcher(e.to_string());
    loop {
        let mode = motion_switcher_mode(&mut switcher).map_err(fail)?;
        if mode.is_empty() {
            return Ok(());
        }
        if Instant::now() >= deadline {
            return Err(Go2Error::MotionSwitcher(format!("mode '{mode}' still active")));
        }
        switcher.call(go2::MOTION_SWITCHER_RELEASE_MODE, "{}", RPC_TIMEOUT).map_err(fail)?;
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// Gives the robot back to its vendor controller (`tandem-follower go2-vendor`): only with the
/// robot lying (its state read first, unless `options.hung`), the motion switcher selects the
/// vendor's `normal` mode, and this waits until it says so.
pub fn restore_vendor_controller(options: &Go2Options, params: &Go2Params) -> Result<(), Go2Error> {
    let participant = Participant::new(&DdsConfig {
        domain: options.domain,
        interface: Some(options.interface.clone()),
    })?;
    let timeout = Duration::from_secs_f64(params.engage_timeout_s);
    let mut states: Reader<LowState> = participant.reader(go2::LOWSTATE_TOPIC)?;
    let state = states.wait(timeout)?.ok_or_else(|| Go2Error::NoState {
        interface: options.interface.clone(),
        domain: options.domain,
        timeout_s: params.engage_timeout_s,
    })?;
    if !options.hung {
        check_lying(params, &convert::sensors(&state, 0.0).joints.position)?;
    }
    let mut switcher = RpcClient::new(&participant, go2::MOTION_SWITCHER_SERVICE)?;
    let fail = |e: RpcError| Go2Error::MotionSwitcher(e.to_string());
    let deadline = Instant::now() + timeout;
    loop {
        let mode = motion_switcher_mode(&mut switcher).map_err(fail)?;
        if !mode.is_empty() {
            return Ok(());
        }
        if Instant::now() >= deadline {
            return Err(Go2Error::MotionSwitcher("the vendor's mode did not come back".into()));
        }
        switcher
            .call(go2::MOTION_SWITCHER_SELECT_MODE, r#"{"name":"normal"}"#, RPC_TIMEOUT)
            .map_err(fail)?;
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_watchdog_trips_on_a_silent_robot_or_a_late_loop_and_only_once_commanding() {
        let timeout = 8 * MS;
        // States every 2 ms, each answered: nothing.
        assert_eq!(watchdog(100 * MS, 99 * MS, 0, true, timeout), None);
        // Not commanding yet (engaging, or the vendor's): nothing, however long.
        assert_eq!(watchdog(100 * MS, 0, 0, false, timeout), None);
        // The robot silent for 9 ms.
        assert!(matches!(
            watchdog(100 * MS, 91 * MS, 0, true, timeout),
            Some(Trip::StateSilent { silent_ms }) if (silent_ms - 9.0).abs() < 1e-9
        ));
        // States keep coming, but the one of 91 ms is still unanswered: the loop is late.
        assert!(matches!(
            watchdog(100 * MS, 99 * MS, 91 * MS, true, timeout),
            Some(Trip::LoopSilent { silent_ms }) if (silent_ms - 9.0).abs() < 1e-9
        ));
        // Unanswered for 7 ms only: nothing yet.
        assert_eq!(watchdog(100 * MS, 99 * MS, 93 * MS, true, timeout), None);
    }
}
