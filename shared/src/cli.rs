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

/// The live view's flags (`--live`, [`crate::live`]), the same on every program that has one.
#[cfg(feature = "live")]
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct LiveArgs {
    /// Serve a live view to Foxglove (its WebSocket protocol: open Foxglove, "Open connection",
    /// the printed address): every recorded topic as it is written, read-only. On loopback
    /// port 8765 unless ADDR is given (port 0 picks a free one); beyond loopback only over TLS,
    /// with --live-cert and --live-key.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = "127.0.0.1:8765"
    )]
    pub live: Option<std::net::SocketAddr>,
    /// With --live: the server's certificate (PEM), e.g. one `tandem-leader pki issue --host`
    /// made for this machine's address; the live view then only takes `wss://`.
    #[arg(long, value_name = "FILE", requires = "live", requires = "live_key")]
    pub live_cert: Option<PathBuf>,
    /// With --live-cert: its private key (PKCS#8 PEM).
    #[arg(long, value_name = "FILE", requires = "live_cert")]
    pub live_key: Option<PathBuf>,
}

#[cfg(feature = "live")]
impl LiveArgs {
    /// The live view's options, the server named `name`; `None` without --live.
    pub fn options(
        &self,
        name: &str,
    ) -> Result<Option<crate::live::LiveOptions>, crate::live::LiveError> {
        let Some(address) = self.live else { return Ok(None) };
        let tls = match (&self.live_cert, &self.live_key) {
            (Some(cert), Some(key)) => Some(crate::live::LiveTls::read(cert, key)?),
            _ => None,
        };
        Ok(Some(crate::live::LiveOptions { address, tls, name: name.to_owned() }))
    }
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

    #[cfg(feature = "live")]
    #[test]
    fn live_defaults_to_loopback_and_takes_an_address() {
        #[derive(Parser)]
        struct Live {
            #[command(flatten)]
            live: LiveArgs,
        }
        let parse = |args: &[&str]| Live::try_parse_from(args).map(|p| p.live);
        assert_eq!(parse(&["p"]).unwrap().live, None, "off by default");
        let address = parse(&["p", "--live"]).unwrap().live.unwrap();
        assert!(address.ip().is_loopback() && address.port() == 8765, "{address}");
        let address = parse(&["p", "--live", "0.0.0.0:9000"]).unwrap().live.unwrap();
        assert_eq!(address.to_string(), "0.0.0.0:9000");
        assert!(parse(&["p", "--live-cert", "c.pem", "--live-key", "k.pem"]).is_err());
        assert!(parse(&["p", "--live", "--live-cert", "c.pem"]).is_err(), "a key too");
        let error = parse(&["p", "--live", "--live-cert", "/nonexistent/c.pem", "--live-key", "k"])
            .unwrap()
            .options("x")
            .unwrap_err()
            .to_string();
        assert!(error.contains("/nonexistent/c.pem"), "{error}");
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
