//! `tandem-leader run`: the command line of [`tandem_leader::run`].

use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use tandem_leader::run::{RunOptions, run};
use tandem_leader::script::CommandScript;
use tandem_shared::pki::node_files;
use tandem_shared::transport::TransportConfig;

#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// The script of velocity commands to send (TOML [[step]] tables; `tandem-leader script`
    /// checks one).
    #[arg(long, value_name = "FILE")]
    script: PathBuf,
    /// The follower to guide.
    #[arg(long, default_value = "follower")]
    follower: String,
    /// This leader's certificate name with --tls-dir.
    #[arg(long, default_value = "leader")]
    name: String,
    /// The team: the namespace of every key.
    #[arg(long, default_value = "tandem")]
    team: String,
    /// Endpoints to dial: the follower (and a simulator, for its clock).
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
    connect: Vec<String>,
    /// Directory with the team's certificates (`tandem-leader pki`): ca.pem, NAME.pem, NAME.key.
    #[arg(long, value_name = "DIR")]
    tls_dir: Option<PathBuf>,
    /// Take time from the simulation's clock (a follower whose robot is simulated).
    #[arg(long)]
    sim_clock: bool,
    /// Heartbeats per second.
    #[arg(long, default_value_t = 20.0)]
    heartbeat_hz: f64,
    /// Commands per second.
    #[arg(long, default_value_t = 50.0)]
    command_hz: f64,
    /// Stop after this long [s] (the script's end otherwise).
    #[arg(long, value_name = "SECONDS")]
    duration_s: Option<f64>,
    /// No live status line.
    #[arg(long)]
    quiet: bool,
}

/// Exit 0 after the script, 2 for bad input, 3 when the link failed.
pub(crate) fn execute(args: RunArgs) -> ExitCode {
    let setup = || -> anyhow::Result<_> {
        let script = CommandScript::from_file(&args.script)?;
        for (flag, rate) in
            [("--heartbeat-hz", args.heartbeat_hz), ("--command-hz", args.command_hz)]
        {
            anyhow::ensure!(
                rate.is_finite() && rate > 0.0 && rate <= 1000.0,
                "{flag}: expected 0 < rate ≤ 1000"
            );
        }
        let tls = args.tls_dir.as_ref().map(|dir| node_files(dir, &args.name));
        let transport = TransportConfig {
            team: args.team.clone(),
            listen: Vec::new(),
            connect: args.connect.clone(),
            tls,
            commander: None,
        };
        transport.zenoh_config()?;
        let options = RunOptions {
            follower: args.follower.clone(),
            transport,
            sim_clock: args.sim_clock,
            heartbeat_hz: args.heartbeat_hz,
            command_hz: args.command_hz,
            duration_s: args.duration_s,
            status_line: !args.quiet,
        };
        let shutdown = tandem_shared::recorder::shutdown_flag()?;
        Ok((script, options, shutdown))
    };
    let (mut script, options, shutdown) = match setup() {
        Ok(setup) => setup,
        Err(err) => {
            eprintln!("error: {err:#}");
            return ExitCode::from(2);
        }
    };
    match run(&mut script, &options, &shutdown) {
        Ok(report) => {
            eprintln!(
                "tandem-leader: done at {:.3} s: {} heartbeats, {} commands sent, {} echoes back",
                report.time_s, report.heartbeats, report.commands, report.echoes
            );
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(3)
        }
    }
}
