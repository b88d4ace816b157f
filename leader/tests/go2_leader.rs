//! `run --go2`: the leader walks its own Go2 through the sport service, against a fake robot
//! over real DDS on loopback (each test a DDS domain of its own, which no other test uses) and
//! a follower stand-in over Zenoh. The fake answers the motion switcher (no mode active until
//! SelectMode) and the sport service's calls, records every request, and publishes a known
//! `rt/sportmodestate`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tandem_leader::go2::{Go2Error, Go2Options, VendorGo2};
use tandem_leader::run::{LeaderRobot, RunOptions, RunReport, run};
use tandem_leader::script::CommandScript;
use tandem_shared::dds::{DdsConfig, Participant, Reader, Writer};
use tandem_shared::go2;
use tandem_shared::keys::Topic;
use tandem_shared::msg::geometry_msgs::TwistStamped;
use tandem_shared::msg::nav_msgs::Odometry;
use tandem_shared::msg::tandem_msgs::Heartbeat;
use tandem_shared::msg::unitree_api::{Request, Response, ResponseHeader, ResponseStatus};
use tandem_shared::msg::unitree_go::SportModeState;
use tandem_shared::transport::{Node, TransportConfig};

/// The robot's state: yawed 90° left (world +y is the base's +x), walking along world +y.
fn known_state() -> SportModeState {
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let mut state = SportModeState::default();
    state.imu_state.quaternion = [h, 0.0, 0.0, h];
    state.position = [1.5, -0.5, 0.3];
    state.velocity = [0.0, 0.4, 0.0];
    state.yaw_speed = 0.1;
    state
}

/// What the fake robot was asked.
#[derive(Default)]
struct Asked {
    switcher: Vec<Request>,
    sport: Vec<Request>,
}

/// A Go2 without a body: its services on one thread, recording.
struct FakeGo2 {
    asked: Arc<Mutex<Asked>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    // Last: the thread's readers and writers go first.
    _participant: Participant,
}

fn answer(request: &Request, data: String) -> Response {
    Response {
        header: ResponseHeader {
            identity: request.header.identity,
            status: ResponseStatus { code: 0 },
        },
        data,
        binary: Vec::new(),
    }
}

impl FakeGo2 {
    fn serve(domain: u16) -> Self {
        let participant =
            Participant::new(&DdsConfig { domain, interface: Some("lo".into()) }).unwrap();
        let request = |service| -> Reader<Request> {
            participant.reader(&go2::request_topic(service)).unwrap()
        };
        let response = |service| -> Writer<Response> {
            participant.writer(&go2::response_topic(service)).unwrap()
        };
        let (mut switcher_in, mut switcher_out) =
            (request(go2::MOTION_SWITCHER_SERVICE), response(go2::MOTION_SWITCHER_SERVICE));
        let (mut sport_in, mut sport_out) =
            (request(go2::SPORT_SERVICE), response(go2::SPORT_SERVICE));
        let mut states: Writer<SportModeState> =
            participant.writer(go2::SPORT_MODE_STATE_TOPIC).unwrap();
        let asked = Arc::new(Mutex::new(Asked::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (a, s) = (Arc::clone(&asked), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("fake-go2".into())
            .spawn(move || {
                // Released, as a follower process leaves the robot.
                let mut mode = String::new();
                let mut last_state = Instant::now();
                while !s.load(Ordering::Acquire) {
                    while let Ok(Some(request)) = switcher_in.take() {
                        let data = match request.header.identity.api_id {
                            go2::MOTION_SWITCHER_CHECK_MODE => {
                                serde_json::json!({ "form": "0", "name": mode }).to_string()
                            }
                            go2::MOTION_SWITCHER_SELECT_MODE => {
                                let p: serde_json::Value =
                                    serde_json::from_str(&request.parameter).unwrap();
                                mode = p["name"].as_str().unwrap().to_owned();
                                String::new()
                            }
                            other => panic!("motion switcher API {other}"),
                        };
                        // Recorded before the answer, which lets the caller go on.
                        a.lock().unwrap().switcher.push(request.clone());
                        switcher_out.write(&answer(&request, data)).unwrap();
                    }
                    while let Ok(Some(request)) = sport_in.take() {
                        a.lock().unwrap().sport.push(request.clone());
                        if !request.header.policy.noreply {
                            sport_out.write(&answer(&request, String::new())).unwrap();
                        }
                    }
                    if last_state.elapsed() >= Duration::from_millis(5) {
                        states.write(&known_state()).unwrap();
                        last_state = Instant::now();
                    }
                    std::thread::sleep(Duration::from_micros(500));
                }
            })
            .unwrap();
        Self { asked, stop, thread: Some(thread), _participant: participant }
    }
}

impl Drop for FakeGo2 {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// What the follower stand-in heard.
#[derive(Default)]
struct Heard {
    poses: Vec<Odometry>,
    commands: Vec<TwistStamped>,
    heartbeats: u64,
}

#[test]
fn the_leader_walks_its_go2_and_sends_the_follower_its_pose_and_standing_commands() {
    let robot = FakeGo2::serve(31);
    let port = free_port();
    let team = "go2-leader";
    let follower = Node::open(&TransportConfig {
        team: team.into(),
        listen: vec![format!("tcp/127.0.0.1:{port}")],
        connect: Vec::new(),
        tls: None,
        access: None,
    })
    .unwrap();
    let heard = Arc::new(Mutex::new(Heard::default()));
    let h = Arc::clone(&heard);
    let _poses = follower
        .subscribe::<Odometry, _>("leader", Topic::LeaderPose, 4096, move |pose| {
            h.lock().unwrap().poses.push(pose);
        })
        .unwrap();
    let h = Arc::clone(&heard);
    let _commands = follower
        .subscribe::<TwistStamped, _>("follower", Topic::CmdVel, 1024, move |command| {
            h.lock().unwrap().commands.push(command);
        })
        .unwrap();
    let h = Arc::clone(&heard);
    let _heartbeats = follower
        .subscribe::<Heartbeat, _>("follower", Topic::Heartbeat, 1024, move |_| {
            h.lock().unwrap().heartbeats += 1;
        })
        .unwrap();

    let mut script = CommandScript::parse(
        "[[step]]\nat_s = 0.0\nvx_mps = 0.3\nvy_mps = -0.1\nyaw_rate_radps = 0.2\n",
        "test",
    )
    .unwrap();
    let recording =
        std::env::temp_dir().join(format!("tandem-go2-leader-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&recording);
    let options = RunOptions {
        follower: "follower".into(),
        name: "leader".into(),
        robot: Some(LeaderRobot::Go2(Go2Options { interface: "lo".into(), domain: 31 })),
        transport: TransportConfig {
            team: team.into(),
            listen: Vec::new(),
            connect: vec![format!("tcp/127.0.0.1:{port}")],
            tls: None,
            access: None,
        },
        sim_clock: false,
        heartbeat_hz: 20.0,
        command_hz: 50.0,
        duration_s: Some(1.5),
        status_line: false,
        record: Some(recording.clone()),
        live: None,
    };
    let report = run(&mut script, &options, &AtomicBool::new(false)).unwrap();
    assert!(report.commands >= 50, "{report:?}");
    check_recording(&recording, &report);

    // Released at first: SelectMode normal, then CheckMode until it is active.
    let asked = std::mem::take(&mut *robot.asked.lock().unwrap());
    let apis: Vec<i64> = asked.switcher.iter().map(|r| r.header.identity.api_id).collect();
    let select = apis.iter().position(|&api| api == go2::MOTION_SWITCHER_SELECT_MODE);
    let select = select.unwrap_or_else(|| panic!("no SelectMode in {apis:?}"));
    assert_eq!(apis[0], go2::MOTION_SWITCHER_CHECK_MODE, "{apis:?}");
    assert_eq!(apis.last(), Some(&go2::MOTION_SWITCHER_CHECK_MODE), "{apis:?}");
    let parameter: serde_json::Value =
        serde_json::from_str(&asked.switcher[select].parameter).unwrap();
    assert_eq!(parameter, serde_json::json!({ "name": "normal" }));

    // Moves with the script's command, asking no answer, then StopMove at the end.
    let moves: Vec<&Request> =
        asked.sport.iter().filter(|r| r.header.identity.api_id == go2::SPORT_MOVE).collect();
    assert!(moves.len() >= 25, "{} Moves of {} commands", moves.len(), report.commands);
    for request in &moves {
        assert!(request.header.policy.noreply);
        let parameter: serde_json::Value = serde_json::from_str(&request.parameter).unwrap();
        assert_eq!(parameter, serde_json::json!({ "x": 0.3, "y": -0.1, "z": 0.2 }));
    }
    let mut ids: Vec<i64> = asked.sport.iter().map(|r| r.header.identity.id).collect();
    ids.dedup();
    let last = asked.sport.last().unwrap();
    assert_eq!(last.header.identity.api_id, go2::SPORT_STOP_MOVE);
    assert!(!last.header.policy.noreply);
    // Each request a fresh identity (a call unanswered at first is written again, same id).
    let unique: std::collections::HashSet<i64> = ids.iter().copied().collect();
    assert_eq!(unique.len(), ids.len(), "an identity used twice");

    // The follower: standing commands with heartbeats, and the Go2's pose.
    let heard = heard.lock().unwrap();
    assert!(heard.heartbeats > 0);
    assert!(!heard.commands.is_empty());
    for command in &heard.commands {
        let (linear, angular) = (command.twist.linear, command.twist.angular);
        assert_eq!([linear.x, linear.y, angular.z], [0.0; 3], "{command:?}");
    }
    eprintln!(
        "{} commands: {} Moves reached the robot; {} poses sent, {} heard",
        report.commands,
        moves.len(),
        report.poses,
        heard.poses.len()
    );
    assert!(!heard.poses.is_empty(), "no pose of {} sent", report.poses);
    let pose = heard.poses.last().unwrap();
    assert_eq!((pose.header.frame_id.as_str(), pose.child_frame_id.as_str()), ("odom", "base"));
    let p = pose.pose.pose.position;
    assert_eq!([p.x, p.y, p.z], [1.5, -0.5, 0.3].map(|c: f32| f64::from(c)));
    let o = pose.pose.pose.orientation;
    let h = std::f64::consts::FRAC_1_SQRT_2;
    for (got, want) in [o.w, o.x, o.y, o.z].into_iter().zip([h, 0.0, 0.0, h]) {
        assert!((got - want).abs() < 1e-6, "{o:?}");
    }
    // World +y is the base's +x.
    let v = pose.twist.twist.linear;
    for (got, want) in [v.x, v.y, v.z].into_iter().zip([0.4, 0.0, 0.0]) {
        assert!((got - want).abs() < 1e-6, "{v:?}");
    }
    assert_eq!(pose.twist.twist.angular.z, f64::from(0.1_f32));
    assert!(pose.header.stamp.to_seconds() <= report.time_s);
}

/// `run --go2 --record`: the Go2's commands and pose, as sent, beside the link's topics
/// (leader/tests/record.rs checks those).
fn check_recording(path: &std::path::Path, report: &RunReport) {
    use tandem_shared::msg::Message;
    let bytes = std::fs::read(path).unwrap();
    std::fs::remove_file(path).unwrap();
    let mut robot = Vec::new();
    let (mut poses, mut standing) = (Vec::new(), 0);
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message.channel.schema.as_ref().unwrap();
        assert_eq!(
            (schema.encoding.as_str(), message.channel.message_encoding.as_str()),
            ("ros2msg", "cdr")
        );
        match message.channel.topic.as_str() {
            "/leader/robot_cmd_vel" => robot.push(TwistStamped::from_cdr(&message.data).unwrap()),
            "/leader/pose" => {
                poses.push((message.log_time, Odometry::from_cdr(&message.data).unwrap()))
            }
            "/leader/cmd_vel_sent" => {
                let command = TwistStamped::from_cdr(&message.data).unwrap();
                assert_eq!(command.twist, Default::default(), "the follower stands");
                standing += 1;
            }
            _ => {}
        }
    }
    assert_eq!((robot.len() as u64, standing), (report.commands, report.commands));
    for command in &robot {
        let (linear, angular) = (command.twist.linear, command.twist.angular);
        assert_eq!([linear.x, linear.y, angular.z], [0.3, -0.1, 0.2]);
    }
    assert_eq!(poses.len() as u64, report.poses);
    assert!(!poses.is_empty());
    for (log_time, pose) in &poses {
        assert_eq!(pose.header.stamp.to_nanos(), *log_time as i64);
        let p = pose.pose.pose.position;
        assert_eq!([p.x, p.y, p.z], [1.5, -0.5, 0.3].map(|c: f32| f64::from(c)));
    }
    assert_eq!(report.recorded.map(|r| r.dropped), Some(0), "{report:?}");
}

#[test]
fn a_go2_that_does_not_answer_is_named() {
    let options = Go2Options { interface: "lo".into(), domain: 32 };
    let error = VendorGo2::open(&options).err().expect("no robot on domain 32");
    assert!(matches!(error, Go2Error::Call { .. }), "{error}");
    let message = error.to_string();
    for part in ["motion switcher CheckMode", "domain 32 via lo", "did not answer"] {
        assert!(message.contains(part), "{part} in {message}");
    }
}

/// The flags as the operator meets them: --go2 needs its interface and excludes --drive, the
/// Go2's options need --go2, and an interface that does not exist is bad input (exit 2).
#[test]
fn the_go2_flags_are_checked_and_a_missing_interface_is_named() {
    let script =
        std::env::temp_dir().join(format!("tandem-go2-leader-{}.toml", std::process::id()));
    std::fs::write(&script, "[[step]]\nat_s = 0.0\nvx_mps = 0.1\n").unwrap();
    let script = script.to_str().unwrap();
    let leader = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_tandem-leader"))
            .args(["run", "--script", script, "--quiet"])
            .args(args)
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap()
    };
    for (args, expected) in [
        (&["--go2"][..], "--iface <IFACE>"),
        (&["--iface", "lo"], "--go2"),
        (&["--go2-domain", "3"], "--go2"),
        (&["--go2", "--iface", "lo", "--drive", "lead"], "cannot be used with"),
        (&["--go2", "--iface", "no-such-if0"], "network interface 'no-such-if0' not found"),
    ] {
        let output = leader(args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: expected '{expected}' in: {stderr}");
    }
    let _ = std::fs::remove_file(script);
}
