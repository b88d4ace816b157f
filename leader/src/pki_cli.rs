//! `tandem-leader pki`: the team's certificates for the transport's mutual TLS
//! (`tandem_shared::pki`). The leader's binary carries it because the team's operator runs the
//! leader; the CA key stays on that machine and only node certificates go to the robots:
//! `pki export` copies one node's files, and nothing else, into the folder for its robot.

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
    /// Copy one node's files (ca.pem, NAME.pem, NAME.key) into a folder of its own, the one to
    /// put on its robot: never the CA key nor another node's files. Refuses a target holding
    /// either; replaces the node's own files (after `issue` again).
    Export {
        /// The directory holding the team's certificates.
        #[arg(long)]
        dir: PathBuf,
        /// The node whose files to copy.
        #[arg(long)]
        name: String,
        /// The node's folder (created with mode 0700 if missing): its `--tls-dir`.
        #[arg(long, value_name = "DIR")]
        to: PathBuf,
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
        PkiCommand::Export { dir, name, to } => {
            pki::export(&dir, &name, &to).map(|tls| vec![tls.ca, tls.certificate, tls.private_key])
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
