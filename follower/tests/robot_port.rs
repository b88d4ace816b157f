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
use tandem_follower::robot_port::{self, RobotClient};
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
            commander: None,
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
    assert!(client.answers_repeated() >= 1);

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
    assert_eq!(client.answers_repeated(), 1);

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
