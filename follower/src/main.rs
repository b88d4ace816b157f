//! `tandem-follower`: the follower robot's program.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use tandem_follower::model::RobotModel;
use tandem_follower::process::cli::{RunArgs, check_joint_limits, parse_numbers};
use tandem_follower::process::report::ModelReport;
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};

#[derive(Parser)]
#[command(name = "tandem-follower", version, about = "The compliant follower robot")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the model's kinematics and dynamics at one state as JSON.
    Model(ModelArgs),
    /// Run the compliant controller: the robot over Zenoh (simulated) or a Go2 over DDS
    /// (`--robot go2 --iface IFACE`), commands from the paired leader.
    Run(RunArgs),
    /// Give a lying Go2 back to its vendor controller (the motion switcher's `normal` mode).
    Go2Vendor(Go2VendorArgs),
}

#[derive(Args)]
struct Go2VendorArgs {
    /// The network interface wired to the robot.
    #[arg(long, value_name = "IFACE")]
    iface: String,
    /// The DDS domain (0 on a real Go2).
    #[arg(long, default_value_t = 0)]
    domain: u16,
    /// The robot hangs in a harness: skip the lying check.
    #[arg(long)]
    hung: bool,
}

#[derive(Args)]
struct ModelArgs {
    /// The 12 joint angles [rad], FL, FR, RL, RR × hip, thigh, calf.
    #[arg(long, value_name = "J1,…,J12", value_parser = parse_numbers::<12>, allow_hyphen_values = true)]
    joints: [f64; 12],
    /// Base roll, pitch, yaw [rad] (R = Rz·Ry·Rx); the base sits at the world origin.
    #[arg(long, value_name = "R,P,Y", value_parser = parse_numbers::<3>, allow_hyphen_values = true)]
    base_rpy: Option<[f64; 3]>,
    /// Generalized velocity ν = [v, ω (in the base frame), 12 joint rates]; zero if absent.
    #[arg(long, value_name = "V1,…,V18", value_parser = parse_numbers::<18>, allow_hyphen_values = true)]
    velocities: Option<[f64; 18]>,
    /// An MJCF robot description to use instead of the built-in Go2.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
}

fn main() -> ExitCode {
    use tandem_shared::transport::{FOLLOWER_RUNTIME, RUNTIME_ENV};
    // Zenoh reads its runtime's shape once, from the environment; a user's setting wins.
    if std::env::var_os(RUNTIME_ENV).is_none() {
        // SAFETY: nothing else runs yet (no thread is started before this line), so nothing
        // reads the environment while it changes.
        #[allow(unsafe_code)]
        unsafe {
            std::env::set_var(RUNTIME_ENV, FOLLOWER_RUNTIME);
        }
    }
    match Cli::parse().command {
        Command::Model(args) => match model(&args) {
            Ok(json) => {
                println!("{json}");
                ExitCode::SUCCESS
            }
            Err(err) => {
                eprintln!("error: {err:#}");
                ExitCode::from(2)
            }
        },
        Command::Run(args) => run(&args),
        Command::Go2Vendor(args) => go2_vendor(&args),
    }
}

/// Exit 0 after a clean stop, 2 for bad arguments or configuration, 3 when the run failed.
fn run(args: &RunArgs) -> ExitCode {
    let setup = || -> anyhow::Result<_> {
        tandem_shared::transport::log_from_env()?;
        let config = args.follower_config()?;
        let options = args.runtime_options()?;
        // Every signal only asks to stop: the run's last step damps the robot, and a second
        // Ctrl-C must not skip it.
        let shutdown = tandem_shared::recorder::stop_flag()?;
        Ok((config, options, shutdown))
    };
    let (config, options, shutdown) = match setup() {
        Ok(setup) => setup,
        Err(err) => {
            eprintln!("error: {err:#}");
            return ExitCode::from(2);
        }
    };
    if options.transport.is_plain_loopback() {
        eprintln!(
            "tandem-follower: plain TCP on loopback: the link is neither encrypted nor \
             authenticated (fine for a simulation on this machine; use --tls-dir otherwise)"
        );
    }
    match tandem_follower::process::runtime::run(config, &RobotModel::go2(), &options, &shutdown) {
        Ok(report) => {
            eprintln!(
                "tandem-follower: stopped at {:.3} s after {} ticks ({} fallbacks, {} MPC failures, \
                 {} QP solves not converged, {} controlled stops); leader: {} \
                 commands taken, {} stale, {} out of order, {} stamped ahead, {} heartbeats ({} missed, \
                 {} stamped ahead, {} leader sessions); {} rejected from other peers; {} malformed; \
                 {} LiDAR clouds ({} dropped); {} sensor sets refused; {} robot clock resets; {} \
                 answers repeated to the robot; loop period p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
                report.time_s,
                report.counters.ticks,
                report.counters.fallbacks,
                report.counters.mpc_failures,
                report.counters.qp_unconverged,
                report.counters.overloads,
                report.link.commands_accepted,
                report.link.commands_stale,
                report.link.commands_out_of_order,
                report.link.commands_future,
                report.link.heartbeats_received,
                report.link.heartbeats_missed,
                report.link.heartbeats_future,
                report.link.leader_sessions,
                report.rejected,
                report.malformed,
                report.clouds,
                report.clouds_dropped,
                report.sensors_refused,
                report.robot_clock_resets,
                report.answers_repeated,
                report.periods.quantile(0.5).unwrap_or(f64::NAN) * 1e3,
                report.periods.quantile(0.99).unwrap_or(f64::NAN) * 1e3,
                report.periods.max_s() * 1e3,
            );
            if let Some((published, dropped)) = report.live {
                eprintln!(
                    "tandem-follower: live view: {published} messages published, {dropped} dropped"
                );
            }
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(3)
        }
    }
}

/// Exit 0 with the vendor controller back, 3 when the robot refused or did not answer.
fn go2_vendor(args: &Go2VendorArgs) -> ExitCode {
    use tandem_follower::process::go2::{Go2Options, Go2Params, restore_vendor_controller};
    let options =
        Go2Options { interface: args.iface.clone(), domain: args.domain, hung: args.hung };
    match restore_vendor_controller(&options, &Go2Params::default()) {
        Ok(()) => {
            eprintln!("tandem-follower: the vendor controller has the robot again");
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(3)
        }
    }
}

fn model(args: &ModelArgs) -> anyhow::Result<String> {
    let quad = match &args.model {
        None => Quadruped::go2(),
        Some(path) => Quadruped::from_model(&RobotModel::from_file(path)?)?,
    };
    let joints = Vector12::from(args.joints);
    check_joint_limits(&quad, &joints).map_err(|e| anyhow::anyhow!("--joints: {e}"))?;
    let rpy = args.base_rpy.unwrap_or_default().into();
    let nu = args.velocities.map(Vector18::from).unwrap_or_default();
    let report = ModelReport::compute(&quad, &Configuration::from_rpy(rpy, joints), &nu);
    Ok(serde_json::to_string_pretty(&report)?)
}
