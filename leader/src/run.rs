//! `tandem-leader run`: guides one follower with velocity commands from a source, over Zenoh,
//! with heartbeats, until the source is done or SIGINT.
//!
//! The source's command goes where [`RunOptions::robot`] says: to the follower's `cmd_vel`, or
//! to a leader robot that carries the rod's other end, a simulated one over Zenoh or the
//! leader's own Go2 over DDS ([`crate::go2`]). With a leader robot the follower is sent
//! standing commands and moves only with the rod's force.
//!
//! With [`RunOptions::record`] the run is recorded to an MCAP file, as the follower's is: what
//! the leader sends and receives on its link ([`LinkRecording`] lists the topics), and what
//! goes to its leader robot (see [`RunOptions::record`]), logged at the leader's clock. It is
//! written on its own thread, flushed and synced to disk every second, finished (its summary
//! written) on every exit, and an existing file is never overwritten.

use crate::go2::{Go2Error, Go2Options, VendorGo2, odometry};
use crate::link::{Clock, LeaderLink, LinkRecording, log_time_ns, status_line};
use crate::script::CommandScript;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tandem_shared::command::VelocityCommand;
use tandem_shared::keys::Topic;
use tandem_shared::msg::Message;
use tandem_shared::msg::geometry_msgs::TwistStamped;
use tandem_shared::msg::nav_msgs::Odometry;
use tandem_shared::recorder::{
    Channel, RecorderError, RecorderHandle, RecorderOptions, RecorderThread,
};
use tandem_shared::transport::{Node, Publisher, TransportConfig, TransportError};

/// Where velocity commands come from.
pub trait VelocitySource {
    /// The command at `time_s` on the leader's clock.
    fn command(&mut self, time_s: f64) -> VelocityCommand;
    /// Whether the source has nothing more to say at `time_s`.
    fn done(&self, _time_s: f64) -> bool {
        false
    }
    /// Whether the operator asked to end the run (a keyboard's Esc): unlike [`Self::done`], this
    /// ends it before `duration_s` too.
    fn quit(&self) -> bool {
        false
    }
}

/// How long a script's last command is held before the leader stops [s].
pub const SCRIPT_HOLD_S: f64 = 1.0;

impl VelocitySource for CommandScript {
    fn command(&mut self, time_s: f64) -> VelocityCommand {
        self.command_at(time_s)
    }

    fn done(&self, time_s: f64) -> bool {
        time_s > self.last_step_s() + SCRIPT_HOLD_S
    }
}

/// A leader robot this leader walks with the source's commands: a Go2 under its vendor's
/// controller, carrying the other end of the rod.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LeaderRobot {
    /// A simulated robot of this name: the commands go to its `vendor_cmd_vel` key, over Zenoh
    /// to the simulator that serves it.
    Simulated(String),
    /// The leader's own Go2, over DDS: the commands go to its sport service, and its pose to
    /// the follower on the leader's `pose` key.
    Go2(Go2Options),
}

/// How the leader runs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The follower to guide.
    pub follower: String,
    /// This leader's name: the robot chunk of its own keys (`pose`), and with TLS its
    /// certificate's.
    pub name: String,
    /// The leader robot the source walks, if any; the follower is then sent standing commands
    /// with its heartbeats, so that it moves only with the rod's force.
    pub robot: Option<LeaderRobot>,
    /// The network.
    pub transport: TransportConfig,
    /// Take time from the simulation clock instead of the wall clock.
    pub sim_clock: bool,
    /// Heartbeats per second.
    pub heartbeat_hz: f64,
    /// Commands per second.
    pub command_hz: f64,
    /// Stop after this long [s], holding the source's last command; at the source's end
    /// otherwise.
    pub duration_s: Option<f64>,
    /// Print the live status line to stderr.
    pub status_line: bool,
    /// Record the run to this MCAP file, which must not exist: the link's topics
    /// ([`LinkRecording`]), and with a leader robot `/NAME/robot_cmd_vel`
    /// (`geometry_msgs/TwistStamped`, the source's commands to it, stamped in its base frame)
    /// and with a Go2 `/NAME/pose` (`nav_msgs/Odometry`, its pose as sent to the follower),
    /// `NAME` being [`Self::name`].
    pub record: Option<PathBuf>,
    /// Serve the recording as it is written to a live view (Foxglove), with [`Self::record`].
    pub live: Option<tandem_shared::live::LiveOptions>,
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunReport {
    /// Heartbeats sent.
    pub heartbeats: u64,
    /// Commands sent.
    pub commands: u64,
    /// Echoes received.
    pub echoes: u64,
    /// The leader robot's poses sent to the follower (a Go2's).
    pub poses: u64,
    /// Time at the end [s].
    pub time_s: f64,
    /// What the recording holds, with [`RunOptions::record`].
    pub recorded: Option<Recorded>,
}

/// What a run's recording holds once finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recorded {
    /// Messages written, on all topics.
    pub messages: u64,
    /// Messages that never reached the file (the recording's queue was full, or writing
    /// failed).
    pub dropped: u64,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The Zenoh link.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The leader's own Go2.
    #[error(transparent)]
    Go2(#[from] Go2Error),
    /// The recording: the file could not be created (it exists, say) or written.
    #[error(transparent)]
    Recorder(#[from] RecorderError),
    /// The live view could not start (its port taken, its certificate unreadable).
    #[error(transparent)]
    Live(#[from] tandem_shared::live::LiveError),
    /// The run failed, and stopping the Go2 after it failed too: the robot may still walk.
    #[error("{run}; and then {stop}")]
    NotStopped {
        /// Why the run failed.
        run: Box<RunError>,
        /// Why the StopMove failed.
        stop: Go2Error,
    },
    /// The run failed, and finishing its recording failed too: the file may lack its summary
    /// or its last messages.
    #[error("{run}; and then {recording}")]
    NotRecorded {
        /// Why the run failed.
        run: Box<RunError>,
        /// Why the recording failed.
        recording: RecorderError,
    },
}

/// Where the source's commands go.
enum Target {
    /// The follower's `cmd_vel`.
    Follower,
    /// A simulated leader robot's `vendor_cmd_vel`.
    Simulated(Publisher<TwistStamped>),
    /// The leader's own Go2 (boxed: its readers and writers are large, and there is one), and
    /// the publisher of its pose.
    Go2 { robot: Box<VendorGo2>, pose: Publisher<Odometry> },
}

/// The run's MCAP file ([`RunOptions::record`]): the link's channels go to the link
/// ([`LinkRecording`]), the leader robot's are written here, from the loop's thread.
struct Recording {
    thread: RecorderThread,
    handle: RecorderHandle,
    /// `/NAME/robot_cmd_vel`, with a leader robot.
    robot_cmd_vel: Option<Channel<TwistStamped>>,
    /// `/NAME/pose`, with a Go2.
    pose: Option<Channel<Odometry>>,
}

impl Recording {
    /// Creates the file (refusing one that exists) and registers every topic of the run.
    fn open(
        path: &Path,
        options: &RunOptions,
        live: Option<&mut tandem_shared::live::LiveServer>,
    ) -> Result<(Self, LinkRecording), RecorderError> {
        let recorder = RecorderOptions { sync: true, create_new: true, ..Default::default() };
        let mut file = tandem_shared::recorder::McapRecorder::create_new(path)?;
        if let Some(sink) = live.and_then(tandem_shared::live::LiveServer::sink) {
            file.live(sink)?;
        }
        let thread = RecorderThread::start(file, recorder)?;
        let handle = thread.handle();
        let link = LinkRecording::register(thread.handle(), &options.name, &options.follower)?;
        let topic = |t: &str| format!("/{}/{t}", options.name);
        let robot_cmd_vel =
            options.robot.as_ref().map(|_| handle.channel(&topic("robot_cmd_vel"))).transpose()?;
        let pose = match options.robot {
            Some(LeaderRobot::Go2(_)) => Some(handle.channel(&topic("pose"))?),
            _ => None,
        };
        Ok((Self { thread, handle, robot_cmd_vel, pose }, link))
    }

    /// Records `message` at `time_s` on `channel`, if the run has it; a full or failed
    /// recording counts the drop, and the run goes on.
    fn write<M: Message>(&self, channel: &Option<Channel<M>>, time_s: f64, message: &M) {
        if let Some(channel) = channel {
            let _ = self.handle.write(channel, log_time_ns(time_s), message);
        }
    }

    /// Writes what is queued and the summary; call it once the link's subscriptions are gone.
    fn finish(self) -> Result<Recorded, RecorderError> {
        let Self { thread, handle, .. } = self;
        drop(handle);
        let summary = thread.finish()?;
        Ok(Recorded { messages: summary.total_messages(), dropped: summary.dropped })
    }
}

/// Where the loop's output goes.
struct Outputs<'a> {
    /// The follower.
    link: &'a mut LeaderLink,
    /// The source's commands.
    target: &'a mut Target,
    /// The leader robot's side of the recording.
    recording: Option<&'a Recording>,
}

/// Runs until the source is done, `duration_s` has passed or `shutdown` is set. A Go2 is
/// stopped on every exit, an error's too, and the recording ([`RunOptions::record`]) finished
/// (an early error or a panic finish it too, as they drop it).
pub fn run(
    source: &mut dyn VelocitySource,
    options: &RunOptions,
    shutdown: &AtomicBool,
) -> Result<RunReport, RunError> {
    let node = Node::open(&options.transport)?;
    let mut live = options.live.as_ref().map(tandem_shared::live::LiveServer::start).transpose()?;
    if let Some(live) = &live {
        eprintln!("tandem-leader: live view at {}", live.url());
    }
    // Before the robot: a file that exists is refused before anything moves.
    let (recording, link_recording) = match &options.record {
        Some(path) => {
            let (recording, link) = Recording::open(path, options, live.as_mut())?;
            (Some(recording), Some(link))
        }
        None => (None, None),
    };
    let mut target = match &options.robot {
        None => Target::Follower,
        Some(LeaderRobot::Simulated(robot)) => {
            Target::Simulated(node.publisher(robot, Topic::VendorCmdVel)?)
        }
        Some(LeaderRobot::Go2(go2)) => Target::Go2 {
            pose: node.publisher(&options.name, Topic::LeaderPose)?,
            robot: Box::new(VendorGo2::open(go2)?),
        },
    };
    // After the robot: opening a Go2 takes seconds, and a script starts at its first command.
    let clock =
        Arc::new(if options.sim_clock { Clock::sim(&node)? } else { Clock::Wall(Instant::now()) });
    let mut link =
        LeaderLink::recorded(&node, &options.follower, Arc::clone(&clock), link_recording)?;
    let mut report = RunReport {
        heartbeats: 0,
        commands: 0,
        echoes: 0,
        poses: 0,
        time_s: f64::NAN,
        recorded: None,
    };
    let outputs = Outputs { link: &mut link, target: &mut target, recording: recording.as_ref() };
    let result = lead(source, options, shutdown, &clock, outputs, &mut report);
    if options.status_line {
        // A carriage return too: a keyboard source's raw mode may still be on.
        let _ = write!(std::io::stderr(), "\r\n");
    }
    // Every exit: the end, SIGINT and an error alike.
    let stopped = match &mut target {
        Target::Go2 { robot, .. } => robot.stop(),
        Target::Follower | Target::Simulated(_) => Ok(()),
    };
    report.echoes = link.view().echoes;
    drop((link, target));
    let _ = node.close();
    // After the link: no callback records any more.
    let recorded = recording.map(Recording::finish).transpose();
    if let Some(live) = live {
        eprintln!(
            "tandem-leader: live view: {} messages published, {} dropped",
            live.published(),
            live.dropped()
        );
        live.stop();
    }
    let ended = match (result, stopped) {
        (Ok(()), Ok(())) => Ok(()),
        (Ok(()), Err(stop)) => Err(stop.into()),
        (Err(run), Ok(())) => Err(run),
        (Err(run), Err(stop)) => Err(RunError::NotStopped { run: Box::new(run), stop }),
    };
    match (ended, recorded) {
        (Ok(()), Ok(recorded)) => {
            report.recorded = recorded;
            Ok(report)
        }
        (Ok(()), Err(recording)) => Err(recording.into()),
        (Err(run), Ok(_)) => Err(run),
        (Err(run), Err(recording)) => Err(RunError::NotRecorded { run: Box::new(run), recording }),
    }
}

/// The run's loop: heartbeats and commands on their schedules until the end.
fn lead(
    source: &mut dyn VelocitySource,
    options: &RunOptions,
    shutdown: &AtomicBool,
    clock: &Clock,
    outputs: Outputs<'_>,
    report: &mut RunReport,
) -> Result<(), RunError> {
    let Outputs { link, target, recording } = outputs;
    let (heartbeat_period, command_period) = (1.0 / options.heartbeat_hz, 1.0 / options.command_hz);
    let (mut next_heartbeat, mut next_command) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut last_status = Instant::now();
    let mut command = VelocityCommand::STOP;
    let mut stderr = std::io::stderr();
    while !shutdown.load(Ordering::Relaxed) {
        let t = clock.now();
        if !t.is_finite() {
            // A simulation clock that has not ticked yet.
            std::thread::sleep(Duration::from_millis(5));
            continue;
        }
        report.time_s = t;
        // A duration overrides the source's end: a script's last command holds until then.
        let over = source.quit() || options.duration_s.map_or_else(|| source.done(t), |d| t >= d);
        if over {
            break;
        }
        if t >= next_heartbeat {
            link.heartbeat(t)?;
            report.heartbeats += 1;
            // A clock that jumped (a paused simulation) restarts the schedule, never bursts.
            next_heartbeat = (next_heartbeat + heartbeat_period).max(t);
        }
        if t >= next_command {
            command = source.command(t);
            match target {
                Target::Follower => link.command(t, command)?,
                Target::Simulated(robot) => {
                    let stamped = command.stamped(t);
                    robot.put(&stamped)?;
                    if let Some(r) = recording {
                        r.write(&r.robot_cmd_vel, t, &stamped);
                    }
                    link.command(t, VelocityCommand::STOP)?;
                }
                Target::Go2 { robot, pose } => {
                    robot.command(command)?;
                    if let Some(r) = recording {
                        r.write(&r.robot_cmd_vel, t, &command.stamped(t));
                    }
                    link.command(t, VelocityCommand::STOP)?;
                    // At the command rate, slower than the state's: enough to record.
                    if let Some(odometry) = robot.latest_state()?.and_then(|s| odometry(&s, t)) {
                        pose.put(&odometry)?;
                        if let Some(r) = recording {
                            r.write(&r.pose, t, &odometry);
                        }
                        report.poses += 1;
                    }
                }
            }
            report.commands += 1;
            next_command = (next_command + command_period).max(t);
        }
        if options.status_line && last_status.elapsed() >= Duration::from_millis(250) {
            last_status = Instant::now();
            write_status(&mut stderr, &status_line(t, command, &link.view()));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// Rewrites the status line in place on a terminal: back to the start of the line, the line cut
/// to the terminal's width (a line that wrapped could not be rewritten), the rest of the line
/// cleared (a shorter line leaves no tail). Only `\r` does in raw mode, where `\n` would not
/// return the carriage. Elsewhere (a log file), one `\r`-separated line as before.
fn write_status(out: &mut std::io::Stderr, line: &str) {
    let result = if out.is_terminal() {
        // A terminal that does not know its size (a bare pty) says 0 columns.
        let width = match crossterm::terminal::size() {
            Ok((columns, _)) if columns > 0 => usize::from(columns),
            _ => 80,
        };
        write!(out, "\r{}\x1b[K", fit_to_width(line, width.saturating_sub(1)))
    } else {
        write!(out, "\r{line}")
    };
    let _ = result.and_then(|()| out.flush());
}

/// `line` cut to at most `width` characters (a combining mark counts as one, so the cut is never
/// late).
fn fit_to_width(line: &str, width: usize) -> &str {
    line.char_indices().nth(width).map_or(line, |(end, _)| &line[..end])
}

#[cfg(test)]
mod tests {
    use super::fit_to_width;

    #[test]
    fn the_status_line_is_cut_to_the_terminal_on_a_character_boundary() {
        let line = "t 1.00 s | F̂ (+1.0, +2.0) N";
        assert_eq!(fit_to_width(line, 1000), line);
        assert_eq!(fit_to_width(line, 0), "");
        for width in 0..line.chars().count() {
            let cut = fit_to_width(line, width);
            assert_eq!(cut.chars().count(), width);
            assert!(line.starts_with(cut));
        }
    }
}
