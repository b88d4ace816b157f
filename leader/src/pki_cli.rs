//! `tandem-leader pki`: the team's certificates for the transport's mutual TLS
//! (`tandem_shared::pki`). The leader's binary carries it because the team's operator runs the
//! leader; the CA key stays on that machine and only node certificates go to the robots.

use clap::Subcommand;
use std::path::PathBuf;
use std::process::ExitCode;
use tandem_shared::pki;

#[derive(Subcommand)]
pub(crate) enum PkiCommand {
    /// Create the team CA (DIR/ca.pem, DIR/ca.key); refuses to overwrite one.
    Init {
        /// Where the team's certificates live (created if missing).
        #[arg(long)]
        dir: PathBuf,
        /// The team (the keys' namespace), named in the CA's common name.
        #[arg(long)]
        team: String,
    },
    /// Sign a certificate for one node (DIR/NAME.pem, DIR/NAME.key) with the team CA.
    Issue {
        /// The directory holding the team CA.
        #[arg(long)]
        dir: PathBuf,
        /// The node's name, its certificate's common name: what a follower's access control
        /// names as its paired leader (e.g. `leader`), or the robot's name.
        #[arg(long)]
        name: String,
        /// An IP address or DNS name the node is reached at (repeatable; default localhost and
        /// 127.0.0.1).
        #[arg(long = "host", value_name = "HOST")]
        hosts: Vec<String>,
    },
}

/// Runs `command`: prints the files written and exits 0, or prints why not and exits 2.
pub(crate) fn run(command: PkiCommand) -> ExitCode {
    let written = match command {
        PkiCommand::Init { dir, team } => {
            pki::init(&dir, &team).map(|ca| vec![ca.certificate, ca.private_key])
        }
        PkiCommand::Issue { dir, name, hosts } => {
            pki::issue(&dir, &name, &hosts).map(|tls| vec![tls.certificate, tls.private_key])
        }
    };
    match written {
        Ok(files) => {
            for file in files {
                println!("wrote {}", file.display());
            }
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(2)
        }
    }
}
