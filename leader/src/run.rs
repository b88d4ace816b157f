//! `tandem-leader run`: guides one follower with velocity commands from a source, over Zenoh,
//! with heartbeats, until the source is done or SIGINT.

use crate::link::{Clock, LeaderLink, status_line};
use crate::script::CommandScript;
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tandem_shared::command::VelocityCommand;
use tandem_shared::transport::{Node, TransportConfig, TransportError};

/// Where velocity commands come from.
pub trait VelocitySource {
    /// The command at `time_s` on the leader's clock.
    fn command(&mut self, time_s: f64) -> VelocityCommand;
    /// Whether the source has nothing more to say at `time_s`.
    fn done(&self, _time_s: f64) -> bool {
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
        let over = options.duration_s.map_or_else(|| source.done(t), |d| t >= d);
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
            link.command(t, command)?;
            report.commands += 1;
            next_command = (next_command + command_period).max(t);
        }
        if options.status_line && last_status.elapsed() >= Duration::from_millis(250) {
            last_status = Instant::now();
            let _ = write!(stderr, "\r{}", status_line(t, command, &link.view()));
            let _ = stderr.flush();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    if options.status_line {
        let _ = writeln!(stderr);
    }
    report.echoes = link.view().echoes;
    drop(link);
    let _ = node.close();
    Ok(report)
}
