//! The follower's side of the robot port over real Zenoh sessions on loopback, against a robot
//! in lock-step that repeats its sensors until they are answered: an answer lost because it
//! went out before the robot's command subscription had reached the follower is sent again,
//! and the controller still runs once per stamp.

#[allow(dead_code)]
#[path = "../../shared/tests/common/loopback.rs"]
mod loopback;

use std::sync::mpsc;
use std::time::{Duration, Instant};
use tandem_follower::port::{ImuReading, JointReadings};
use tandem_follower::process::robot::RobotPort;
use tandem_follower::process::robot_port::{self, RobotClient};
use tandem_shared::command::JointCommand;
use tandem_shared::keys::Topic;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::sensor_msgs::{Imu, JointState};
use tandem_shared::msg::tandem_msgs;
use tandem_shared::transport::{Node, Publisher, TransportConfig};

/// The robot's node listening and the follower's dialling it, connected.
fn robot_and_follower() -> (Node, Node) {
    let port = loopback::free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let open = |listen: Vec<String>, connect: Vec<String>| {
        Node::open(&TransportConfig {
            team: "port-test".into(),
            listen,
            connect,
            tls: None,
            access: None,
        })
        .unwrap()
    };
    let robot = open(vec![endpoint.clone()], vec![]);
    let follower = open(vec![], vec![endpoint]);
    let deadline = Instant::now() + Duration::from_secs(10);
    while robot.peer_count() == 0 || follower.peer_count() == 0 {
        assert!(Instant::now() < deadline, "the peers never connected");
        std::thread::sleep(Duration::from_millis(10));
    }
    (robot, follower)
}

/// The simulated robot's sensor publishers.
struct Robot {
    joints: Publisher<JointState>,
    imu: Publisher<Imu>,
}

impl Robot {
    fn new(node: &Node) -> Self {
        Self {
            joints: node.publisher("go2", Topic::JointStates).unwrap(),
            imu: node.publisher("go2", Topic::Imu).unwrap(),
        }
    }

    /// Sends the sensors of time `time_s` (standing still, level).
    fn send(&mut self, time_s: f64) {
        let joints = JointReadings { position: [0.1; 12], velocity: [0.0; 12], torque: [1.0; 12] };
        let imu = ImuReading {
            orientation: Default::default(),
            angular_velocity: Default::default(),
            specific_force: nalgebra::Vector3::new(0.0, 0.0, 9.81),
        };
        self.joints.put(&robot_port::joint_state(time_s, &joints)).unwrap();
        self.imu.put(&robot_port::imu(time_s, &imu)).unwrap();
    }
}

#[test]
fn a_lost_answer_is_sent_again_when_the_robot_repeats_its_sensors() {
    let (robot_node, follower_node) = robot_and_follower();
    let mut client = RobotClient::new(&follower_node, "go2").unwrap();
    let mut robot = Robot::new(&robot_node);
    first_sensors(&mut robot, &mut client, 0.5);
    // The answer goes out while the robot has no command subscription: it is lost.
    let answer = JointCommand { kd: [2.5; 12], effort: [0.25; 12], ..JointCommand::OFF };
    client.send(0.5, &answer).unwrap();

    // The robot subscribes, then repeats its sensors until it has an answer.
    let (sender, answers) = mpsc::sync_channel(64);
    let _subscription = robot_node
        .subscribe::<tandem_msgs::JointCommand, _>("go2", Topic::JointCommand, 2048, move |m| {
            let _ = sender.try_send(m);
        })
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let received = loop {
        robot.send(0.5);
        // The repeat is answered inside `next`, which has no new sensors to give.
        assert!(client.next(Duration::from_millis(20)).unwrap().is_none());
        if let Ok(received) = answers.try_recv() {
            break received;
        }
        assert!(Instant::now() < deadline, "the repeated sensors were never answered");
    };
    assert_eq!(received.header.stamp, Time::from_seconds(0.5));
    assert_eq!(robot_port::joint_command(&received), answer);
    assert!(client.stats().answers_repeated >= 1);

    // Older sensors are dropped; newer ones are new sensors for the controller.
    robot.send(0.4);
    assert!(client.next(Duration::from_millis(100)).unwrap().is_none());
    robot.send(0.502);
    let newer = client.next(Duration::from_secs(2)).unwrap().expect("the newer sensors");
    assert_eq!(newer.time_s, 0.502);
}

/// The first sensors, sent until the follower's subscriptions have reached the robot.
fn first_sensors(robot: &mut Robot, client: &mut RobotClient, time_s: f64) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        robot.send(time_s);
        if let Some(sensors) = client.next(Duration::from_millis(20)).unwrap() {
            assert_eq!(sensors.time_s, time_s);
            return;
        }
        assert!(Instant::now() < deadline, "no sensors reached the follower");
    }
}

#[test]
fn a_slow_control_thread_loses_no_sensors_to_repeats_or_a_full_queue() {
    let (robot_node, follower_node) = robot_and_follower();
    let mut client = RobotClient::new(&follower_node, "go2").unwrap();
    let mut robot = Robot::new(&robot_node);
    first_sensors(&mut robot, &mut client, 1.0);
    client.send(1.0, &JointCommand::OFF).unwrap();
    let settle = || std::thread::sleep(Duration::from_millis(200));

    // While the control thread is busy, the robot repeats its sensors many times, more than
    // the queue holds, then sends new ones: the repeats take one place, the new ones arrive.
    for _ in 0..10 {
        robot.send(1.0);
    }
    settle();
    robot.send(1.002);
    settle();
    let newer = client.next(Duration::from_secs(1)).unwrap().expect("the new sensors");
    assert_eq!(newer.time_s, 1.002);
    assert_eq!(client.stats().answers_repeated, 1);

    // A robot streaming faster than the thread takes them: what the full queue dropped is new
    // again when the robot sends it again.
    let stamps = [1.004, 1.006, 1.008, 1.010, 1.012, 1.014];
    for time_s in stamps {
        robot.send(time_s);
    }
    settle();
    let mut taken = vec![];
    while let Some(sensors) = client.next(Duration::from_millis(100)).unwrap() {
        taken.push(sensors.time_s);
    }
    assert!(taken.len() < stamps.len(), "the queue held them all: {taken:?}");
    assert_eq!(taken, stamps[..taken.len()]);
    let dropped = stamps[stamps.len() - 1];
    robot.send(dropped);
    let again = client.next(Duration::from_secs(1)).unwrap().expect("the dropped sensors");
    assert_eq!(again.time_s, dropped);
}

/// A time in whole microseconds, to compare stamps that went through nanoseconds.
fn micros(time_s: f64) -> i64 {
    (time_s * 1e6).round() as i64
}

/// Sensor sets stamped a leap ahead, or behind, the robot's clock are refused and counted, one
/// by one; only [`robot_port::CLOCK_CHANGE_AFTER`] in a row off the clock move the port to the
/// new clock (a restarted simulator). One forged set stamped far ahead would otherwise make every
/// honest one "older" and dropped.
#[test]
fn sensors_off_the_robots_clock_are_refused_until_a_new_clock_is_clear() {
    let (robot_node, follower_node) = robot_and_follower();
    let mut client = RobotClient::new(&follower_node, "go2").unwrap();
    let mut robot = Robot::new(&robot_node);
    first_sensors(&mut robot, &mut client, 10.0);
    let wait = Duration::from_millis(200);
    // A set a day ahead: refused; the honest next one is taken.
    robot.send(86_400.0);
    assert!(client.next(wait).unwrap().is_none());
    robot.send(10.002);
    assert_eq!(client.next(wait).unwrap().map(|s| micros(s.time_s)), Some(micros(10.002)));
    // A step back, fewer times than it takes to believe it: refused.
    let after = robot_port::CLOCK_CHANGE_AFTER;
    for i in 0..after - 1 {
        robot.send(0.002 * f64::from(i));
        assert!(client.next(wait).unwrap().is_none(), "set {i} of the old clock");
    }
    robot.send(10.004);
    assert_eq!(client.next(wait).unwrap().map(|s| micros(s.time_s)), Some(micros(10.004)));
    assert_eq!(
        (client.stats().sensors_dropped, client.stats().sensors_refused),
        (0, u64::from(after))
    );
    // A restart: the new clock's sets, and after CLOCK_CHANGE_AFTER the port takes them.
    for i in 0..after {
        robot.send(0.002 * f64::from(i));
        let taken = client.next(wait).unwrap().map(|s| micros(s.time_s));
        let last = i + 1 == after;
        assert_eq!(taken, last.then_some(micros(0.002 * f64::from(i))), "set {i} of the new clock");
    }
    robot.send(0.01);
    assert_eq!(client.next(wait).unwrap().map(|s| micros(s.time_s)), Some(micros(0.01)));
}

/// A flood of clouds between two ticks: the tick takes one, the newest, and the rest are
/// counted as dropped; the next tick gets none until another comes.
#[test]
fn one_cloud_per_tick_the_newest_and_the_others_counted() {
    use tandem_shared::msg::sensor_msgs::PointCloud2;
    use tandem_shared::msg::std_msgs::Header;
    let (robot_node, follower_node) = robot_and_follower();
    let mut client = RobotClient::new(&follower_node, "go2").unwrap();
    let mut robot = Robot::new(&robot_node);
    first_sensors(&mut robot, &mut client, 1.0);
    let mut lidar = robot_node.publisher::<PointCloud2>("go2", Topic::Lidar).unwrap();
    let cloud = |i: u32| {
        let stamp = Time { sec: 1, nanosec: i };
        PointCloud2::from_xyz(Header::new(stamp, "lidar"), &[[1.0, 0.0, f64::from(i) as f32]])
    };
    // The subscription has to reach the robot first: send until a cloud comes through.
    let deadline = Instant::now() + Duration::from_secs(10);
    while client.cloud().is_none() {
        lidar.put(&cloud(0)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert!(Instant::now() < deadline, "no cloud reached the follower");
    }
    let before = client.stats().clouds_dropped;
    for i in 1..=20 {
        lidar.put(&cloud(i)).unwrap();
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    while client.stats().clouds_dropped < before + 19 {
        assert!(Instant::now() < deadline, "dropped {}", client.stats().clouds_dropped - before);
        std::thread::sleep(Duration::from_millis(10));
    }
    let newest = client.cloud().expect("the newest cloud");
    assert_eq!(newest.points, [[1.0, 0.0, 20.0]]);
    assert!(client.cloud().is_none(), "one cloud a tick");
    assert_eq!(client.stats().clouds_dropped, before + 19);
}

/// A `tandem-follower run` process (as `program` with `args` before the follower's own, e.g. a
/// shell that sets a limit first) and the simulated robot it dials, in lock-step at 2 ms a
/// step: the next sensors once the last are answered, or 20 ms later.
struct FollowerProcess {
    child: std::process::Child,
    robot: Robot,
    robot_node: Node,
    answers: mpsc::Receiver<tandem_msgs::JointCommand>,
    _answers: tandem_shared::transport::Subscription,
    time_s: f64,
    /// The last answer to the sensors the robot was waiting on: what it applied.
    applied: Option<tandem_msgs::JointCommand>,
    /// Whether a command other than damping was applied (the controller ran).
    controlled: bool,
}

impl FollowerProcess {
    fn start(team: &str, wrapper: &[&str], extra: &[&str]) -> Self {
        use std::process::{Command, Stdio};
        let robot_endpoint = format!("tcp/127.0.0.1:{}", loopback::free_port());
        let robot_node = Node::open(&TransportConfig {
            team: team.into(),
            listen: vec![robot_endpoint.clone()],
            connect: vec![],
            tls: None,
            access: None,
        })
        .unwrap();
        let listen = format!("tcp/127.0.0.1:{}", loopback::free_port());
        let follower = env!("CARGO_BIN_EXE_tandem-follower");
        let (program, wrapper_args) = match wrapper.split_first() {
            Some((program, rest)) => (*program, [rest, &[follower]].concat()),
            None => (follower, vec![]),
        };
        let child = Command::new(program)
            .args(wrapper_args)
            .args(["run", "--name", "go2", "--team", team, "--listen", &listen])
            .args(["--connect", &robot_endpoint])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (sender, answers) = mpsc::sync_channel(100_000);
        let subscription = robot_node
            .subscribe::<tandem_msgs::JointCommand, _>("go2", Topic::JointCommand, 2048, move |m| {
                let _ = sender.try_send(m);
            })
            .unwrap();
        let robot = Robot::new(&robot_node);
        Self {
            child,
            robot,
            robot_node,
            answers,
            _answers: subscription,
            time_s: 0.0,
            applied: None,
            controlled: false,
        }
    }

    /// One step of the lock-step: sensors out, and the answer if it comes within 20 ms. The
    /// robot applies only an answer to the sensors it waits on (as the simulator does).
    fn step(&mut self) {
        self.robot.send(self.time_s);
        let Ok(first) = self.answers.recv_timeout(Duration::from_millis(20)) else { return };
        let rest: Vec<_> = self.answers.try_iter().collect();
        for answer in std::iter::once(first).chain(rest) {
            self.take(answer);
        }
    }

    fn take(&mut self, answer: tandem_msgs::JointCommand) {
        if answer.header.stamp != Time::from_seconds(self.time_s) {
            return;
        }
        self.time_s += 0.002;
        let damping = JointCommand { kd: [2.0; 12], ..JointCommand::OFF };
        self.controlled |= robot_port::joint_command(&answer) != damping;
        self.applied = Some(answer);
    }

    fn signal(&self, signal: &str) {
        let pid = self.child.id().to_string();
        let sent = std::process::Command::new("kill").args([signal, &pid]).status().unwrap();
        assert!(sent.success());
    }

    /// Serves the robot until the process exits; its status and standard error.
    fn serve_until_exit(&mut self) -> (std::process::ExitStatus, String) {
        let deadline = Instant::now() + Duration::from_secs(30);
        let status = loop {
            self.step();
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            assert!(Instant::now() < deadline, "the follower did not stop");
        };
        std::thread::sleep(Duration::from_millis(200));
        while let Ok(answer) = self.answers.try_recv() {
            self.take(answer);
        }
        (status, std::io::read_to_string(self.child.stderr.take().unwrap()).unwrap())
    }
}

/// Two SIGINTs 10 ms apart (an operator pressing Ctrl-C twice): the follower process still
/// ends with the robot in joint damping (no stiffness, no torque), its exit status 0.
#[test]
fn a_double_sigint_still_leaves_the_robot_damped() {
    let mut follower = FollowerProcess::start("stop-test", &[], &[]);
    while follower.time_s < 1.0 {
        follower.step();
    }
    follower.signal("-INT");
    std::thread::sleep(Duration::from_millis(10));
    follower.signal("-INT");
    let (status, stderr) = follower.serve_until_exit();
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(follower.controlled, "the controller ran before the signals");
    let last = robot_port::joint_command(&follower.applied.clone().expect("an answer applied"));
    let damping = JointCommand { kd: [2.0; 12], ..JointCommand::OFF };
    assert_eq!(last, damping, "the robot's last command\n{stderr}");
}

/// A recording that fails (here the file-size limit, as a full disk would) shows in the
/// follower's status, and control goes on; and an existing recording is never overwritten.
#[test]
fn a_failed_recording_shows_in_the_status_and_control_goes_on() {
    let dir = std::env::temp_dir().join(format!("tandem-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("follower.mcap");
    let record = path.display().to_string();
    // SIGXFSZ ignored, so that a write past the limit fails (EFBIG) instead of killing.
    let limited = ["sh", "-c", "trap '' XFSZ; ulimit -f 8; exec \"$@\"", "sh"];
    let mut follower = FollowerProcess::start("record-test", &limited, &["--record", &record]);
    let (sender, statuses) = mpsc::sync_channel(10_000);
    let _status = follower
        .robot_node
        .subscribe::<tandem_msgs::FollowerStatus, _>("go2", Topic::Status, 4096, move |s| {
            let _ = sender.try_send(s);
        })
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let failed = loop {
        follower.step();
        if let Some(status) = statuses.try_iter().find(|s| s.recording_failed) {
            break status;
        }
        assert!(Instant::now() < deadline, "the recording never failed");
    };
    // Control goes on: ticks keep coming after the failure.
    let until = follower.time_s + 0.5;
    while follower.time_s < until {
        follower.step();
        assert!(Instant::now() < deadline, "control stopped with the recording");
    }
    let later = statuses.try_iter().last().expect("statuses after the failure");
    assert!(later.recording_failed && later.ticks > failed.ticks + 100, "{later:?}");
    follower.signal("-INT");
    let (status, stderr) = follower.serve_until_exit();
    // The run ends with the recording's error (exit 3), the robot damped all the same.
    assert_eq!(status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("File too large") && stderr.contains(&record), "{stderr}");
    let last = robot_port::joint_command(&follower.applied.clone().unwrap());
    assert_eq!(last, JointCommand { kd: [2.0; 12], ..JointCommand::OFF });

    // The file is there now: a second run refuses it, naming it, and leaves it as it was.
    let before = std::fs::read(&path).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tandem-follower"))
        .args(["run", "--team", "record-test", "--record", &record])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&record) && stderr.contains("exists"), "{stderr}");
    assert_eq!(std::fs::read(&path).unwrap(), before);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A robot whose clock restarts (a simulator restarted under a running follower): after the
/// port's few sets off the old clock, the follower takes the new clock, starts its controller afresh and
/// goes on answering; its exit line counts the reset.
#[test]
fn a_robot_clock_that_restarts_is_taken_and_the_controller_starts_afresh() {
    let mut follower = FollowerProcess::start("clock-test", &[], &[]);
    let deadline = Instant::now() + Duration::from_secs(30);
    while follower.time_s < 0.5 {
        follower.step();
        assert!(Instant::now() < deadline, "the follower never ran");
    }
    follower.time_s = 0.0;
    follower.controlled = false;
    while follower.time_s < 0.5 {
        follower.step();
        assert!(Instant::now() < deadline, "the follower did not take the new clock");
    }
    assert!(follower.controlled, "the controller runs on the new clock");
    follower.signal("-INT");
    let (status, stderr) = follower.serve_until_exit();
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(stderr.contains(" 1 robot clock resets"), "{stderr}");
}
