//! `tandem-leader run`: the command line of [`tandem_leader::run`].

use clap::{ArgGroup, Args};
use std::path::PathBuf;
use std::process::ExitCode;
use tandem_leader::go2::{Go2Error, Go2Options};
use tandem_leader::joystick::TeleopLimits;
use tandem_leader::keyboard::{KeyboardSource, KeyboardTeleop};
use tandem_leader::run::{LeaderRobot, RunError, RunOptions, VelocitySource, run};
use tandem_leader::script::CommandScript;
use tandem_shared::cli::CommonArgs;
use tandem_shared::dds::DdsError;
use tandem_shared::recorder::RecorderError;
use tandem_shared::transport::{Access, Pairing, TransportConfig};

#[derive(Debug, Args)]
#[command(group(ArgGroup::new("source").required(true).args(["script", "gamepad", "keyboard"])))]
pub(crate) struct RunArgs {
    /// Send the commands of a script (TOML [[step]] tables; `tandem-leader script` checks one).
    #[arg(long, value_name = "FILE")]
    script: Option<PathBuf>,
    /// Steer with a gamepad: left stick drives, right stick turns, only while L1 (the deadman)
    /// is held; B stops until L1 is let go.
    #[arg(long)]
    gamepad: bool,
    /// Which gamepad: N of /dev/input/eventN (the first connected otherwise).
    #[arg(long, value_name = "N", conflicts_with_all = ["script", "keyboard"])]
    gamepad_id: Option<usize>,
    /// Steer from this terminal: W/S, A/D, Q/E step the command, space stops, Esc quits.
    #[arg(long)]
    keyboard: bool,
    /// With --keyboard: stop when no key has come for this long [s].
    #[arg(
        long,
        value_name = "SECONDS",
        allow_negative_numbers = true,
        conflicts_with_all = ["script", "gamepad"]
    )]
    key_idle_stop_s: Option<f64>,
    /// Gamepad and keyboard: forward speed at full deflection [m/s].
    #[arg(long, value_name = "M_PER_S", allow_negative_numbers = true, default_value_t = TeleopLimits::default().max_vx)]
    max_vx: f64,
    /// Gamepad and keyboard: sideways speed at full deflection [m/s].
    #[arg(long, value_name = "M_PER_S", allow_negative_numbers = true, default_value_t = TeleopLimits::default().max_vy)]
    max_vy: f64,
    /// Gamepad and keyboard: yaw rate at full deflection [rad/s].
    #[arg(long, value_name = "RAD_PER_S", allow_negative_numbers = true, default_value_t = TeleopLimits::default().max_yaw_rate)]
    max_yaw_rate: f64,
    /// Gamepad: stick deflection (fraction of full) that commands nothing.
    #[arg(long, value_name = "FRACTION", allow_negative_numbers = true, default_value_t = TeleopLimits::default().dead_zone)]
    dead_zone: f64,
    /// The follower to guide; with --tls-dir also the certificate name it must present, the only
    /// one whose telemetry and echoes this leader takes.
    #[arg(long, default_value = "follower")]
    follower: String,
    /// This leader's name: its keys' (the pose of its --go2), and its certificate's with
    /// --tls-dir.
    #[arg(long, default_value = "leader")]
    name: String,
    /// The team, its certificates and the program serving the robots (whose clock
    /// --sim-clock takes and that takes --drive's commands).
    #[command(flatten)]
    common: CommonArgs,
    /// Endpoints to dial: the follower (and a simulator, for its clock).
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
    connect: Vec<String>,
    /// Drive this simulated leader robot (under its vendor's controller, the rod's other end)
    /// with the source; the follower then gets standing commands and follows by the rod alone.
    #[arg(long, value_name = "ROBOT")]
    drive: Option<String>,
    /// Walk this leader's own Go2 (the rod's other end) with the source, through its sport
    /// mode over DDS, and send its pose to the follower; the follower then gets standing
    /// commands and follows by the rod alone. Every exit stops the robot, standing.
    #[arg(long, requires = "iface", conflicts_with = "drive")]
    go2: bool,
    /// With --go2: the network interface wired to the Go2 (DDS uses it only).
    #[arg(long, value_name = "IFACE", requires = "go2")]
    iface: Option<String>,
    /// With --go2: the Go2's DDS domain.
    #[arg(long, value_name = "D", default_value_t = 0, requires = "go2")]
    go2_domain: u16,
    /// Take time from the simulation's clock (a follower whose robot is simulated).
    #[arg(long)]
    sim_clock: bool,
    /// Heartbeats per second.
    #[arg(long, default_value_t = 20.0)]
    heartbeat_hz: f64,
    /// Commands per second.
    #[arg(long, default_value_t = 50.0)]
    command_hz: f64,
    /// Stop after this long [s] (the script's end, or Esc or Ctrl-C otherwise).
    #[arg(long, value_name = "SECONDS")]
    duration_s: Option<f64>,
    /// No live status line.
    #[arg(long)]
    quiet: bool,
    /// Record the run to this MCAP file (refused if it exists): every command and heartbeat
    /// sent, the follower's status, telemetry and echoes as received, and what goes to a leader
    /// robot (--drive, --go2) with a Go2's pose; finished on every exit, Ctrl-C included.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// The live view of the recording (needs --record).
    #[command(flatten)]
    live: tandem_shared::cli::LiveArgs,
}

/// The source the flags name; made last in the setup, because the keyboard's raw mode starts
/// with it.
fn source(args: &RunArgs, limits: TeleopLimits) -> anyhow::Result<Box<dyn VelocitySource>> {
    if let Some(file) = &args.script {
        return Ok(Box::new(CommandScript::from_file(file)?));
    }
    if args.keyboard {
        if let Some(idle) = args.key_idle_stop_s {
            anyhow::ensure!(
                idle.is_finite() && idle > 0.0,
                "--key-idle-stop-s: expected a finite value > 0, got {idle}"
            );
        }
        let teleop = KeyboardTeleop::new(limits);
        let teleop = match args.key_idle_stop_s {
            Some(idle) => teleop.with_idle_stop(idle),
            None => teleop,
        };
        return Ok(Box::new(KeyboardSource::new(teleop)?));
    }
    gamepad(args.gamepad_id, limits)
}

#[cfg(target_os = "linux")]
fn gamepad(id: Option<usize>, limits: TeleopLimits) -> anyhow::Result<Box<dyn VelocitySource>> {
    use tandem_leader::gamepad::EvdevJoystick;
    use tandem_leader::joystick::JoystickSource;
    let pad = EvdevJoystick::open(id)?;
    eprintln!("gamepad {}: {}; hold L1 to move, B stops until L1 is let go", pad.id(), pad.name());
    Ok(Box::new(JoystickSource::new(pad, limits)?))
}

#[cfg(not(target_os = "linux"))]
fn gamepad(_id: Option<usize>, _limits: TeleopLimits) -> anyhow::Result<Box<dyn VelocitySource>> {
    anyhow::bail!("--gamepad: gamepads are read from Linux's evdev devices, and this is not Linux")
}

/// Exit 0 when the source is done (or after --duration-s, or SIGINT), 2 for bad input (no
/// gamepad, no terminal, no such --iface, a --record file that exists), 3 when the link, the Go2
/// or the recording failed.
pub(crate) fn execute(args: RunArgs) -> ExitCode {
    let setup = || -> anyhow::Result<_> {
        let limits = TeleopLimits {
            max_vx: args.max_vx,
            max_vy: args.max_vy,
            max_yaw_rate: args.max_yaw_rate,
            dead_zone: args.dead_zone,
        };
        limits.validate()?;
        for (flag, rate) in
            [("--heartbeat-hz", args.heartbeat_hz), ("--command-hz", args.command_hz)]
        {
            anyhow::ensure!(
                rate.is_finite() && rate > 0.0 && rate <= 1000.0,
                "{flag}: expected 0 < rate ≤ 1000"
            );
        }
        // A folder holding the CA key, another node's key, or a key others may read is refused.
        let tls = args.common.tls(&args.name)?;
        if tls.is_some() && args.common.bridge.is_none() && (args.sim_clock || args.drive.is_some())
        {
            anyhow::bail!(
                "--sim-clock and --drive over TLS need --bridge NAME: the simulator's certificate name"
            );
        }
        let access = tls.as_ref().map(|_| Access {
            me: args.name.clone(),
            pairings: vec![Pairing {
                follower: args.follower.clone(),
                leader: args.name.clone(),
                bridge: args.common.bridge.clone(),
                drives: args.drive.clone(),
            }],
        });
        let transport = TransportConfig {
            team: args.common.team.clone(),
            listen: Vec::new(),
            connect: args.connect.clone(),
            tls,
            access,
        };
        transport.zenoh_config()?;
        if let Some(path) = args.record.as_ref().filter(|path| path.exists()) {
            anyhow::bail!(
                "--record {}: the file exists; refusing to overwrite a recording",
                path.display()
            );
        }
        if args.live.live.is_some() && args.record.is_none() {
            anyhow::bail!("--live serves the run's recording: give --record FILE too");
        }
        let robot = match (&args.drive, &args.iface) {
            (Some(robot), _) => Some(LeaderRobot::Simulated(robot.clone())),
            // Clap lets --iface come only with --go2, and --go2 only with it.
            (None, Some(interface)) => Some(LeaderRobot::Go2(Go2Options {
                interface: interface.clone(),
                domain: args.go2_domain,
            })),
            (None, None) => None,
        };
        let options = RunOptions {
            follower: args.follower.clone(),
            name: args.name.clone(),
            robot,
            transport,
            sim_clock: args.sim_clock,
            heartbeat_hz: args.heartbeat_hz,
            command_hz: args.command_hz,
            duration_s: args.duration_s,
            status_line: !args.quiet,
            record: args.record.clone(),
            live: args.live.options(&args.name)?,
        };
        tandem_shared::transport::log_from_env()?;
        // With --go2 every exit passes through StopMove: a second Ctrl-C that exited at once
        // would leave the robot walking at its last Move.
        let shutdown = if args.go2 {
            tandem_shared::recorder::stop_flag()?
        } else {
            tandem_shared::recorder::shutdown_flag()?
        };
        // Before the source: the keyboard's raw mode starts with it.
        if options.transport.is_plain_loopback() && !args.quiet {
            eprintln!(
                "tandem-leader: plain TCP on loopback: the link is neither encrypted nor \
                 authenticated (fine for a simulation on this machine; use --tls-dir otherwise)"
            );
        }
        Ok((source(&args, limits)?, options, shutdown))
    };
    let (mut source, options, shutdown) = match setup() {
        Ok(setup) => setup,
        Err(err) => {
            eprintln!("error: {err:#}");
            return ExitCode::from(2);
        }
    };
    let result = run(source.as_mut(), &options, &shutdown);
    // Ends the keyboard's raw mode before anything more is printed.
    drop(source);
    match result {
        Ok(report) => {
            let poses = if args.go2 {
                format!(", {} poses of the Go2 sent", report.poses)
            } else {
                String::new()
            };
            let recorded = match (&args.record, report.recorded) {
                (Some(path), Some(recorded)) => format!(
                    "; {} messages recorded to {} ({} dropped)",
                    recorded.messages,
                    path.display(),
                    recorded.dropped
                ),
                _ => String::new(),
            };
            eprintln!(
                "tandem-leader: done at {:.3} s: {} heartbeats, {} commands sent, {} echoes back{poses}{recorded}",
                report.time_s, report.heartbeats, report.commands, report.echoes
            );
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("error: {err}");
            // No such interface is the operator's input, as no gamepad is, and so is a
            // recording's file that appeared after the check (the file is never overwritten).
            let bad_input = match &err {
                RunError::Go2(Go2Error::Dds(DdsError::NoInterface(_))) => true,
                RunError::Recorder(RecorderError::Create { source, .. }) => {
                    source.kind() == std::io::ErrorKind::AlreadyExists
                }
                _ => false,
            };
            ExitCode::from(if bad_input { 2 } else { 3 })
        }
    }
}
