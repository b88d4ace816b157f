//! The team PKI and the transport's mutual TLS together, on loopback: certificates made by
//! `tandem_shared::pki` in a temporary directory carry the paired leader's commands to the
//! follower; a valid certificate of another name connects but its commands are refused by the
//! follower's access control; a certificate of another team's CA does not connect at all.

#![cfg(feature = "zenoh")]

#[path = "common/loopback.rs"]
mod loopback;

use loopback::{free_port, until_received};

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tandem_shared::keys::Topic;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{Twist, TwistStamped, Vector3};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::Heartbeat;
use tandem_shared::pki::{self, PkiError};
use tandem_shared::transport::{Access, Node, Pairing, TlsFiles, TransportConfig};

/// A fresh, empty directory for one test's certificates.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-pki-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Follower "f" paired with the leader certificate "leader" (no bridge), as `me`.
fn access(me: &str) -> Option<Access> {
    Some(Access {
        me: me.into(),
        pairings: vec![Pairing {
            follower: "f".into(),
            leader: "leader".into(),
            bridge: None,
            drives: None,
        }],
    })
}

/// Follower "f" listening on `endpoint`, obeying only the certificate named "leader".
fn follower(endpoint: &str, tls: TlsFiles) -> Node {
    Node::open(&TransportConfig {
        team: "test".into(),
        listen: vec![endpoint.to_owned()],
        connect: vec![],
        tls: Some(tls),
        access: access("f"),
    })
    .unwrap()
}

/// A node dialling `endpoint` with `tls`, configured as f's leader (an intruder's node believes
/// it is the leader too: only its certificate says otherwise).
fn dialler(endpoint: &str, tls: TlsFiles) -> Node {
    Node::open(&TransportConfig {
        team: "test".into(),
        listen: vec![],
        connect: vec![endpoint.to_owned()],
        tls: Some(tls),
        access: access("leader"),
    })
    .unwrap()
}

fn wait_connected(a: &Node, b: &Node) {
    wait_until_connected(|| a.peer_count() > 0 && b.peer_count() > 0);
}

fn wait_until_connected(connected: impl Fn() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !connected() {
        assert!(Instant::now() < deadline, "the peers never connected");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn heartbeat(sequence: u64) -> Heartbeat {
    Heartbeat {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "leader"),
        sequence,
        round_trip_s: -1.0,
        session: 1,
    }
}

fn cmd_vel(vx: f64) -> TwistStamped {
    TwistStamped {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "base_link"),
        twist: Twist {
            linear: Vector3 { x: vx, y: 0.0, z: 0.0 },
            angular: Vector3 { x: 0.0, y: 0.0, z: 0.0 },
        },
    }
}

/// The follower's subscriptions to its two command keys, reporting what arrives.
struct CommandSubscriptions {
    heartbeats: mpsc::Receiver<u64>,
    cmd_vel: mpsc::Receiver<f64>,
    _subscriptions: [tandem_shared::transport::Subscription; 2],
}

fn subscribe_commands(follower: &Node) -> CommandSubscriptions {
    let (heartbeat_tx, heartbeats) = mpsc::sync_channel(1024);
    let (cmd_vel_tx, cmd_vel) = mpsc::sync_channel(1024);
    let heartbeat = follower
        .subscribe::<Heartbeat, _>("f", Topic::Heartbeat, 256, move |m| {
            let _ = heartbeat_tx.try_send(m.sequence);
        })
        .unwrap();
    let twist = follower
        .subscribe::<TwistStamped, _>("f", Topic::CmdVel, 256, move |m| {
            let _ = cmd_vel_tx.try_send(m.twist.linear.x);
        })
        .unwrap();
    CommandSubscriptions { heartbeats, cmd_vel, _subscriptions: [heartbeat, twist] }
}

#[test]
fn the_paired_leaders_commands_arrive_over_mutual_tls() {
    let dir = temp_dir("leader");
    pki::init(&dir, "test").unwrap();
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let follower = follower(&endpoint, pki::issue(&dir, "f", &[]).unwrap());
    let leader = dialler(&endpoint, pki::issue(&dir, "leader", &[]).unwrap());
    wait_connected(&follower, &leader);

    let commands = subscribe_commands(&follower);
    let mut heartbeats = leader.publisher::<Heartbeat>("f", Topic::Heartbeat).unwrap();
    let mut twists = leader.publisher::<TwistStamped>("f", Topic::CmdVel).unwrap();
    assert_eq!(until_received(&commands.heartbeats, || heartbeats.put(&heartbeat(5)).unwrap()), 5);
    assert_eq!(until_received(&commands.cmd_vel, || twists.put(&cmd_vel(0.25)).unwrap()), 0.25);
    assert_eq!(follower.malformed(), 0);
    assert_eq!(follower.rejected_commands().count().unwrap(), 0);
    leader.close().unwrap();
    follower.close().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_valid_certificate_of_another_name_cannot_command() {
    let dir = temp_dir("intruder");
    pki::init(&dir, "test").unwrap();
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let follower = follower(&endpoint, pki::issue(&dir, "f", &[]).unwrap());
    let intruder = dialler(&endpoint, pki::issue(&dir, "intruder", &[]).unwrap());
    wait_connected(&follower, &intruder);

    let commands = subscribe_commands(&follower);
    let mut heartbeats = intruder.publisher::<Heartbeat>("f", Topic::Heartbeat).unwrap();
    let mut twists = intruder.publisher::<TwistStamped>("f", Topic::CmdVel).unwrap();
    let rejected = follower.rejected_commands();

    // The intruder's puts are routed once it knows the follower's subscriptions (which the
    // follower shows every team peer, so that what they send is refused and counted): the first
    // refusal says so.
    let deadline = Instant::now() + Duration::from_secs(10);
    while rejected.count().unwrap() == 0 {
        assert!(Instant::now() < deadline, "no command of the intruder's reached the follower");
        heartbeats.put(&heartbeat(1)).unwrap();
        twists.put(&cmd_vel(1.0)).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    // Until the probes still in flight are counted too.
    let mut before = rejected.count().unwrap();
    loop {
        std::thread::sleep(Duration::from_millis(200));
        let now = rejected.count().unwrap();
        if now == before {
            break;
        }
        before = now;
    }
    for _ in 0..50 {
        heartbeats.put(&heartbeat(2)).unwrap();
        twists.put(&cmd_vel(2.0)).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    // Zenoh's access control drops the commands on ingress, before any application code: the
    // follower's subscribers never see them, nor does its malformed counter. Zenoh counts them,
    // and the follower reads that count: the 100 commands of the 50 bursts, less any the
    // intruder's own congestion control dropped on a loaded machine (it drops, never waits).
    let deadline = Instant::now() + Duration::from_secs(5);
    while rejected.count().unwrap() < before + 100 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let count = rejected.count().unwrap();
    assert!((before + 80..=before + 100).contains(&count), "{count} rejected, {before} before");
    assert_eq!(commands.heartbeats.try_recv(), Err(mpsc::TryRecvError::Empty));
    assert_eq!(commands.cmd_vel.try_recv(), Err(mpsc::TryRecvError::Empty));
    assert_eq!(follower.malformed(), 0);
    // The count survives the intruder's going: it counts since the node opened.
    intruder.close().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(rejected.count().unwrap(), count);
    follower.close().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_certificate_of_another_ca_does_not_connect() {
    let team = temp_dir("team");
    let other = temp_dir("other-team");
    pki::init(&team, "test").unwrap();
    pki::init(&other, "test").unwrap();
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let follower = follower(&endpoint, pki::issue(&team, "f", &[]).unwrap());
    // Same name as the paired leader, same team name, but signed by another CA.
    let stranger = dialler(&endpoint, pki::issue(&other, "leader", &[]).unwrap());
    let deadline = Instant::now() + Duration::from_millis(2500);
    while Instant::now() < deadline {
        assert_eq!(follower.peer_count(), 0, "the follower accepted a foreign certificate");
        assert_eq!(stranger.peer_count(), 0, "the stranger accepted a foreign certificate");
        std::thread::sleep(Duration::from_millis(50));
    }
    stranger.close().unwrap();
    follower.close().unwrap();
    let _ = std::fs::remove_dir_all(&team);
    let _ = std::fs::remove_dir_all(&other);
}

#[test]
fn pki_refuses_what_it_cannot_do_safely() {
    let dir = temp_dir("errors");

    // Without a CA: the missing file is named.
    let error = pki::issue(&dir, "leader", &[]).unwrap_err();
    assert!(matches!(&error, PkiError::MissingCa(path) if path == &dir.join("ca.pem")), "{error}");
    assert!(error.to_string().contains("ca.pem"), "{error}");

    let ca = pki::init(&dir, "test").unwrap();
    assert_eq!(ca.certificate, dir.join("ca.pem"));
    assert_eq!(ca.private_key, dir.join("ca.key"));
    let ca_pem = std::fs::read(&ca.certificate).unwrap();

    // Twice: refused, naming the file, and the CA is untouched.
    let error = pki::init(&dir, "test").unwrap_err();
    assert!(matches!(&error, PkiError::CaExists(_)), "{error}");
    assert!(error.to_string().contains("ca.pem"), "{error}");
    assert_eq!(std::fs::read(&ca.certificate).unwrap(), ca_pem);
    // Also when only the key is left.
    let key_only = temp_dir("key-only");
    std::fs::copy(&ca.private_key, key_only.join("ca.key")).unwrap();
    let error = pki::init(&key_only, "test").unwrap_err();
    assert!(error.to_string().contains("ca.key"), "{error}");

    // Bad names and hosts: refused, nothing written.
    for bad in ["", "Leader", "../leader", "a/b", "ca", "x".repeat(65).as_str()] {
        assert!(pki::issue(&dir, bad, &[]).is_err(), "{bad:?}");
    }
    assert!(matches!(pki::init(&temp_dir("bad-team"), "Blue Team"), Err(PkiError::Name(_))));
    let error = pki::issue(&dir, "leader", &["bad host".into()]).unwrap_err();
    assert!(matches!(&error, PkiError::Host(h) if h == "bad host"), "{error}");

    // A key that is not the CA's is caught before it signs anything.
    std::fs::copy(dir.join("ca.key"), dir.join("ca.key.bak")).unwrap();
    pki::issue(&dir, "other", &[]).unwrap();
    std::fs::copy(dir.join("other.key"), dir.join("ca.key")).unwrap();
    let error = pki::issue(&dir, "leader", &[]).unwrap_err();
    assert!(matches!(&error, PkiError::BadCa { .. }), "{error}");
    std::fs::copy(dir.join("ca.key.bak"), dir.join("ca.key")).unwrap();

    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["ca.key", "ca.key.bak", "ca.pem", "other.key", "other.pem"]);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&key_only);
}

#[test]
fn issued_certificates_name_the_node_and_its_hosts() {
    let dir = temp_dir("contents");
    pki::init(&dir, "blue").unwrap();
    let hosts = vec!["192.168.12.1".to_owned(), "go2-f.local".to_owned()];
    let files = pki::issue(&dir, "f", &hosts).unwrap();
    assert_eq!(files.ca, dir.join("ca.pem"));
    assert_eq!(files.certificate, dir.join("f.pem"));
    assert_eq!(files.private_key, dir.join("f.key"));
    let key = std::fs::read_to_string(&files.private_key).unwrap();
    assert!(key.starts_with("-----BEGIN PRIVATE KEY-----"), "{key}");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = |p: &PathBuf| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&files.private_key), 0o600);
        assert_eq!(mode(&dir.join("ca.key")), 0o600);
    }
    // Re-issuing replaces the files with a new key.
    let again = pki::issue(&dir, "f", &[]).unwrap();
    assert_eq!(again, files);
    assert_ne!(std::fs::read_to_string(&files.private_key).unwrap(), key);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn no_peer_can_read_the_followers_admin_space() {
    use zenoh::Wait;
    let dir = temp_dir("admin");
    pki::init(&dir, "test").unwrap();
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let follower = follower(&endpoint, pki::issue(&dir, "f", &[]).unwrap());
    // Even the paired leader: the admin space holds the follower's counters and declarations,
    // which are its own business.
    let config = TransportConfig {
        team: "test".into(),
        listen: vec![],
        connect: vec![endpoint],
        tls: Some(pki::issue(&dir, "leader", &[]).unwrap()),
        access: access("leader"),
    };
    let leader = zenoh::open(config.zenoh_config().unwrap()).wait().unwrap();
    wait_until_connected(|| follower.peer_count() > 0);
    // The follower's own reading works, so the admin space is there to be refused.
    assert_eq!(follower.rejected_commands().count().unwrap(), 0);
    let replies = leader.get("@/**").timeout(Duration::from_millis(1500)).wait().unwrap();
    // The leader's session answers for itself; anything else came from the follower.
    let own = format!("@/{}/", leader.zid());
    let answered: Vec<String> = replies
        .iter()
        .filter_map(|r| r.result().ok().map(|s| s.key_expr().to_string()))
        .filter(|key| !key.starts_with(&own))
        .collect();
    assert!(answered.is_empty(), "the follower's admin space answered: {answered:?}");
    leader.close().wait().unwrap();
    follower.close().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
