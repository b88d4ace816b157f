//! `tandem-leader run`: guides one follower with velocity commands from a source, over Zenoh,
//! with heartbeats, until the source is done or SIGINT.
//!
//! The source's command goes where [`RunOptions::robot`] says: to the follower's `cmd_vel`, or
//! to a leader robot that carries the rod's other end, a simulated one over Zenoh or the
//! leader's own Go2 over DDS ([`crate::go2`]). With a leader robot the follower is sent
//! standing commands and moves only with the rod's force.

use crate::go2::{Go2Error, Go2Options, VendorGo2, odometry};
use crate::link::{Clock, LeaderLink, status_line};
use crate::script::CommandScript;
use std::io::{IsTerminal, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tandem_shared::command::VelocityCommand;
use tandem_shared::keys::Topic;
use tandem_shared::msg::geometry_msgs::TwistStamped;
use tandem_shared::msg::nav_msgs::Odometry;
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
    /// The run failed, and stopping the Go2 after it failed too: the robot may still walk.
    #[error("{run}; and then {stop}")]
    NotStopped {
        /// Why the run failed.
        run: Box<RunError>,
        /// Why the StopMove failed.
        stop: Go2Error,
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

/// Runs until the source is done, `duration_s` has passed or `shutdown` is set. A Go2 is
/// stopped on every exit, an error's too.
pub fn run(
    source: &mut dyn VelocitySource,
    options: &RunOptions,
    shutdown: &AtomicBool,
) -> Result<RunReport, RunError> {
    let node = Node::open(&options.transport)?;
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
    let mut link = LeaderLink::new(&node, &options.follower, Arc::clone(&clock))?;
    let mut report =
        RunReport { heartbeats: 0, commands: 0, echoes: 0, poses: 0, time_s: f64::NAN };
    let result = lead(source, options, shutdown, &clock, &mut link, &mut target, &mut report);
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
    match (result, stopped) {
        (Ok(()), Ok(())) => Ok(report),
        (Ok(()), Err(stop)) => Err(stop.into()),
        (Err(run), Ok(())) => Err(run),
        (Err(run), Err(stop)) => Err(RunError::NotStopped { run: Box::new(run), stop }),
    }
}

/// The run's loop: heartbeats and commands on their schedules until the end.
fn lead(
    source: &mut dyn VelocitySource,
    options: &RunOptions,
    shutdown: &AtomicBool,
    clock: &Clock,
    link: &mut LeaderLink,
    target: &mut Target,
    report: &mut RunReport,
) -> Result<(), RunError> {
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
                    robot.put(&command.stamped(t))?;
                    link.command(t, VelocityCommand::STOP)?;
                }
                Target::Go2 { robot, pose } => {
                    robot.command(command)?;
                    link.command(t, VelocityCommand::STOP)?;
                    // At the command rate, slower than the state's: enough to record.
                    if let Some(odometry) = robot.latest_state()?.and_then(|s| odometry(&s, t)) {
                        pose.put(&odometry)?;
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
