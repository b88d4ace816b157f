//! One-way latency of the leader's velocity command to the follower, over Zenoh on loopback,
//! encode and decode included.
//!
//! `cargo bench -p tandem-shared --features zenoh --bench latency`
//!
//! Two nodes in one process, set up as the real processes are: the follower listens on plain TCP
//! on loopback, the leader connects, both through [`TransportConfig`]; the command is a
//! `geometry_msgs/TwistStamped` on the follower's `cmd_vel` key, published with the command QoS
//! (RealTime, Drop, express) and received through [`Node::subscribe`] with the follower's size
//! limit. Being in one process, both ends read the same [`Instant`] clock, so the latency is
//! measured one way: from before the leader encodes to the moment the follower's callback holds
//! the decoded message (the callback stamps its arrival and hands it back through a bounded
//! channel, so the main thread's wake-up is not counted).
//!
//! Two measurements of each path:
//! - criterion's median, with commands back to back (the next one leaves when the previous one
//!   has arrived, so exactly one is in flight);
//! - p50 and p99 over 10,000 commands paced at 500 Hz (one every 2 ms, one in flight), which
//!   lets Zenoh's threads go idle between commands as they do in a real run; printed to stderr.
//!
//! And the paced measurement twice more with the follower in its own process (this executable,
//! run again with `TANDEM_LATENCY_FOLLOWER` set), as the real programs run: each process has its
//! own Zenoh runtime, so nothing is shared between the two ends but the kernel. The follower
//! process runs first with Zenoh's default runtime, the baseline, then with the runtime
//! `tandem-follower` sets ([`FOLLOWER_RUNTIME`], or `ZENOH_RUNTIME` when that is set). The leader stamps
//! each command with the wall clock, which both processes read, and the follower reports the
//! percentiles when the leader closes its stdin.
//!
//! And the in-process measurements over mutual TLS too, with the access control this project
//! had before it denied by default (the baseline, [`Rules::AllowByDefault`]) and with today's
//! ([`Rules::DenyByDefault`]), to show what the allow lists cost a command.
//!
//! Two references, measured the same ways in the same run, to read the Zenoh figures against:
//! - the same command encoded, sent as bytes through a `sync_channel` to another thread that
//!   decodes it: encoding, decoding and one thread hand-off, without the network;
//! - the same bytes, length-prefixed, over a plain TCP connection on loopback to a thread
//!   blocked in `read`: what any transport over TCP pays at least.

#![allow(missing_docs)]

#[allow(dead_code)]
#[path = "../tests/common/loopback.rs"]
mod loopback;

use criterion::{Criterion, criterion_group};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::time::{Duration, Instant};
use tandem_shared::cdr::CdrWriter;
use tandem_shared::keys::Topic;
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{Twist, TwistStamped, Vector3};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::transport::{
    FOLLOWER_RUNTIME, Node, Publisher, RUNTIME_ENV, Subscription, TransportConfig,
};

const ROBOT: &str = "follower";
/// The follower's limit on a command payload (its runtime's `MAX_LINK_BYTES`).
const MAX_LINK_BYTES: usize = 256;
/// How long a command may take before it counts as lost.
const LOST_AFTER: Duration = Duration::from_secs(1);
/// The paced sample: commands, and the interval between them (500 Hz).
const PACED_COMMANDS: usize = 10_000;
const PACED_PERIOD: Duration = Duration::from_millis(2);

/// An arrival: the command's stamp (which identifies it) and when it was decoded.
type Arrival = (Time, Instant);

/// A way of getting a command from the leader to the follower.
trait OneWay {
    /// Sends `command` stamped now and waits for it; the time from before its encoding to after
    /// its decoding, or `None` if it did not arrive within [`LOST_AFTER`].
    fn one_way(&mut self, command: &mut TwistStamped) -> Option<Duration>;
}

/// Stamps `command` with the time since `epoch` (the leader stamps on its own clock) and waits on
/// `arrivals` for that stamp, skipping stragglers from commands that were counted lost.
fn wait_for(
    arrivals: &Receiver<Arrival>,
    command: &TwistStamped,
    start: Instant,
) -> Option<Duration> {
    loop {
        match arrivals.recv_timeout(LOST_AFTER) {
            Ok((stamp, at)) if stamp == command.header.stamp => return Some(at - start),
            Ok(_) => {}
            Err(_) => return None,
        }
    }
}

fn stamp(epoch: Instant, now: Instant) -> Time {
    Time::from_nanos(i64::try_from(now.duration_since(epoch).as_nanos()).unwrap_or(i64::MAX))
}

/// The follower and leader nodes, the leader's command publisher and the follower's
/// subscription.
struct ZenohLink {
    epoch: Instant,
    publisher: Publisher<TwistStamped>,
    arrivals: Receiver<Arrival>,
    _subscription: Subscription,
    follower: Node,
    leader: Node,
}

/// The bench's nodes: plain TCP on loopback, listening (the follower) or dialling (the leader).
fn config(listen: Vec<String>, connect: Vec<String>) -> TransportConfig {
    TransportConfig { team: "bench".into(), listen, connect, tls: None, access: None }
}

fn wait_connected(node: &Node) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while node.peer_count() == 0 {
        assert!(Instant::now() < deadline, "the peers never connected");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The access control of a measurement over mutual TLS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rules {
    /// The rules before default-deny, kept here as the baseline: the follower allowed everything
    /// but puts on its two command keys from any peer other than the leader; the leader had none.
    AllowByDefault,
    /// The transport's own: deny by default, each node allowing its pairing's streams.
    DenyByDefault,
}

/// The access-control block the follower had under [`Rules::AllowByDefault`].
const ALLOW_BY_DEFAULT: &str = r#"{
  enabled: true,
  default_permission: "allow",
  rules: [
    { id: "commands_in", messages: ["put", "delete"], flows: ["ingress"], permission: "deny", key_exprs: ["tandem/bench/follower/cmd_vel", "tandem/bench/follower/heartbeat"] },
    { id: "commands_from_leader", messages: ["put", "delete"], flows: ["ingress"], permission: "allow", key_exprs: ["tandem/bench/follower/cmd_vel", "tandem/bench/follower/heartbeat"] },
    { id: "admin_space", messages: ["query"], flows: ["ingress"], permission: "deny", key_exprs: ["@/**"] },
  ],
  subjects: [ { id: "anyone" }, { id: "leader", cert_common_names: ["leader"] } ],
  policies: [
    { rules: ["commands_in", "admin_space"], subjects: ["anyone"] },
    { rules: ["commands_from_leader", "admin_space"], subjects: ["leader"] },
  ],
}"#;

/// The follower (listening) and leader (dialling) nodes over mutual TLS with `rules`, their
/// certificates made for the bench in a temporary folder.
fn tls_nodes(rules: Rules) -> (Node, Node) {
    use tandem_shared::transport::{Access, Pairing};
    let dir = std::env::temp_dir().join(format!("tandem-bench-pki-{}", std::process::id()));
    if !dir.join("ca.pem").exists() {
        tandem_shared::pki::init(&dir, "bench").expect("a bench CA");
    }
    let endpoint = format!("tls/127.0.0.1:{}", loopback::free_port());
    let node = |me: &str, listen: Vec<String>, connect: Vec<String>| {
        let transport = TransportConfig {
            team: "bench".into(),
            listen,
            connect,
            tls: Some(tandem_shared::pki::issue(&dir, me, &[]).expect("a certificate")),
            access: Some(Access {
                me: me.into(),
                pairings: vec![Pairing {
                    follower: ROBOT.into(),
                    leader: "leader".into(),
                    bridge: None,
                    drives: None,
                }],
            }),
        };
        Node::open_adjusted(&transport, |config| {
            if rules == Rules::AllowByDefault {
                let block = if me == ROBOT { ALLOW_BY_DEFAULT } else { "{ enabled: false }" };
                config.insert_json5("access_control", block).expect("the old rules");
            }
        })
        .expect("a node")
    };
    let follower = node(ROBOT, vec![endpoint.clone()], vec![]);
    let leader = node("leader", vec![], vec![endpoint]);
    (follower, leader)
}

impl ZenohLink {
    fn open() -> Self {
        let endpoint = format!("tcp/127.0.0.1:{}", loopback::free_port());
        let follower = Node::open(&config(vec![endpoint.clone()], vec![])).expect("follower");
        let leader = Node::open(&config(vec![], vec![endpoint])).expect("leader");
        Self::between(follower, leader)
    }

    fn over_tls(rules: Rules) -> Self {
        let (follower, leader) = tls_nodes(rules);
        Self::between(follower, leader)
    }

    fn between(follower: Node, leader: Node) -> Self {
        wait_connected(&follower);
        wait_connected(&leader);
        let deadline = Instant::now() + Duration::from_secs(10);
        let (arrived, arrivals) = sync_channel::<Arrival>(64);
        let subscription = follower
            .subscribe::<TwistStamped, _>(ROBOT, Topic::CmdVel, MAX_LINK_BYTES, move |command| {
                let at = Instant::now();
                // Full only if the bench stopped reading; then the arrival is not wanted.
                let _ = arrived.try_send((command.header.stamp, at));
            })
            .expect("subscribe");
        let publisher = leader.publisher(ROBOT, Topic::CmdVel).expect("publisher");
        let mut link = Self {
            epoch: Instant::now(),
            publisher,
            arrivals,
            _subscription: subscription,
            follower,
            leader,
        };
        // The subscription takes a moment to reach the leader: send until one arrives.
        let mut command = command();
        while link.one_way(&mut command).is_none() {
            assert!(Instant::now() < deadline, "no command arrived");
        }
        link
    }
}

impl OneWay for ZenohLink {
    fn one_way(&mut self, command: &mut TwistStamped) -> Option<Duration> {
        let start = Instant::now();
        command.header.stamp = stamp(self.epoch, start);
        self.publisher.put(command).expect("put");
        wait_for(&self.arrivals, command, start)
    }
}

/// The reference: the encoded command through a bounded channel to a thread that decodes it.
struct ThreadLink {
    epoch: Instant,
    writer: CdrWriter,
    to_follower: SyncSender<Vec<u8>>,
    arrivals: Receiver<Arrival>,
}

impl ThreadLink {
    fn open() -> Self {
        let (to_follower, payloads) = sync_channel::<Vec<u8>>(64);
        let (arrived, arrivals) = sync_channel::<Arrival>(64);
        std::thread::Builder::new()
            .name("reference-follower".into())
            .spawn(move || {
                // Ends when the bench drops its sender.
                for payload in payloads {
                    if let Ok(command) = TwistStamped::from_cdr(&payload) {
                        let at = Instant::now();
                        let _ = arrived.try_send((command.header.stamp, at));
                    }
                }
            })
            .expect("spawn the reference follower");
        Self { epoch: Instant::now(), writer: CdrWriter::new(), to_follower, arrivals }
    }
}

impl OneWay for ThreadLink {
    fn one_way(&mut self, command: &mut TwistStamped) -> Option<Duration> {
        let start = Instant::now();
        command.header.stamp = stamp(self.epoch, start);
        self.writer.clear();
        command.write(&mut self.writer);
        // A fresh buffer per command, as a network stack copies the payload into its own.
        self.to_follower.send(self.writer.as_bytes().to_vec()).expect("reference follower");
        wait_for(&self.arrivals, command, start)
    }
}

/// The second reference: the encoded command, length-prefixed, over a plain TCP connection on
/// loopback (`TCP_NODELAY`) to a thread blocked in `read`, which decodes it. What any transport
/// over TCP pays at least: the kernel's loopback and one wake-up of the receiving thread.
struct TcpLink {
    epoch: Instant,
    writer: CdrWriter,
    frame: Vec<u8>,
    stream: std::net::TcpStream,
    arrivals: Receiver<Arrival>,
}

impl TcpLink {
    fn open() -> Self {
        use std::io::Read;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let address = listener.local_addr().expect("address");
        let (arrived, arrivals) = sync_channel::<Arrival>(64);
        std::thread::Builder::new()
            .name("tcp-follower".into())
            .spawn(move || {
                let Ok((mut stream, _)) = listener.accept() else { return };
                let mut length = [0u8; 4];
                let mut payload = vec![0u8; 1024];
                // Ends when the bench closes its end.
                while stream.read_exact(&mut length).is_ok() {
                    let n = u32::from_le_bytes(length) as usize;
                    if n > payload.len() || stream.read_exact(&mut payload[..n]).is_err() {
                        return;
                    }
                    if let Ok(command) = TwistStamped::from_cdr(&payload[..n]) {
                        let at = Instant::now();
                        let _ = arrived.try_send((command.header.stamp, at));
                    }
                }
            })
            .expect("spawn the tcp follower");
        let stream = std::net::TcpStream::connect(address).expect("connect");
        stream.set_nodelay(true).expect("nodelay");
        Self {
            epoch: Instant::now(),
            writer: CdrWriter::new(),
            frame: Vec::new(),
            stream,
            arrivals,
        }
    }
}

impl OneWay for TcpLink {
    fn one_way(&mut self, command: &mut TwistStamped) -> Option<Duration> {
        use std::io::Write;
        let start = Instant::now();
        command.header.stamp = stamp(self.epoch, start);
        self.writer.clear();
        command.write(&mut self.writer);
        let bytes = self.writer.as_bytes();
        self.frame.clear();
        self.frame.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
        self.frame.extend_from_slice(bytes);
        self.stream.write_all(&self.frame).expect("tcp follower");
        wait_for(&self.arrivals, command, start)
    }
}

fn command() -> TwistStamped {
    TwistStamped {
        header: Header::new(Time::default(), "base"),
        twist: Twist {
            linear: Vector3 { x: 0.5, y: -0.1, z: 0.0 },
            angular: Vector3 { x: 0.0, y: 0.0, z: 0.3 },
        },
    }
}

/// Back to back, retrying lost commands (counted in `lost`); the sum of `iters` latencies.
fn back_to_back(link: &mut impl OneWay, iters: u64, lost: &mut u64) -> Duration {
    let mut command = command();
    let mut total = Duration::ZERO;
    for _ in 0..iters {
        total += loop {
            match link.one_way(&mut command) {
                Some(latency) => break latency,
                None => *lost += 1,
            }
        };
    }
    total
}

/// The nearest-rank percentile `p` (0..=100) of sorted `values`.
fn percentile(sorted: &[Duration], p: usize) -> Duration {
    let rank = (sorted.len() * p).div_ceil(100).max(1);
    sorted[rank - 1]
}

/// [`PACED_COMMANDS`] commands at [`PACED_PERIOD`]; prints and returns p50 and p99.
fn paced(name: &str, link: &mut impl OneWay) -> (Duration, Duration) {
    let mut command = command();
    let mut latencies = Vec::with_capacity(PACED_COMMANDS);
    let mut lost = 0usize;
    let start = Instant::now();
    for i in 0..PACED_COMMANDS as u32 {
        if let Some(wait) = (start + PACED_PERIOD * i).checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        match link.one_way(&mut command) {
            Some(latency) => latencies.push(latency),
            None => lost += 1,
        }
    }
    latencies.sort_unstable();
    let (p50, p99) = (percentile(&latencies, 50), percentile(&latencies, 99));
    eprintln!(
        "{name}: {} commands at {} Hz: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs, {lost} lost",
        latencies.len(),
        1.0 / PACED_PERIOD.as_secs_f64(),
        p50.as_secs_f64() * 1e6,
        p99.as_secs_f64() * 1e6,
        latencies.last().copied().unwrap_or_default().as_secs_f64() * 1e6,
    );
    (p50, p99)
}

/// Set in the environment of this bench's own executable to make it the follower process of the
/// two-process measurement; the value is the endpoint to listen on.
const FOLLOWER_PROCESS: &str = "TANDEM_LATENCY_FOLLOWER";
/// Warm-up commands (before the measured ones) carry this `linear.z`, and are not counted.
const WARM_UP_Z: f64 = 1.0;

/// Nanoseconds since the Unix epoch: the one clock two processes on a machine share.
fn wall_clock_nanos() -> i64 {
    let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH);
    since.map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// The follower process: listens on `endpoint`, takes each command's one-way latency from its
/// stamp (the leader's wall clock) to its decoding, and when its stdin closes prints
/// `count p50_ns p99_ns max_ns` of the measured commands.
fn follower_process(endpoint: &str) {
    use std::io::{Read, Write};
    let node = Node::open(&config(vec![endpoint.to_owned()], vec![])).expect("follower");
    let (arrived, arrivals) = sync_channel::<i64>(2 * PACED_COMMANDS);
    let _subscription = node
        .subscribe::<TwistStamped, _>(ROBOT, Topic::CmdVel, MAX_LINK_BYTES, move |command| {
            let now = wall_clock_nanos();
            if command.twist.linear.z != WARM_UP_Z {
                let _ = arrived.try_send(now - command.header.stamp.to_nanos());
            }
        })
        .expect("subscribe");
    println!("ready");
    let _ = std::io::stdout().flush();
    let _ = std::io::stdin().read_to_end(&mut Vec::new());
    let mut latencies: Vec<Duration> =
        arrivals.try_iter().map(|ns| Duration::from_nanos(ns.max(0) as u64)).collect();
    latencies.sort_unstable();
    match latencies.last() {
        None => println!("0 0 0 0"),
        Some(max) => println!(
            "{} {} {} {}",
            latencies.len(),
            percentile(&latencies, 50).as_nanos(),
            percentile(&latencies, 99).as_nanos(),
            max.as_nanos()
        ),
    }
}

/// [`PACED_COMMANDS`] commands at [`PACED_PERIOD`] from this process to a follower process (this
/// executable again): the leader and follower as separate processes, each with its own Zenoh
/// runtime, as they run; the follower's is `runtime` ([`RUNTIME_ENV`]), or Zenoh's default for
/// `None`. Prints and returns p50 and p99.
fn paced_across_processes(runtime: Option<&str>) -> (Duration, Duration) {
    use std::io::{BufRead, Write};
    use std::process::{Command, Stdio};
    let endpoint = format!("tcp/127.0.0.1:{}", loopback::free_port());
    let mut follower = Command::new(std::env::current_exe().expect("this executable"));
    match runtime {
        Some(runtime) => follower.env(RUNTIME_ENV, runtime),
        None => follower.env_remove(RUNTIME_ENV),
    };
    let mut child = follower
        .env(FOLLOWER_PROCESS, &endpoint)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn the follower process");
    let mut lines = std::io::BufReader::new(child.stdout.take().expect("stdout")).lines();
    assert_eq!(lines.next().and_then(Result::ok).as_deref(), Some("ready"));
    let leader = Node::open(&config(vec![], vec![endpoint])).expect("leader");
    wait_connected(&leader);
    let mut publisher = leader.publisher::<TwistStamped>(ROBOT, Topic::CmdVel).expect("publisher");
    let mut command = command();
    let mut send = |command: &mut TwistStamped, at: Instant| {
        if let Some(wait) = at.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        command.header.stamp = Time::from_nanos(wall_clock_nanos());
        publisher.put(command).expect("put");
    };
    // One second of warm-up: the follower's subscription reaches the leader in milliseconds.
    let warm_up = (Duration::from_secs(1).as_nanos() / PACED_PERIOD.as_nanos()) as u32;
    command.twist.linear.z = WARM_UP_Z;
    let start = Instant::now();
    for i in 0..warm_up {
        send(&mut command, start + PACED_PERIOD * i);
    }
    command.twist.linear.z = 0.0;
    for i in 0..PACED_COMMANDS as u32 {
        send(&mut command, start + PACED_PERIOD * (warm_up + i));
    }
    std::thread::sleep(Duration::from_millis(100));
    drop(child.stdin.take());
    let line = lines.next().and_then(Result::ok).expect("the follower's figures");
    let _ = child.wait();
    let figures: Vec<i64> = line.split(' ').map(|f| f.parse().expect("a figure")).collect();
    let [count, p50, p99, max] = figures[..] else { panic!("figures: {line}") };
    let ns = |n: i64| Duration::from_nanos(n.max(0) as u64);
    eprintln!(
        "zenoh, two processes, {} runtime: {count} commands at {} Hz: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs, {} lost",
        runtime.unwrap_or("default"),
        1.0 / PACED_PERIOD.as_secs_f64(),
        ns(p50).as_secs_f64() * 1e6,
        ns(p99).as_secs_f64() * 1e6,
        ns(max).as_secs_f64() * 1e6,
        PACED_COMMANDS as i64 - count,
    );
    let _ = std::io::stderr().flush();
    (ns(p50), ns(p99))
}

fn latency(c: &mut Criterion) {
    let mut zenoh = ZenohLink::open();
    let mut tls_old = ZenohLink::over_tls(Rules::AllowByDefault);
    let mut tls_new = ZenohLink::over_tls(Rules::DenyByDefault);
    let mut reference = ThreadLink::open();
    let mut tcp = TcpLink::open();
    let mut lost = 0;
    let mut group = c.benchmark_group("leader to follower, TwistStamped one way");
    group.bench_function("zenoh, tcp on loopback", |b| {
        b.iter_custom(|iters| back_to_back(&mut zenoh, iters, &mut lost))
    });
    group.bench_function("zenoh, mutual tls, allow-by-default rules (before)", |b| {
        b.iter_custom(|iters| back_to_back(&mut tls_old, iters, &mut lost))
    });
    group.bench_function("zenoh, mutual tls, deny-by-default rules", |b| {
        b.iter_custom(|iters| back_to_back(&mut tls_new, iters, &mut lost))
    });
    group.bench_function("sync_channel between threads (reference)", |b| {
        b.iter_custom(|iters| back_to_back(&mut reference, iters, &mut lost))
    });
    group.bench_function("plain tcp on loopback (reference)", |b| {
        b.iter_custom(|iters| back_to_back(&mut tcp, iters, &mut lost))
    });
    group.finish();
    if lost > 0 {
        eprintln!("{lost} commands lost and resent during the back-to-back runs");
    }

    // `cargo bench` passes --bench; `cargo test --benches` runs each bench once without it, and
    // should not spend 40 s on the paced sample.
    if std::env::args().any(|arg| arg == "--bench") {
        let (zenoh_p50, zenoh_p99) = paced("zenoh, tcp on loopback", &mut zenoh);
        let (default_p50, default_p99) = paced_across_processes(None);
        let follower_runtime = std::env::var(RUNTIME_ENV).ok();
        let (processes_p50, processes_p99) =
            paced_across_processes(Some(follower_runtime.as_deref().unwrap_or(FOLLOWER_RUNTIME)));
        // Alternately, twice, so that neither rule set always runs on a warmer or quieter
        // machine than the other.
        let micros = |a: Duration, b: Duration| (a.as_secs_f64() - b.as_secs_f64()) * 1e6;
        for _ in 0..2 {
            let (old_p50, old_p99) = paced("zenoh, mutual tls, allow-by-default", &mut tls_old);
            let (new_p50, new_p99) = paced("zenoh, mutual tls, deny-by-default", &mut tls_new);
            eprintln!(
                "mutual tls, deny-by-default minus allow-by-default: p50 {:+.1} µs, p99 {:+.1} µs",
                micros(new_p50, old_p50),
                micros(new_p99, old_p99),
            );
        }
        let (reference_p50, reference_p99) = paced("sync_channel (reference)", &mut reference);
        let (tcp_p50, tcp_p99) = paced("plain tcp (reference)", &mut tcp);
        let ratio = |a: Duration, b: Duration| a.as_secs_f64() / b.as_secs_f64();
        eprintln!(
            "zenoh / sync_channel: p50 {:.1}x, p99 {:.1}x; zenoh / plain tcp: p50 {:.1}x, p99 {:.1}x; \
             two processes / plain tcp: p50 {:.1}x, p99 {:.1}x; two processes, the follower's \
             runtime / the default: p50 {:.2}x, p99 {:.2}x",
            ratio(zenoh_p50, reference_p50),
            ratio(zenoh_p99, reference_p99),
            ratio(zenoh_p50, tcp_p50),
            ratio(zenoh_p99, tcp_p99),
            ratio(processes_p50, tcp_p50),
            ratio(processes_p99, tcp_p99),
            ratio(processes_p50, default_p50),
            ratio(processes_p99, default_p99),
        );
    }
    assert_eq!(zenoh.follower.malformed() + zenoh.leader.malformed(), 0, "a payload was refused");
}

criterion_group!(benches, latency);

fn main() {
    // The two-process measurement runs this executable again as its follower.
    if let Ok(endpoint) = std::env::var(FOLLOWER_PROCESS) {
        follower_process(&endpoint);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
