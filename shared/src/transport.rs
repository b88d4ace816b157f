//! The Zenoh transport between tandem processes (design.md, "Messages and transport").
//!
//! - Peer mode with multicast and gossip scouting off and static endpoints: the follower
//!   listens, the leader connects. Only one side dials: two peers dialling each other can end
//!   in a split session that never heals (ecosystem.md).
//! - Commands (heartbeats, velocity and joint commands) go with priority RealTime, congestion
//!   control Drop and express; telemetry with priority Data and Drop. A late command is worth
//!   nothing, so nothing ever waits for the network.
//! - Off loopback, links are mutual TLS with the team's CA ([`TlsFiles`]); plain TCP is refused
//!   unless every endpoint is on loopback. A follower can admit `put`s on its command keys only
//!   from the certificate of its paired leader ([`TransportConfig::commander`]), through
//!   Zenoh's access control, which judges the directly connected peer by its certificate's
//!   common name. Zenoh counts what its access control drops (its `stats` feature); a follower
//!   reads the count of rejected commands from its own admin space ([`RejectedCommands`]),
//!   which is open to that node alone: every peer's queries on `@/**` are denied.
//! - Payloads are CDR ([`crate::msg::Message`]). A subscriber decodes each sample and counts
//!   every payload that does not decode or exceeds its size limit ([`Node::malformed`]); such a
//!   payload never reaches the callback.

use crate::cdr::CdrWriter;
use crate::keys::{NameError, TeamKeys, Topic};
use crate::msg::Message;
use std::marker::PhantomData;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

/// The environment variable through which Zenoh takes its runtime's threads (a RON map).
pub const RUNTIME_ENV: &str = "ZENOH_RUNTIME";

/// The follower's Zenoh runtime, for [`RUNTIME_ENV`]: the receive tasks run on the acceptor's
/// runtime, with two workers, as many as the receive runtime has by default.
///
/// A link the follower accepts (its leader's) is registered with the acceptor's I/O driver.
/// With the default runtimes, a command's arrival wakes that driver's thread, which then wakes
/// a receive worker to read it: two thread wake-ups where one will do. On the 2-core VM a
/// wake-up costs tens of µs, so the default takes 126–175 µs p50 leader to follower, against
/// 75–102 µs with this setting, measured alternately in the same session.
pub const FOLLOWER_RUNTIME: &str = "(rx: (handover: acc), acc: (worker_threads: 2))";

/// Zenoh's own log on standard error, filtered as the `RUST_LOG` variable says
/// (`RUST_LOG=zenoh=info` shows links opening and closing, `zenoh=debug` why a peer was
/// refused); standard output stays the program's. Nothing when the variable is unset; a filter
/// that does not parse is an error naming it.
pub fn log_from_env() -> Result<(), TransportError> {
    let Some(directives) = std::env::var_os("RUST_LOG") else { return Ok(()) };
    let directives = directives.to_string_lossy();
    let filter = tracing_subscriber::EnvFilter::try_new(&*directives)
        .map_err(|e| TransportError::Log(format!("RUST_LOG '{directives}': {e}")))?;
    // Colours only on a terminal, not in a log file; a second call keeps the first subscriber.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_thread_names(true)
        .try_init();
    Ok(())
}

/// Why the transport could not be set up or used.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A team or robot name that cannot be a key.
    #[error(transparent)]
    Name(#[from] NameError),
    /// An endpoint that is not `tcp/HOST:PORT` or `tls/HOST:PORT`.
    #[error("endpoint '{0}': expected tcp/HOST:PORT or tls/HOST:PORT")]
    Endpoint(String),
    /// Plain TCP to a host that is not on loopback.
    #[error(
        "endpoint '{0}': plain TCP is only allowed on loopback; use tls/… with the team's certificates (tandem-leader pki)"
    )]
    PlainOffLoopback(String),
    /// A `tls/` endpoint without certificates.
    #[error("endpoint '{0}' is TLS but no certificates were given")]
    TlsWithoutCertificates(String),
    /// A certificate file that cannot be read.
    #[error("cannot read {what} {}: {source}", path.display())]
    Certificate {
        /// Which file.
        what: &'static str,
        /// Its path.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Access control by certificate name without certificates.
    #[error("a paired leader ('{0}') can only be enforced over TLS: give the team's certificates")]
    CommanderWithoutTls(String),
    /// Zenoh refused the configuration or failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A `RUST_LOG` filter that does not parse.
    #[error("{0}")]
    Log(String),
}

fn zenoh_error(error: impl std::fmt::Display) -> TransportError {
    TransportError::Zenoh(error.to_string())
}

/// The team CA and this node's certificate and key (PEM files), as `tandem-leader pki` writes
/// them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// The team CA's certificate.
    pub ca: PathBuf,
    /// This node's certificate, signed by the CA (its common name is its role's name).
    pub certificate: PathBuf,
    /// This node's private key.
    pub private_key: PathBuf,
}

/// How a node joins the network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TransportConfig {
    /// The team: the keys' namespace.
    pub team: String,
    /// Endpoints to listen on (the follower's side), e.g. `tls/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// Endpoints to dial (the leader's side), e.g. `tls/192.168.12.1:7447`.
    pub connect: Vec<String>,
    /// Certificates; required for any `tls/` endpoint.
    pub tls: Option<TlsFiles>,
    /// `(robot, certificate common name)`: only a peer with that name may `put` on `robot`'s
    /// command keys (cmd_vel, heartbeat). Requires TLS.
    pub commander: Option<(String, String)>,
}

/// Whether `host` (from `HOST:PORT`) is a loopback address.
fn is_loopback(host: &str) -> bool {
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Splits `proto/HOST:PORT` (an optional `#…` suffix is Zenoh's and kept) into the protocol and
/// the host.
fn parse_endpoint(endpoint: &str) -> Result<(&str, &str), TransportError> {
    let bad = || TransportError::Endpoint(endpoint.to_owned());
    let (protocol, address) = endpoint.split_once('/').ok_or_else(bad)?;
    let address = address.split('#').next().unwrap_or_default();
    let (host, port) = address.rsplit_once(':').ok_or_else(bad)?;
    if !matches!(protocol, "tcp" | "tls") || host.is_empty() || port.parse::<u16>().is_err() {
        return Err(bad());
    }
    Ok((protocol, host))
}

fn json_string(text: &str) -> String {
    // Paths and names are written as JSON strings; Debug quoting of a str is JSON-compatible for
    // the printable characters these contain.
    format!("{text:?}")
}

fn json_list(items: &[String]) -> String {
    format!("[{}]", items.iter().map(|s| json_string(s)).collect::<Vec<_>>().join(","))
}

impl TransportConfig {
    /// Whether every endpoint is plain TCP on loopback (a local simulation or test): the
    /// caller says so at start-up.
    pub fn is_plain_loopback(&self) -> bool {
        self.listen.iter().chain(&self.connect).all(|e| {
            parse_endpoint(e).is_ok_and(|(protocol, host)| protocol == "tcp" && is_loopback(host))
        })
    }

    /// The Zenoh configuration, after checking the rules of the module doc.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, TransportError> {
        TeamKeys::new(&self.team)?;
        for endpoint in self.listen.iter().chain(&self.connect) {
            let (protocol, host) = parse_endpoint(endpoint)?;
            match protocol {
                "tcp" if !is_loopback(host) => {
                    return Err(TransportError::PlainOffLoopback(endpoint.clone()));
                }
                "tls" if self.tls.is_none() => {
                    return Err(TransportError::TlsWithoutCertificates(endpoint.clone()));
                }
                _ => {}
            }
        }
        let mut config = zenoh::Config::default();
        let mut set = |key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| TransportError::Zenoh(format!("{key}: {e}")))
        };
        set("mode", json_string("peer"))?;
        set("scouting/multicast/enabled", "false".into())?;
        set("scouting/gossip/enabled", "false".into())?;
        set("listen/endpoints", json_list(&self.listen))?;
        set("connect/endpoints", json_list(&self.connect))?;
        if let Some(tls) = &self.tls {
            for (what, path) in [
                ("CA certificate", &tls.ca),
                ("certificate", &tls.certificate),
                ("private key", &tls.private_key),
            ] {
                std::fs::metadata(path).map_err(|source| TransportError::Certificate {
                    what,
                    path: path.clone(),
                    source,
                })?;
            }
            let path = |p: &PathBuf| json_string(&p.to_string_lossy());
            set("transport/link/tls/root_ca_certificate", path(&tls.ca))?;
            set("transport/link/tls/listen_certificate", path(&tls.certificate))?;
            set("transport/link/tls/listen_private_key", path(&tls.private_key))?;
            set("transport/link/tls/connect_certificate", path(&tls.certificate))?;
            set("transport/link/tls/connect_private_key", path(&tls.private_key))?;
            set("transport/link/tls/enable_mtls", "true".into())?;
        }
        if let Some((robot, name)) = &self.commander {
            if self.tls.is_none() {
                return Err(TransportError::CommanderWithoutTls(name.clone()));
            }
            let keys = TeamKeys::new(&self.team)?;
            let command_keys: Vec<String> = [Topic::CmdVel, Topic::Heartbeat]
                .into_iter()
                .map(|topic| keys.key(robot, topic))
                .collect::<Result<_, _>>()?;
            set("access_control", access_control(&command_keys, name))?;
            // The admin space holds Zenoh's counters, among them the rejected commands.
            set("adminspace/enabled", "true".into())?;
            set("adminspace/permissions/read", "true".into())?;
            set("adminspace/permissions/write", "false".into())?;
        }
        Ok(config)
    }
}

/// Zenoh access control that admits `put`s on `command_keys` only from the peer whose
/// certificate is named `commander`, refuses every peer's queries on the admin space, and allows
/// everything else: all other traffic in both directions, and the commander's own declarations.
/// The rules are Zenoh's: a `deny` rule for a subject that matches every peer, overridden by an
/// `allow` for the commander's name.
fn access_control(command_keys: &[String], commander: &str) -> String {
    let keys = json_list(command_keys);
    let commander = json_string(commander);
    format!(
        r#"{{
  enabled: true,
  default_permission: "allow",
  rules: [
    {{ id: "commands_in", messages: ["put", "delete"], flows: ["ingress"], permission: "deny", key_exprs: {keys} }},
    {{ id: "commands_from_leader", messages: ["put", "delete"], flows: ["ingress"], permission: "allow", key_exprs: {keys} }},
    {{ id: "admin_space", messages: ["query"], flows: ["ingress"], permission: "deny", key_exprs: ["@/**"] }},
  ],
  subjects: [
    {{ id: "anyone" }},
    {{ id: "leader", cert_common_names: [{commander}] }},
  ],
  policies: [
    {{ rules: ["commands_in", "admin_space"], subjects: ["anyone"] }},
    {{ rules: ["commands_from_leader", "admin_space"], subjects: ["leader"] }},
  ],
}}"#
    )
}

/// The `put`s Zenoh's access control dropped on ingress, from its OpenMetrics text: the sum of
/// the `count` lines of the received-and-dropped payload histogram with reason `access-control`.
fn rejected_puts(metrics: &str) -> u64 {
    metrics
        .lines()
        .filter_map(|line| {
            let (name, rest) = line.split_once('{')?;
            let (labels, value) = rest.rsplit_once('}')?;
            let counted = name == "zenoh_rx_network_message_dropped_payload_bytes_count"
                && labels.contains(r#"reason="access-control""#)
                && labels.contains(r#"message="put""#);
            counted.then(|| value.trim().parse::<f64>().ok()).flatten()
        })
        .map(|count| count as u64)
        .sum()
}

/// Commands (`put`s on the command keys) that the access control of
/// [`TransportConfig::commander`] rejected since the node opened, from any peer. Zenoh drops them
/// before any subscriber sees them, and counts them; [`RejectedCommands::count`] asks the node's
/// admin space for that count.
#[derive(Clone)]
pub struct RejectedCommands {
    /// The node's session; `None` without access control.
    session: Option<zenoh::Session>,
}

impl RejectedCommands {
    /// The count so far: a local query that formats all of Zenoh's counters, so call it at most
    /// every second or so, and off the control thread. Always 0 without access control.
    pub fn count(&self) -> Result<u64, TransportError> {
        let Some(session) = &self.session else { return Ok(0) };
        let selector = format!(
            "@/{}/peer/metrics?compression=false;descriptors=false;per_transport=false;per_link=false;per_key=false;disconnected=true",
            session.zid()
        );
        let replies = session
            .get(selector)
            .timeout(std::time::Duration::from_secs(1))
            .wait()
            .map_err(zenoh_error)?;
        let reply = replies.recv().map_err(|e| zenoh_error(format!("admin space: {e}")))?;
        let sample = reply.result().map_err(|e| zenoh_error(format!("admin space: {e:?}")))?;
        let text = sample.payload().try_to_string().map_err(zenoh_error)?;
        Ok(rejected_puts(&text))
    }
}

/// A Zenoh session for one team, with the counters its subscribers keep.
pub struct Node {
    session: zenoh::Session,
    keys: TeamKeys,
    malformed: Arc<AtomicU64>,
    /// Whether access control guards the command keys (and so counts what it refuses).
    access_control: bool,
}

impl Node {
    /// Opens a session with `config`.
    pub fn open(config: &TransportConfig) -> Result<Self, TransportError> {
        let keys = TeamKeys::new(&config.team)?;
        let session = zenoh::open(config.zenoh_config()?).wait().map_err(zenoh_error)?;
        Ok(Self {
            session,
            keys,
            malformed: Arc::new(AtomicU64::new(0)),
            access_control: config.commander.is_some(),
        })
    }

    /// The team's keys.
    pub fn keys(&self) -> &TeamKeys {
        &self.keys
    }

    /// Payloads that did not decode or were too large, over all subscribers of this node.
    pub fn malformed(&self) -> u64 {
        self.malformed.load(Ordering::Relaxed)
    }

    /// The count of commands this node's access control rejected ([`RejectedCommands`]), as a
    /// handle another thread can read it through.
    pub fn rejected_commands(&self) -> RejectedCommands {
        RejectedCommands { session: self.access_control.then(|| self.session.clone()) }
    }

    /// The number of peers this node is connected to.
    pub fn peer_count(&self) -> usize {
        self.session.info().peers_zid().wait().count()
    }

    /// A publisher of `M` on `robot`'s `topic`, with the topic's QoS (module doc).
    pub fn publisher<M: Message>(
        &self,
        robot: &str,
        topic: Topic,
    ) -> Result<Publisher<M>, TransportError> {
        let key = self.keys.key(robot, topic)?;
        self.publisher_on(key, topic.is_command())
    }

    /// A publisher of `M` on the simulation clock key (telemetry QoS).
    pub fn clock_publisher<M: Message>(&self) -> Result<Publisher<M>, TransportError> {
        self.publisher_on(self.keys.clock(), false)
    }

    fn publisher_on<M: Message>(
        &self,
        key: String,
        command: bool,
    ) -> Result<Publisher<M>, TransportError> {
        let builder =
            self.session.declare_publisher(key).congestion_control(CongestionControl::Drop);
        let publisher = if command {
            builder.priority(Priority::RealTime).express(true).wait()
        } else {
            builder.priority(Priority::Data).wait()
        }
        .map_err(zenoh_error)?;
        Ok(Publisher { publisher, writer: CdrWriter::new(), _message: PhantomData })
    }

    /// Calls `on_message` (on Zenoh's thread: keep it short and non-blocking) with every `M`
    /// arriving on `robot`'s `topic` that decodes and is at most `max_bytes` long; the others
    /// are counted in [`Node::malformed`]. The subscription lasts as long as the returned value.
    pub fn subscribe<M, F>(
        &self,
        robot: &str,
        topic: Topic,
        max_bytes: usize,
        on_message: F,
    ) -> Result<Subscription, TransportError>
    where
        M: Message + Send + 'static,
        F: FnMut(M) + Send + 'static,
    {
        self.subscribe_on(self.keys.key(robot, topic)?, max_bytes, on_message)
    }

    /// As [`Node::subscribe`], on the simulation clock key.
    pub fn subscribe_clock<M, F>(&self, on_message: F) -> Result<Subscription, TransportError>
    where
        M: Message + Send + 'static,
        F: FnMut(M) + Send + 'static,
    {
        self.subscribe_on(self.keys.clock(), 64, on_message)
    }

    fn subscribe_on<M, F>(
        &self,
        key: String,
        max_bytes: usize,
        on_message: F,
    ) -> Result<Subscription, TransportError>
    where
        M: Message + Send + 'static,
        F: FnMut(M) + Send + 'static,
    {
        let malformed = Arc::clone(&self.malformed);
        let on_message = std::sync::Mutex::new(on_message);
        let subscriber = self
            .session
            .declare_subscriber(key)
            .callback(move |sample| {
                let payload = sample.payload();
                let decoded = (payload.len() <= max_bytes)
                    .then(|| M::from_cdr(&payload.to_bytes()).ok())
                    .flatten();
                match decoded {
                    Some(message) => {
                        // Zenoh calls one subscriber's callback from one thread at a time; the
                        // lock is never contended, it only makes the FnMut callable from Fn.
                        if let Ok(mut f) = on_message.lock() {
                            f(message);
                        }
                    }
                    None => {
                        malformed.fetch_add(1, Ordering::Relaxed);
                    }
                }
            })
            .wait()
            .map_err(zenoh_error)?;
        Ok(Subscription { _subscriber: subscriber })
    }

    /// Publishes raw bytes on `robot`'s `topic`, for tests of what a malformed peer sends.
    pub fn put_raw(&self, robot: &str, topic: Topic, bytes: Vec<u8>) -> Result<(), TransportError> {
        let key = self.keys.key(robot, topic)?;
        self.session.put(key, bytes).wait().map_err(zenoh_error)
    }

    /// Closes the session.
    pub fn close(self) -> Result<(), TransportError> {
        self.session.close().wait().map_err(zenoh_error)
    }
}

/// Publishes messages of one type on one key; encoding reuses one buffer.
pub struct Publisher<M> {
    publisher: zenoh::pubsub::Publisher<'static>,
    writer: CdrWriter,
    _message: PhantomData<fn(&M)>,
}

impl<M: Message> Publisher<M> {
    /// Encodes and sends `message`; under congestion it is dropped, never waited for.
    pub fn put(&mut self, message: &M) -> Result<(), TransportError> {
        self.writer.clear();
        message.write(&mut self.writer);
        self.publisher.put(self.writer.as_bytes()).wait().map_err(zenoh_error)
    }
}

/// A live subscription; dropping it ends it.
pub struct Subscription {
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(listen: &[&str], connect: &[&str]) -> TransportConfig {
        TransportConfig {
            team: "blue".into(),
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
            tls: None,
            commander: None,
        }
    }

    #[test]
    fn plain_tcp_only_on_loopback() {
        for ok in ["tcp/127.0.0.1:7447", "tcp/localhost:1", "tcp/[::1]:7447"] {
            assert!(config(&[ok], &[]).zenoh_config().is_ok(), "{ok}");
            assert!(config(&[ok], &[]).is_plain_loopback());
        }
        let error = config(&[], &["tcp/192.168.12.1:7447"]).zenoh_config().unwrap_err();
        assert!(matches!(error, TransportError::PlainOffLoopback(_)), "{error}");
        assert!(error.to_string().contains("192.168.12.1"));
        let error = config(&["tls/0.0.0.0:7447"], &[]).zenoh_config().unwrap_err();
        assert!(matches!(error, TransportError::TlsWithoutCertificates(_)), "{error}");
        for bad in ["udp/127.0.0.1:1", "tcp/127.0.0.1", "127.0.0.1:7447", "tcp/:80", "tcp/h:99999"]
        {
            let error = config(&[bad], &[]).zenoh_config().unwrap_err();
            assert!(matches!(error, TransportError::Endpoint(_)), "{bad}: {error}");
        }
    }

    #[test]
    fn missing_certificates_are_named() {
        let mut c = config(&["tls/127.0.0.1:7447"], &[]);
        c.tls = Some(TlsFiles {
            ca: "/nonexistent/ca.pem".into(),
            certificate: "/nonexistent/f.pem".into(),
            private_key: "/nonexistent/f.key".into(),
        });
        let error = c.zenoh_config().unwrap_err().to_string();
        assert!(
            error.contains("CA certificate") && error.contains("/nonexistent/ca.pem"),
            "{error}"
        );
    }

    #[test]
    fn the_access_control_block_is_accepted_by_zenoh() {
        let mut c = config(&["tcp/127.0.0.1:7447"], &[]);
        c.commander = Some(("follower".into(), "leader".into()));
        let error = c.zenoh_config().unwrap_err();
        assert!(matches!(error, TransportError::CommanderWithoutTls(_)), "{error}");
        // Zenoh only checks that the files exist when the link opens; any file will do here.
        let file = std::env::current_exe().unwrap();
        c.tls = Some(TlsFiles { ca: file.clone(), certificate: file.clone(), private_key: file });
        c.zenoh_config().unwrap();
        let text = access_control(&["tandem/blue/follower/cmd_vel".into()], "leader");
        assert!(text.contains(r#"cert_common_names: ["leader"]"#), "{text}");
    }
}
