//! The command-line flags the network programs share (`tandem-follower run`,
//! `tandem-leader run`): the team, its certificates and the program that serves the robots, with
//! one spelling, one help text and one check.

use crate::pki::{PkiError, check_node_dir};
use crate::transport::TlsFiles;
use std::path::PathBuf;

/// The flags every tandem node takes; each binary flattens them into its own.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct CommonArgs {
    /// The team: the namespace of every key.
    #[arg(long, default_value = "tandem")]
    pub team: String,
    /// Directory with the team's certificates (`tandem-leader pki`): ca.pem, NAME.pem, NAME.key.
    #[arg(long, value_name = "DIR")]
    pub tls_dir: Option<PathBuf>,
    /// With --tls-dir: the certificate name of the program that serves the robots over Zenoh
    /// (the simulator, `sim` in `tandem-scenarios run --distributed --tls`), the only one whose
    /// sensors and clock are taken and that takes a driven robot's commands.
    #[arg(long, value_name = "NAME", requires = "tls_dir")]
    pub bridge: Option<String>,
}

impl CommonArgs {
    /// The certificate and key of node `name` from --tls-dir, checked (no CA key, no other
    /// node's key, a key only its owner reads); `None` without --tls-dir.
    pub fn tls(&self, name: &str) -> Result<Option<TlsFiles>, PkiError> {
        self.tls_dir.as_deref().map(|dir| check_node_dir(dir, name)).transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Program {
        #[command(flatten)]
        common: CommonArgs,
    }

    #[test]
    fn defaults_and_flags() {
        let parsed = Program::try_parse_from(["p"]).unwrap().common;
        assert_eq!(parsed, CommonArgs { team: "tandem".into(), tls_dir: None, bridge: None });
        assert_eq!(parsed.tls("x").unwrap(), None, "no folder, no TLS");
        let parsed =
            Program::try_parse_from(["p", "--team", "t", "--tls-dir", "d", "--bridge", "sim"])
                .unwrap()
                .common;
        assert_eq!(parsed.team, "t");
        assert_eq!(parsed.bridge.as_deref(), Some("sim"));
    }

    #[test]
    fn a_bridge_needs_the_certificates() {
        let error = Program::try_parse_from(["p", "--bridge", "sim"]).err().unwrap().to_string();
        assert!(error.contains("--tls-dir"), "{error}");
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_it() {
        let args = CommonArgs {
            team: "tandem".into(),
            tls_dir: Some(PathBuf::from("/nonexistent/tandem-pki")),
            bridge: None,
        };
        let error = args.tls("follower").unwrap_err().to_string();
        assert!(error.contains("/nonexistent/tandem-pki"), "{error}");
    }
}
