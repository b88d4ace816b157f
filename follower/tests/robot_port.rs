//! The follower's side of the robot port over real Zenoh sessions on loopback, against a robot
//! in lock-step that repeats its sensors until they are answered: an answer lost because it
//! went out before the robot's command subscription had reached the follower is sent again,
//! and the controller still runs once per stamp.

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
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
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
    let deadline = Instant::now() + Duration::from_secs(10);

    // The first sensors, sent until the follower's subscriptions have reached the robot.
    let sensors = loop {
        robot.send(0.5);
        if let Some(sensors) = client.next(Duration::from_millis(20)).unwrap() {
            break sensors;
        }
        assert!(Instant::now() < deadline, "no sensors reached the follower");
    };
    assert_eq!(sensors.time_s, 0.5);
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
