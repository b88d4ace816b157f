//! `tandem-leader run`: guides one follower with velocity commands from a source, over Zenoh,
//! with heartbeats, until the source is done or SIGINT.

use crate::link::{Clock, LeaderLink, status_line};
use crate::script::CommandScript;
use std::io::{IsTerminal, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tandem_shared::command::VelocityCommand;
use tandem_shared::keys::Topic;
use tandem_shared::msg::geometry_msgs::TwistStamped;
use tandem_shared::transport::{Node, TransportConfig, TransportError};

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

/// How the leader runs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The follower to guide.
    pub follower: String,
    /// A leader robot this leader drives (a Go2 under its vendor's controller, carrying the
    /// other end of the rod): the source's commands go to that robot's `vendor_cmd_vel` key,
    /// and the follower is sent standing commands with its heartbeats, so that it moves only
    /// with the rod's force.
    pub drive: Option<String>,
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
    /// Time at the end [s].
    pub time_s: f64,
}

/// Runs until the source is done, `duration_s` has passed or `shutdown` is set.
pub fn run(
    source: &mut dyn VelocitySource,
    options: &RunOptions,
    shutdown: &AtomicBool,
) -> Result<RunReport, TransportError> {
    let node = Node::open(&options.transport)?;
    let clock =
        Arc::new(if options.sim_clock { Clock::sim(&node)? } else { Clock::Wall(Instant::now()) });
    let mut link = LeaderLink::new(&node, &options.follower, Arc::clone(&clock))?;
    let mut driven = match &options.drive {
        Some(robot) => Some(node.publisher::<TwistStamped>(robot, Topic::VendorCmdVel)?),
        None => None,
    };
    let (heartbeat_period, command_period) = (1.0 / options.heartbeat_hz, 1.0 / options.command_hz);
    let (mut next_heartbeat, mut next_command) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut report = RunReport { heartbeats: 0, commands: 0, echoes: 0, time_s: f64::NAN };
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
            match &mut driven {
                Some(robot) => {
                    robot.put(&command.stamped(t))?;
                    link.command(t, VelocityCommand::STOP)?;
                }
                None => link.command(t, command)?,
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
    if options.status_line {
        // A carriage return too: a keyboard source's raw mode may still be on.
        let _ = write!(stderr, "\r\n");
    }
    report.echoes = link.view().echoes;
    drop(link);
    let _ = node.close();
    Ok(report)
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
