//! `tandem-leader`: the program that guides a follower.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use tandem_leader::script::CommandScript;

mod pki_cli;
mod run_cli;

#[derive(Parser)]
#[command(name = "tandem-leader", version, about = "Guides a tandem follower")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a command script and print the command in force at each step.
    Script {
        /// The script (TOML, a list of [[step]] tables).
        file: PathBuf,
    },
    /// Guide a follower over Zenoh with a script, a gamepad or the keyboard.
    ///
    /// With --drive (a simulated robot) or --go2 (this leader's own Go2, over DDS) the source
    /// walks a leader robot that carries the rod's other end, and the follower, sent standing
    /// commands, follows by the rod.
    Run(Box<run_cli::RunArgs>),
    /// Make the team's certificates for mutual TLS between leader and followers.
    Pki {
        #[command(subcommand)]
        command: pki_cli::PkiCommand,
    },
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Script { file } => script(&file),
        Command::Pki { command } => pki_cli::run(command),
        Command::Run(args) => run_cli::execute(*args),
    }
}

/// Prints the command in force at each step of the script `file`.
fn script(file: &std::path::Path) -> ExitCode {
    match CommandScript::from_file(file) {
        Ok(script) => {
            for step in script.steps() {
                let c = step.command;
                println!(
                    "{:>8.3} s  vx {:+.3} m/s  vy {:+.3} m/s  yaw rate {:+.3} rad/s",
                    step.at_s, c.vx, c.vy, c.yaw_rate
                );
            }
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(2)
        }
    }
}
