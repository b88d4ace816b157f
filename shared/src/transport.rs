//! The Zenoh transport between tandem processes (docs/conventions.md, Messages and transport).
//!
//! - Peer mode with multicast and gossip scouting off and static endpoints: the follower
//!   listens, the leader connects. Only one side dials: two peers dialling each other can end
//!   in a split session that never heals (docs/decisions.md, Zenoh: one side dials).
//! - Commands (heartbeats, velocity and joint commands) go with priority RealTime, congestion
//!   control Drop and express; telemetry with priority Data and Drop. A late command is worth
//!   nothing, so nothing ever waits for the network.
//! - Off loopback, links are mutual TLS with the team's CA ([`TlsFiles`]); plain TCP is refused
//!   unless every endpoint is on loopback, and then carries no names, so no access control: a
//!   simulation on one machine, which the programs announce as unauthenticated. An endpoint's
//!   `#…` suffix is refused (it could switch mutual TLS off).
//! - Over TLS every node runs Zenoh's access control, deny by default, with allow rules only
//!   ([`TransportConfig::access`]): Zenoh judges the directly connected peer by its
//!   certificate's common name, and lets a message pass when an allow rule of a subject the
//!   peer matches *includes* its key. The rules derive from one table of the team's streams,
//!   [`Pairing::flows`]; for follower `F` (keys `tandem/T/F/…`), leader `L` and bridge `B` (the
//!   simulator; none for a robot wired to the follower):
//!
//!   | from | to | keys |
//!   |---|---|---|
//!   | L | F | `cmd_vel`, `heartbeat`; the leader's own `tandem/T/L/pose` (its robot's pose) |
//!   | F | L | `heartbeat_echo`, `status`, `estimated_wrench`, `base_twist`, `gait_state`, `cbf_state` |
//!   | B | F | `robot/joint_states`, `robot/imu`, `robot/lidar` |
//!   | F | B | `robot/joint_command`, and the telemetry (`status` … `cbf_state`) |
//!   | B | L | `tandem/T/clock` |
//!   | L | B | `heartbeat` (the simulator starts on it); the driven robot's `robot/vendor_cmd_vel` |
//!
//!   Each stream allows, at its sender, the put out to the receiver and the receiver's
//!   subscription in; at its receiver, the put in from the sender and its own subscription out
//!   (to the sender, and to every team peer so that a peer's forbidden puts are sent, refused and
//!   counted rather than never seen). Everything else is refused both ways: any other sender of
//!   a key, wildcard puts (`tandem/**`, `tandem/T/*/cmd_vel`) even from the right peer, deletes,
//!   queries (the admin space among them), queryables and liveliness.
//! - Zenoh counts what its access control drops (its `stats` feature); a node reads the count of
//!   refused puts and deletes from its own admin space ([`RejectedCommands`]), which no peer may
//!   query.
//! - A link reassembles at most [`MAX_MESSAGE_BYTES`], just above a LiDAR cloud.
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
    #[error(
        "access control by certificate name ('{0}' and its peers) needs TLS: give the team's certificates"
    )]
    AccessWithoutTls(String),
    /// Certificates without access control: any team certificate could then do anything.
    #[error(
        "TLS without access control would let any team certificate command and feed this node: name its peers (e.g. the follower's --leader)"
    )]
    TlsWithoutAccess,
    /// An endpoint with Zenoh's `#…` configuration suffix, which could override the team's TLS
    /// settings (e.g. `#enable_mtls=false`).
    #[error(
        "endpoint '{0}': a '#' suffix could override the team's TLS settings; give only proto/HOST:PORT"
    )]
    EndpointSuffix(String),
    /// A pairing whose follower, leader and bridge are not three distinct names.
    #[error("pairing {0}: the follower, its leader and its bridge need distinct certificate names")]
    PairingNames(String),
    /// A node that takes part in a pairing under another name, or none.
    #[error("access control: '{me}' is not a party to the pairing of follower '{follower}'")]
    NotAParty {
        /// This node's name.
        me: String,
        /// The pairing's follower.
        follower: String,
    },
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
    /// Who this node is and whom it exchanges what with: its access control (module doc).
    /// Required with TLS, and only possible with it (plain TCP carries no names).
    pub access: Option<Access>,
}

/// A message stream of a team: the node named `from` puts on `key` and the node named `to`
/// subscribes to it (names are certificate common names).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Flow {
    /// The sender's certificate name.
    pub from: String,
    /// The receiver's certificate name.
    pub to: String,
    /// The key.
    pub key: String,
}

/// A follower, its leader and the bridge that serves its robot, by certificate name: the one
/// place that says who sends what to whom ([`Pairing::flows`]). Each node of the pairing derives
/// its access control from it, keeping the part it is a party to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pairing {
    /// The follower: its name is both its certificate's and its keys' robot chunk.
    pub follower: String,
    /// The certificate name of its leader: the only peer that may command it.
    pub leader: String,
    /// The certificate name of the program serving the follower's robot (its sensors, motors
    /// and, in simulation, the clock): the simulator. `None` for a robot the follower reaches
    /// itself (the hardware adapter): then no peer may put sensors or read joint commands.
    pub bridge: Option<String>,
    /// A robot the leader drives through the bridge under its vendor's controller
    /// (`vendor_cmd_vel`).
    pub drives: Option<String>,
}

/// The follower's telemetry, which its leader and its bridge both read.
const TELEMETRY: [Topic; 5] =
    [Topic::Status, Topic::EstimatedWrench, Topic::BaseTwist, Topic::GaitState, Topic::CbfState];

impl Pairing {
    /// Every stream of the pairing (module doc, the rule table). Anything not listed is refused
    /// by every node: other keys, other senders, wildcard keys, deletes, queries.
    pub fn flows(&self, keys: &TeamKeys) -> Result<Vec<Flow>, TransportError> {
        let (follower, leader) = (self.follower.as_str(), self.leader.as_str());
        let mut flows = Vec::new();
        let mut add = |from: &str, to: &str, key: String| {
            flows.push(Flow { from: from.to_owned(), to: to.to_owned(), key });
        };
        keys.key(leader, Topic::Status)?;
        let names = [Some(follower), Some(leader), self.bridge.as_deref()];
        if names.iter().flatten().any(|name| *name == ANY_TEAM_PEER)
            || follower == leader
            || self.bridge.as_deref().is_some_and(|bridge| bridge == follower || bridge == leader)
        {
            return Err(TransportError::PairingNames(format!("{names:?}")));
        }
        for topic in [Topic::CmdVel, Topic::Heartbeat] {
            add(leader, follower, keys.key(follower, topic)?);
        }
        // On the leader's own key: the pose is about the leader's robot, not the follower's.
        add(leader, follower, keys.key(leader, Topic::LeaderPose)?);
        for topic in std::iter::once(Topic::HeartbeatEcho).chain(TELEMETRY) {
            add(follower, leader, keys.key(follower, topic)?);
        }
        if let Some(bridge) = self.bridge.as_deref() {
            keys.key(bridge, Topic::Status)?;
            for topic in [Topic::JointStates, Topic::Imu, Topic::Lidar] {
                add(bridge, follower, keys.key(follower, topic)?);
            }
            for topic in std::iter::once(Topic::JointCommand).chain(TELEMETRY) {
                add(follower, bridge, keys.key(follower, topic)?);
            }
            add(bridge, leader, keys.clock());
            // The simulator holds its clock until it hears the leader.
            add(leader, bridge, keys.key(follower, Topic::Heartbeat)?);
            if let Some(driven) = self.drives.as_deref() {
                add(leader, bridge, keys.key(driven, Topic::VendorCmdVel)?);
            }
        }
        Ok(flows)
    }
}

/// A node's access control: its own certificate name and the pairings it takes part in (a
/// follower or a leader: its own; the simulator: one per robot it serves).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Access {
    /// This node's certificate name.
    pub me: String,
    /// The pairings.
    pub pairings: Vec<Pairing>,
}

impl Access {
    /// The flows of every pairing this node is a party to; an error names a pairing it is not.
    pub fn flows(&self, keys: &TeamKeys) -> Result<Vec<Flow>, TransportError> {
        let mut flows = Vec::new();
        for pairing in &self.pairings {
            let parties = [Some(&pairing.follower), Some(&pairing.leader), pairing.bridge.as_ref()];
            if !parties.contains(&Some(&self.me)) {
                return Err(TransportError::NotAParty {
                    me: self.me.clone(),
                    follower: pairing.follower.clone(),
                });
            }
            flows.extend(pairing.flows(keys)?);
        }
        Ok(flows)
    }
}

/// Largest message a link reassembles: just above the largest legitimate one, a LiDAR cloud of
/// at most 1.7 MB (the robot port's limit). Zenoh's default of 1 GiB would let any peer make a
/// node buffer a gigabyte before a subscriber's size check sees it.
pub const MAX_MESSAGE_BYTES: usize = 2 * 1024 * 1024;

/// Whether `host` (from `HOST:PORT`) is a loopback address.
fn is_loopback(host: &str) -> bool {
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Splits `proto/HOST:PORT` into the protocol and the host. Zenoh's `#…` configuration suffix is
/// refused: it could override the TLS settings this module sets.
fn parse_endpoint(endpoint: &str) -> Result<(&str, &str), TransportError> {
    let bad = || TransportError::Endpoint(endpoint.to_owned());
    let (protocol, address) = endpoint.split_once('/').ok_or_else(bad)?;
    if address.contains('#') {
        return Err(TransportError::EndpointSuffix(endpoint.to_owned()));
    }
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
        set("transport/link/rx/max_message_size", MAX_MESSAGE_BYTES.to_string())?;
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
        match (&self.access, &self.tls) {
            (None, None) => {}
            (None, Some(_)) => return Err(TransportError::TlsWithoutAccess),
            (Some(access), None) => {
                return Err(TransportError::AccessWithoutTls(access.me.clone()));
            }
            (Some(access), Some(_)) => {
                let keys = TeamKeys::new(&self.team)?;
                set("access_control", access_control(&grants(&access.me, &access.flows(&keys)?)))?;
                // The admin space holds Zenoh's counters, among them the refused messages; the
                // access control refuses every peer's queries, so only this node reads it.
                set("adminspace/enabled", "true".into())?;
                set("adminspace/permissions/read", "true".into())?;
                set("adminspace/permissions/write", "false".into())?;
            }
        }
        Ok(config)
    }
}

/// Which way a message crosses this node's edge, in Zenoh's access-control terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Direction {
    Ingress,
    Egress,
}

/// What kind of message a rule admits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Put,
    DeclareSubscriber,
}

/// The subject that matches every peer (under mutual TLS, every holder of a team certificate).
/// Not a valid node name (`*` is outside the names' alphabet), so no pairing can name it.
const ANY_TEAM_PEER: &str = "*";

/// One allow rule of a node: `peer` (a certificate name, or [`ANY_TEAM_PEER`]) may exchange
/// `kind` on `key` in `direction`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Grant {
    peer: String,
    direction: Direction,
    kind: Kind,
    key: String,
}

/// The allow rules of node `me` for the team's `flows` (module doc, the rule table). For a flow
/// from `me`: egress puts to its receiver, and ingress subscriptions from it (a publisher learns
/// whom to send to from them). For a flow to `me`: ingress puts from its sender, and egress
/// subscriptions to the sender and to every team peer. The latter is a decoy: a team peer that
/// may not put on the key still learns that `me` listens there, so its puts are sent, refused on
/// arrival and counted, instead of never leaving it unseen. It reveals key names, which are no
/// secret (every key is documented).
fn grants(me: &str, flows: &[Flow]) -> Vec<Grant> {
    let grant = |peer: &str, direction, kind, key: &str| Grant {
        peer: peer.to_owned(),
        direction,
        kind,
        key: key.to_owned(),
    };
    let mut grants = Vec::new();
    for flow in flows {
        if flow.from == me {
            grants.push(grant(&flow.to, Direction::Egress, Kind::Put, &flow.key));
            grants.push(grant(&flow.to, Direction::Ingress, Kind::DeclareSubscriber, &flow.key));
        }
        if flow.to == me {
            grants.push(grant(&flow.from, Direction::Ingress, Kind::Put, &flow.key));
            grants.push(grant(&flow.from, Direction::Egress, Kind::DeclareSubscriber, &flow.key));
            grants.push(grant(
                ANY_TEAM_PEER,
                Direction::Egress,
                Kind::DeclareSubscriber,
                &flow.key,
            ));
        }
    }
    grants.sort();
    grants.dedup();
    grants
}

/// Zenoh's access-control block for `grants`: deny by default, one subject per peer name (and
/// one that matches any peer), one rule per peer, direction and kind. Zenoh lets a message pass
/// when any subject the peer matches allows it, and under deny-by-default an allow rule admits a
/// key only if its key expression *includes* the message's: a put on `tandem/**`, or on
/// `tandem/T/*/cmd_vel`, is refused even from the paired leader, though it would intersect the
/// command key at a subscriber. Queries (the admin space among them), queryables, deletes and
/// liveliness are in no rule, so they are refused from and to everyone.
fn access_control(grants: &[Grant]) -> String {
    let mut peers: Vec<&str> = grants.iter().map(|g| g.peer.as_str()).collect();
    peers.dedup();
    let (mut rules, mut subjects, mut policies) = (Vec::new(), Vec::new(), Vec::new());
    for (p, peer) in peers.iter().enumerate() {
        let mut ids = Vec::new();
        let mine: Vec<&Grant> = grants.iter().filter(|g| g.peer == *peer).collect();
        for direction in [Direction::Ingress, Direction::Egress] {
            for kind in [Kind::Put, Kind::DeclareSubscriber] {
                let keys: Vec<String> = mine
                    .iter()
                    .filter(|g| g.direction == direction && g.kind == kind)
                    .map(|g| g.key.clone())
                    .collect();
                if keys.is_empty() {
                    continue;
                }
                let id = format!("r{p}_{}", ids.len());
                let flow = match direction {
                    Direction::Ingress => "ingress",
                    Direction::Egress => "egress",
                };
                let message = match kind {
                    Kind::Put => "put",
                    Kind::DeclareSubscriber => "declare_subscriber",
                };
                rules.push(format!(
                    r#"{{ id: "{id}", messages: ["{message}"], flows: ["{flow}"], permission: "allow", key_exprs: {} }}"#,
                    json_list(&keys)
                ));
                ids.push(id);
            }
        }
        let subject = format!("s{p}");
        subjects.push(if *peer == ANY_TEAM_PEER {
            format!(r#"{{ id: "{subject}" }}"#)
        } else {
            format!(r#"{{ id: "{subject}", cert_common_names: [{}] }}"#, json_string(peer))
        });
        policies.push(format!(r#"{{ rules: {}, subjects: ["{subject}"] }}"#, json_list(&ids)));
    }
    format!(
        "{{\n  enabled: true,\n  default_permission: \"deny\",\n  rules: [\n    {}\n  ],\n  subjects: [\n    {}\n  ],\n  policies: [\n    {}\n  ],\n}}",
        rules.join(",\n    "),
        subjects.join(",\n    "),
        policies.join(",\n    ")
    )
}

/// The `put`s and deletes Zenoh's access control dropped on ingress, from its OpenMetrics text: the sum of
/// the `count` lines of the received-and-dropped payload histogram with reason `access-control`.
fn rejected_puts(metrics: &str) -> u64 {
    metrics
        .lines()
        .filter_map(|line| {
            let (name, rest) = line.split_once('{')?;
            let (labels, value) = rest.rsplit_once('}')?;
            let counted = name == "zenoh_rx_network_message_dropped_payload_bytes_count"
                && labels.contains(r#"reason="access-control""#)
                && (labels.contains(r#"message="put""#) || labels.contains(r#"message="delete""#));
            counted.then(|| value.trim().parse::<f64>().ok()).flatten()
        })
        .map(|count| count as u64)
        .sum()
}

/// Puts and deletes from peers that the access control of [`TransportConfig::access`] refused
/// since the node opened: on any key, from any peer (the paired leader's wildcard puts too). Zenoh drops them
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
    /// Whether access control guards the node (and so counts what it refuses).
    access_control: bool,
}

impl Node {
    /// Opens a session with `config`.
    pub fn open(config: &TransportConfig) -> Result<Self, TransportError> {
        Self::open_adjusted(config, |_| {})
    }

    /// As [`Node::open`], with `config`'s Zenoh configuration changed by `adjust` first: for
    /// benches and tests that measure or attack a variant of the team's settings (the latency
    /// bench's baseline, the access control this module had before it denied by default).
    /// Programs use [`Node::open`].
    #[doc(hidden)]
    pub fn open_adjusted(
        config: &TransportConfig,
        adjust: impl FnOnce(&mut zenoh::Config),
    ) -> Result<Self, TransportError> {
        let keys = TeamKeys::new(&config.team)?;
        let mut zenoh_config = config.zenoh_config()?;
        adjust(&mut zenoh_config);
        let session = zenoh::open(zenoh_config).wait().map_err(zenoh_error)?;
        Ok(Self {
            session,
            keys,
            malformed: Arc::new(AtomicU64::new(0)),
            access_control: config.access.is_some(),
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

    /// A publisher of `M` on `robot`'s `topic` for a last message that must not be lost to
    /// congestion (the follower's damping command): priority RealTime, and congestion control
    /// Block, which waits for room in the link's queue instead of dropping. Zenoh closes a
    /// link that stays blocked (5 s by default), so a put never waits for ever.
    pub fn reliable_publisher<M: Message>(
        &self,
        robot: &str,
        topic: Topic,
    ) -> Result<Publisher<M>, TransportError> {
        let publisher = self
            .session
            .declare_publisher(self.keys.key(robot, topic)?)
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(zenoh_error)?;
        Ok(Publisher { publisher, writer: CdrWriter::new(), _message: PhantomData })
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
            access: None,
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

    fn pairing() -> Pairing {
        Pairing {
            follower: "follower".into(),
            leader: "leader".into(),
            bridge: Some("sim".into()),
            drives: Some("lead".into()),
        }
    }

    #[test]
    fn the_access_control_block_is_accepted_by_zenoh() {
        let access = Access { me: "follower".into(), pairings: vec![pairing()] };
        let mut c = config(&["tcp/127.0.0.1:7447"], &[]);
        c.access = Some(access.clone());
        let error = c.zenoh_config().unwrap_err();
        assert!(matches!(error, TransportError::AccessWithoutTls(_)), "{error}");
        // Zenoh only checks that the files exist when the link opens; any file will do here.
        let file = std::env::current_exe().unwrap();
        c.tls = Some(TlsFiles { ca: file.clone(), certificate: file.clone(), private_key: file });
        for me in ["follower", "leader", "sim"] {
            c.access = Some(Access { me: me.into(), ..access.clone() });
            c.zenoh_config().unwrap();
        }
        c.access = Some(Access { me: "intruder".into(), ..access });
        let error = c.zenoh_config().unwrap_err().to_string();
        assert!(error.contains("'intruder' is not a party"), "{error}");
        c.access = None;
        let error = c.zenoh_config().unwrap_err();
        assert!(matches!(error, TransportError::TlsWithoutAccess), "{error}");
    }

    /// A pairing whose names coincide would merge two roles' rules into one subject (a bridge
    /// named like the leader could command), and no name can be the subject of every peer.
    #[test]
    fn a_pairing_needs_three_distinct_valid_names() {
        let keys = TeamKeys::new("blue").unwrap();
        let bad = [
            Pairing { leader: "follower".into(), ..pairing() },
            Pairing { bridge: Some("leader".into()), ..pairing() },
            Pairing { bridge: Some("follower".into()), ..pairing() },
        ];
        for pairing in bad {
            let error = pairing.flows(&keys).unwrap_err();
            assert!(matches!(error, TransportError::PairingNames(_)), "{pairing:?}: {error}");
        }
        for name in [ANY_TEAM_PEER, "any_team_peer*"] {
            assert!(Pairing { leader: name.into(), ..pairing() }.flows(&keys).is_err(), "{name}");
        }
        assert!(Pairing { bridge: None, ..pairing() }.flows(&keys).is_ok());
    }

    #[test]
    fn endpoint_suffixes_are_refused() {
        for bad in ["tls/127.0.0.1:7447#enable_mtls=false", "tcp/127.0.0.1:7447#iface=lo"] {
            let error = config(&[bad], &[]).zenoh_config().unwrap_err();
            assert!(matches!(error, TransportError::EndpointSuffix(_)), "{bad}: {error}");
            assert!(error.to_string().contains(bad));
        }
    }

    /// Every stream yields exactly its four rules, two at each end, and nothing else is allowed.
    #[test]
    fn each_stream_is_allowed_at_both_ends_and_nothing_more() {
        let keys = TeamKeys::new("blue").unwrap();
        let flows = pairing().flows(&keys).unwrap();
        let names = ["follower", "leader", "sim"];
        for me in names {
            let mine = grants(me, &flows);
            for g in &mine {
                let put_in = g.direction == Direction::Ingress && g.kind == Kind::Put;
                let put_out = g.direction == Direction::Egress && g.kind == Kind::Put;
                let from = |f: &Flow| f.key == g.key && f.to == me;
                let to = |f: &Flow| f.key == g.key && f.from == me;
                let explained = match (g.direction, g.kind) {
                    _ if put_in => flows.iter().any(|f| from(f) && f.from == g.peer),
                    _ if put_out => flows.iter().any(|f| to(f) && f.to == g.peer),
                    (Direction::Ingress, Kind::DeclareSubscriber) => {
                        flows.iter().any(|f| to(f) && f.to == g.peer)
                    }
                    _ => flows
                        .iter()
                        .any(|f| from(f) && (f.from == g.peer || g.peer == ANY_TEAM_PEER)),
                };
                assert!(explained, "{me}: {g:?} is in no stream");
                assert!(!g.key.contains('*'), "{me}: a wildcard allow rule {g:?}");
            }
            for f in flows.iter().filter(|f| f.to == me || f.from == me) {
                let has = |peer: &str, direction, kind| {
                    mine.iter().any(|g| {
                        g.peer == peer
                            && g.direction == direction
                            && g.kind == kind
                            && g.key == f.key
                    })
                };
                if f.to == me {
                    assert!(has(&f.from, Direction::Ingress, Kind::Put), "{me}: {f:?}");
                    assert!(
                        has(&f.from, Direction::Egress, Kind::DeclareSubscriber),
                        "{me}: {f:?}"
                    );
                } else {
                    assert!(has(&f.to, Direction::Egress, Kind::Put), "{me}: {f:?}");
                    assert!(has(&f.to, Direction::Ingress, Kind::DeclareSubscriber), "{me}: {f:?}");
                }
            }
            // No peer but the stream's sender may put to this node.
            assert!(mine.iter().all(|g| !(g.peer == ANY_TEAM_PEER && g.kind == Kind::Put)));
        }
        // Only the leader commands the follower; only the bridge feeds its sensors and clock.
        let senders = |suffix: &str| -> Vec<&str> {
            flows.iter().filter(|f| f.key.ends_with(suffix)).map(|f| f.from.as_str()).collect()
        };
        assert_eq!(senders("/follower/cmd_vel"), ["leader"]);
        assert_eq!(senders("/follower/heartbeat"), ["leader", "leader"]);
        assert_eq!(senders("/robot/joint_states"), ["sim"]);
        assert_eq!(senders("/clock"), ["sim"]);
        assert_eq!(senders("/robot/joint_command"), ["follower"]);
        assert_eq!(senders("/lead/robot/vendor_cmd_vel"), ["leader"]);
        assert_eq!(senders("/leader/pose"), ["leader"]);
    }

    /// The leader's pose goes to its follower, on the leader's own key, and only the leader may
    /// put it: the follower takes it from no other peer, and no other node may send it.
    #[test]
    fn only_the_leader_puts_its_pose_and_only_to_its_follower() {
        let keys = TeamKeys::new("blue").unwrap();
        for pairing in [pairing(), Pairing { bridge: None, drives: None, ..pairing() }] {
            let flows = pairing.flows(&keys).unwrap();
            let key = "tandem/blue/leader/pose";
            let pose: Vec<&Flow> = flows.iter().filter(|f| f.key == key).collect();
            assert_eq!(pose.len(), 1, "{pairing:?}");
            assert_eq!((pose[0].from.as_str(), pose[0].to.as_str()), ("leader", "follower"));
            let puts = |me: &str, direction| -> Vec<String> {
                grants(me, &flows)
                    .into_iter()
                    .filter(|g| g.key == key && g.kind == Kind::Put && g.direction == direction)
                    .map(|g| g.peer)
                    .collect()
            };
            assert_eq!(puts("follower", Direction::Ingress), ["leader"]);
            assert_eq!(puts("leader", Direction::Egress), ["follower"]);
            assert!(
                puts("sim", Direction::Egress).is_empty()
                    && puts("sim", Direction::Ingress).is_empty()
            );
            assert!(puts("follower", Direction::Egress).is_empty());
        }
    }
}
