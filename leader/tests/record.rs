//! `run --record`: the leader records its run to an MCAP file, against a follower stand-in over
//! Zenoh on loopback that echoes heartbeats and publishes a known status and telemetry (and, for
//! `--drive`, hears the driven robot's commands). The file is read back with the `mcap` crate:
//! every topic, its schema and encoding, and counts that match the run's report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tandem_leader::run::{LeaderRobot, RunError, RunOptions, RunReport, run};
use tandem_leader::script::CommandScript;
use tandem_shared::keys::Topic;
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{TwistStamped, Vector3, WrenchStamped};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::{FollowerStatus, Heartbeat};
use tandem_shared::recorder::RecorderError;
use tandem_shared::transport::{Node, Publisher, Subscription, TransportConfig};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A path in the temporary folder for this test, with nothing there.
fn scratch(name: &str) -> PathBuf {
    let path = std::env::temp_dir().join(format!("tandem-leader-{}-{name}", std::process::id()));
    let _ = std::fs::remove_file(&path);
    path
}

/// The status the stand-in publishes: recognisable fields.
fn known_status() -> FollowerStatus {
    FollowerStatus {
        header: Header::new(Time::from_seconds(1.25), ""),
        mode: FollowerStatus::MODE_FOLLOWING,
        leader_alive: true,
        heartbeats_received: 42,
        commands_accepted: 7,
        ..Default::default()
    }
}

const KNOWN_FORCE: Vector3 = Vector3 { x: 12.0, y: -3.0, z: 0.0 };
const KNOWN_VELOCITY: Vector3 = Vector3 { x: 0.4, y: 0.0, z: 0.0 };

/// A follower without a robot: echoes every heartbeat, publishes [`known_status`] and known
/// telemetry every 20 ms, and counts the commands the driven robot `lead` is sent.
struct StandIn {
    port: u16,
    team: String,
    robot_commands: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    _subscriptions: Vec<Subscription>,
    // Last: the subscriptions and the thread's publishers go first.
    _node: Arc<Node>,
}

impl StandIn {
    fn serve(team: &str) -> Self {
        let port = free_port();
        let node = Arc::new(
            Node::open(&TransportConfig {
                team: team.into(),
                listen: vec![format!("tcp/127.0.0.1:{port}")],
                connect: Vec::new(),
                tls: None,
                access: None,
            })
            .unwrap(),
        );
        let mut echo: Publisher<Heartbeat> =
            node.publisher("follower", Topic::HeartbeatEcho).unwrap();
        let echoes = node
            .subscribe::<Heartbeat, _>("follower", Topic::Heartbeat, 1024, move |beat| {
                echo.put(&beat).unwrap();
            })
            .unwrap();
        let robot_commands = Arc::new(AtomicU64::new(0));
        let counted = Arc::clone(&robot_commands);
        let robot = node
            .subscribe::<TwistStamped, _>("lead", Topic::VendorCmdVel, 1024, move |_| {
                counted.fetch_add(1, Ordering::Relaxed);
            })
            .unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let (s, n) = (Arc::clone(&stop), Arc::clone(&node));
        let thread = std::thread::Builder::new()
            .name("stand-in".into())
            .spawn(move || {
                let mut status: Publisher<FollowerStatus> =
                    n.publisher("follower", Topic::Status).unwrap();
                let mut wrench: Publisher<WrenchStamped> =
                    n.publisher("follower", Topic::EstimatedWrench).unwrap();
                let mut twist: Publisher<TwistStamped> =
                    n.publisher("follower", Topic::BaseTwist).unwrap();
                let mut w = WrenchStamped::default();
                w.wrench.force = KNOWN_FORCE;
                let mut t = TwistStamped::default();
                t.twist.linear = KNOWN_VELOCITY;
                while !s.load(Ordering::Relaxed) {
                    status.put(&known_status()).unwrap();
                    wrench.put(&w).unwrap();
                    twist.put(&t).unwrap();
                    std::thread::sleep(Duration::from_millis(20));
                }
            })
            .unwrap();
        Self {
            port,
            team: team.into(),
            robot_commands,
            stop,
            thread: Some(thread),
            _subscriptions: vec![echoes, robot],
            _node: node,
        }
    }

    /// The leader's side of the network.
    fn transport(&self) -> TransportConfig {
        TransportConfig {
            team: self.team.clone(),
            listen: Vec::new(),
            connect: vec![self.endpoint()],
            tls: None,
            access: None,
        }
    }

    fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }
}

impl Drop for StandIn {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The script every run follows: one command, held.
const SCRIPT: &str = "[[step]]\nat_s = 0.0\nvx_mps = 0.3\nvy_mps = -0.1\nyaw_rate_radps = 0.2\n";

fn options(stand_in: &StandIn, robot: Option<LeaderRobot>, record: &Path) -> RunOptions {
    RunOptions {
        follower: "follower".into(),
        name: "leader".into(),
        robot,
        transport: stand_in.transport(),
        sim_clock: false,
        heartbeat_hz: 20.0,
        command_hz: 50.0,
        duration_s: Some(1.5),
        status_line: false,
        record: Some(record.to_owned()),
        live: None,
    }
}

/// One message read back.
struct Read {
    log_time: u64,
    data: Vec<u8>,
}

/// A finished recording read back: every channel (with its schema's name and encoding and its
/// message encoding), the messages per topic, and the summary's message count.
struct Recording {
    /// Topic → (schema name, schema encoding, message encoding).
    channels: BTreeMap<String, (String, String, String)>,
    messages: BTreeMap<String, Vec<Read>>,
    summary_count: u64,
}

impl Recording {
    fn read(path: &Path) -> Self {
        let bytes = std::fs::read(path).unwrap();
        // A finished file has its summary: every channel, registered or not, and the count.
        let summary = mcap::Summary::read(&bytes).unwrap().expect("the recording's summary");
        let mut channels = BTreeMap::new();
        for channel in summary.channels.values() {
            let schema = channel.schema.as_ref().expect("a schema");
            let described =
                (schema.name.clone(), schema.encoding.clone(), channel.message_encoding.clone());
            assert!(channels.insert(channel.topic.clone(), described).is_none());
        }
        let mut messages: BTreeMap<String, Vec<Read>> = BTreeMap::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            assert_eq!(message.publish_time, message.log_time);
            messages
                .entry(message.channel.topic.clone())
                .or_default()
                .push(Read { log_time: message.log_time, data: message.data.into_owned() });
        }
        let summary_count = summary.stats.expect("statistics").message_count;
        Self { channels, messages, summary_count }
    }

    fn total(&self) -> u64 {
        self.messages.values().map(|m| m.len() as u64).sum()
    }

    /// The messages on `topic`, decoded, each with its log time [ns]; the topic must exist with
    /// `M`'s schema as rosbag2 writes it.
    fn decoded<M: Message>(&self, topic: &str) -> Vec<(u64, M)> {
        let expected = (M::TYPE.to_owned(), "ros2msg".to_owned(), "cdr".to_owned());
        assert_eq!(self.channels.get(topic), Some(&expected), "{topic}: {:?}", self.channels);
        self.messages
            .get(topic)
            .map(|m| m.iter().map(|r| (r.log_time, M::from_cdr(&r.data).unwrap())).collect())
            .unwrap_or_default()
    }
}

/// Checks what every recorded run holds (the link's topics), with `sent_vx` the forward speed
/// of every command sent to the follower.
fn check_link_topics(recording: &Recording, report: &RunReport, sent_vx: f64) {
    assert!(report.commands >= 50 && report.heartbeats >= 20, "{report:?}");
    let recorded = report.recorded.expect("the report's recording");
    assert_eq!(recorded.dropped, 0, "{report:?}");
    assert_eq!(recorded.messages, recording.total(), "the report counts the file's messages");
    assert_eq!(recording.summary_count, recording.total());
    let end_ns = (report.time_s * 1e9) as u64 + 1;

    // Every command sent, logged at its own stamp, in order.
    let sent = recording.decoded::<TwistStamped>("/leader/cmd_vel_sent");
    assert_eq!(sent.len() as u64, report.commands);
    for pair in sent.windows(2) {
        assert!(pair[0].0 < pair[1].0, "commands in order");
    }
    for (log_time, command) in &sent {
        assert_eq!(command.header.stamp.to_nanos(), *log_time as i64);
        assert!(*log_time <= end_ns);
        assert_eq!(command.header.frame_id, "base");
        assert_eq!(command.twist.linear.x, sent_vx, "{command:?}");
    }

    // Every heartbeat sent: the sequence from 0, one session, the round trip once known.
    let beats = recording.decoded::<Heartbeat>("/leader/heartbeat");
    assert_eq!(beats.len() as u64, report.heartbeats);
    for (i, (log_time, beat)) in beats.iter().enumerate() {
        assert_eq!(beat.sequence, i as u64);
        assert_eq!(beat.session, beats[0].1.session);
        assert_eq!(beat.header.stamp.to_nanos(), *log_time as i64);
    }
    let last = &beats.last().unwrap().1;
    assert!(last.round_trip_s >= 0.0 && last.round_trip_s < 0.5, "{last:?}");

    // The echoes of this run's heartbeats, logged when they came back.
    let echoes = recording.decoded::<Heartbeat>("/follower/heartbeat_echo");
    assert!(!echoes.is_empty());
    let counted = report.echoes as usize;
    assert!(
        echoes.len() >= counted && echoes.len() <= counted + 2,
        "{} of {counted}",
        echoes.len()
    );
    for (log_time, echo) in &echoes {
        let sent = beats.iter().find(|(_, b)| b.sequence == echo.sequence).expect("its heartbeat");
        assert_eq!(echo, &sent.1);
        assert!(*log_time >= sent.0 && *log_time <= end_ns, "{log_time} after {}", sent.0);
    }

    // What the follower published, as published, logged on the leader's clock.
    let statuses = recording.decoded::<FollowerStatus>("/follower/status");
    assert!(statuses.len() >= 10, "{} statuses", statuses.len());
    assert!(statuses.iter().all(|(t, s)| *s == known_status() && *t <= end_ns));
    let wrenches = recording.decoded::<WrenchStamped>("/follower/estimated_wrench");
    assert!(!wrenches.is_empty() && wrenches.iter().all(|(_, w)| w.wrench.force == KNOWN_FORCE));
    let twists = recording.decoded::<TwistStamped>("/follower/base_twist");
    assert!(!twists.is_empty() && twists.iter().all(|(_, t)| t.twist.linear == KNOWN_VELOCITY));
}

#[test]
fn a_recorded_run_holds_every_command_and_heartbeat_sent_and_what_the_follower_sent_back() {
    let stand_in = StandIn::serve("record-follower");
    let path = scratch("record-follower.mcap");
    let mut script = CommandScript::parse(SCRIPT, "test").unwrap();
    let report = run(&mut script, &options(&stand_in, None, &path), &AtomicBool::new(false));
    let report = report.unwrap();
    let recording = Recording::read(&path);
    check_link_topics(&recording, &report, 0.3);
    let command = &recording.decoded::<TwistStamped>("/leader/cmd_vel_sent")[0].1;
    assert_eq!((command.twist.linear.y, command.twist.angular.z), (-0.1, 0.2));
    // No leader robot, so none of its topics.
    let topics: Vec<&str> = recording.channels.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        [
            "/follower/base_twist",
            "/follower/estimated_wrench",
            "/follower/heartbeat_echo",
            "/follower/status",
            "/leader/cmd_vel_sent",
            "/leader/heartbeat",
        ]
    );
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_recorded_drive_holds_the_robots_commands_and_the_followers_standing_ones() {
    let stand_in = StandIn::serve("record-drive");
    let path = scratch("record-drive.mcap");
    let mut script = CommandScript::parse(SCRIPT, "test").unwrap();
    let robot = Some(LeaderRobot::Simulated("lead".into()));
    let report = run(&mut script, &options(&stand_in, robot, &path), &AtomicBool::new(false));
    let report = report.unwrap();
    let recording = Recording::read(&path);
    // The follower is sent standing commands.
    check_link_topics(&recording, &report, 0.0);
    let robot = recording.decoded::<TwistStamped>("/leader/robot_cmd_vel");
    assert_eq!(robot.len() as u64, report.commands);
    assert!(stand_in.robot_commands.load(Ordering::Relaxed) > 0, "the robot heard nothing");
    let sent = recording.decoded::<TwistStamped>("/leader/cmd_vel_sent");
    for ((log_time, command), (sent_at, _)) in robot.iter().zip(&sent) {
        assert_eq!(log_time, sent_at, "each robot command with the follower's standing one");
        let (linear, angular) = (command.twist.linear, command.twist.angular);
        assert_eq!([linear.x, linear.y, angular.z], [0.3, -0.1, 0.2]);
        assert_eq!(command.header.stamp.to_nanos(), *log_time as i64);
    }
    assert!(!recording.channels.contains_key("/leader/pose"), "a pose only with a Go2");
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_run_never_overwrites_a_file() {
    let stand_in = StandIn::serve("record-refused");
    let path = scratch("record-refused.mcap");
    std::fs::write(&path, "an earlier recording").unwrap();
    let mut script = CommandScript::parse(SCRIPT, "test").unwrap();
    let error = run(&mut script, &options(&stand_in, None, &path), &AtomicBool::new(false))
        .expect_err("the file exists");
    assert!(
        matches!(&error, RunError::Recorder(RecorderError::Create { source, .. })
            if source.kind() == std::io::ErrorKind::AlreadyExists),
        "{error:?}"
    );
    assert!(error.to_string().contains(&path.display().to_string()), "{error}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "an earlier recording");
    std::fs::remove_file(&path).unwrap();
}

/// The count before `label` in the exit line (`… 57 commands sent …`).
fn count_before(line: &str, label: &str) -> u64 {
    let (before, _) = line.split_once(label).unwrap_or_else(|| panic!("'{label}' in {line}"));
    before.rsplit(' ').next().unwrap().parse().unwrap()
}

/// The flag as the operator meets it: a run stopped by Ctrl-C leaves a finished file whose
/// message count the exit line gives, and a second run with the same path is refused at once
/// (exit 2), naming the file, which it leaves as it was.
#[test]
fn the_cli_records_until_ctrl_c_and_then_refuses_the_file() {
    let stand_in = StandIn::serve("record-cli");
    let path = scratch("record-cli.mcap");
    let script = scratch("record-cli.toml");
    // Never done before the test's Ctrl-C; the duration is a backstop.
    std::fs::write(&script, format!("{SCRIPT}[[step]]\nat_s = 60.0\nvx_mps = 0.3\n")).unwrap();
    let leader = || {
        let mut command = Command::new(env!("CARGO_BIN_EXE_tandem-leader"));
        command
            .args(["run", "--quiet", "--team", "record-cli", "--duration-s", "30"])
            .args(["--connect", &stand_in.endpoint()])
            .arg("--script")
            .arg(&script)
            .arg("--record")
            .arg(&path)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        command
    };
    let child = leader().spawn().unwrap();
    // The file is created after the signal handler is installed: then the run is under way.
    let start = Instant::now();
    while !path.exists() {
        assert!(start.elapsed() < Duration::from_secs(20), "no recording started");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_secs(1));
    let interrupted = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    assert!(interrupted.unwrap().success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "{stderr}");
    let line = stderr.lines().find(|l| l.starts_with("tandem-leader: done at")).expect(&stderr);
    let time_s: f64 =
        line["tandem-leader: done at ".len()..].split(' ').next().unwrap().parse().unwrap();
    assert!(time_s < 15.0, "Ctrl-C ended the run: {line}");
    let recorded = format!(" messages recorded to {} (0 dropped)", path.display());
    assert!(line.ends_with(&recorded), "{line}");

    let recording = Recording::read(&path);
    assert_eq!(count_before(line, &recorded), recording.total(), "{line}");
    let sent = recording.decoded::<TwistStamped>("/leader/cmd_vel_sent");
    assert_eq!(sent.len() as u64, count_before(line, " commands sent"), "{line}");
    assert!(sent.len() >= 20, "{line}");
    let beats = recording.decoded::<Heartbeat>("/leader/heartbeat");
    assert_eq!(beats.len() as u64, count_before(line, " heartbeats"), "{line}");
    assert!(!recording.decoded::<FollowerStatus>("/follower/status").is_empty());

    let before = std::fs::read(&path).unwrap();
    let output = leader().output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    let refused =
        format!("--record {}: the file exists; refusing to overwrite a recording", path.display());
    assert!(stderr.contains(&refused), "{stderr}");
    assert!(!stderr.contains("done at"), "{stderr}");
    assert_eq!(std::fs::read(&path).unwrap(), before, "the recording is untouched");
    let _ = (std::fs::remove_file(&path), std::fs::remove_file(&script));
}
