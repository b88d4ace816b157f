//! Two Zenoh nodes on loopback, as a follower (listening) and a leader (dialling): messages
//! arrive decoded, and malformed, truncated and oversized payloads are counted, never passed on.

#![cfg(feature = "zenoh")]

#[path = "common/loopback.rs"]
mod loopback;

use loopback::{free_port, until_received};

use std::sync::mpsc;
use std::time::{Duration, Instant};
use tandem_shared::keys::Topic;
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::Heartbeat;
use tandem_shared::transport::{Node, TransportConfig};

fn pair() -> (Node, Node) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let follower = Node::open(&TransportConfig {
        team: "test".into(),
        listen: vec![endpoint.clone()],
        connect: vec![],
        tls: None,
        access: None,
    })
    .unwrap();
    let leader = Node::open(&TransportConfig {
        team: "test".into(),
        listen: vec![],
        connect: vec![endpoint],
        tls: None,
        access: None,
    })
    .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while follower.peer_count() == 0 || leader.peer_count() == 0 {
        assert!(Instant::now() < deadline, "the peers never connected");
        std::thread::sleep(Duration::from_millis(10));
    }
    (follower, leader)
}

fn heartbeat(sequence: u64) -> Heartbeat {
    Heartbeat {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "leader"),
        sequence,
        round_trip_s: -1.0,
        session: 1,
    }
}

#[test]
fn heartbeats_arrive_decoded_and_bad_payloads_are_counted() {
    let (follower, leader) = pair();
    let (tx, rx) = mpsc::sync_channel(1024);
    let _subscription = follower
        .subscribe::<Heartbeat, _>("f", Topic::Heartbeat, 256, move |message| {
            let _ = tx.try_send(message);
        })
        .unwrap();
    let mut publisher = leader.publisher::<Heartbeat>("f", Topic::Heartbeat).unwrap();
    let first = until_received(&rx, || publisher.put(&heartbeat(0)).unwrap());
    assert_eq!(first, heartbeat(0));
    while rx.try_recv().is_ok() {}

    // Malformed, truncated, oversized: none reaches the callback, each is counted.
    let good = heartbeat(7).to_cdr();
    let bad: Vec<Vec<u8>> = vec![
        vec![],
        vec![0xff; 3],
        vec![0x00, 0x02, 0x00, 0x00, 1, 2, 3, 4],
        good[..good.len() - 1].to_vec(),
        vec![0u8; 4096],
    ];
    for bytes in &bad {
        leader.put_raw("f", Topic::Heartbeat, bytes.clone()).unwrap();
    }
    // The raw puts travel at another priority than the heartbeat publisher's, so no order
    // between the two holds: wait for the count.
    let deadline = Instant::now() + Duration::from_secs(10);
    while follower.malformed() < bad.len() as u64 {
        assert!(Instant::now() < deadline, "counted {} of {}", follower.malformed(), bad.len());
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(follower.malformed(), bad.len() as u64);
    assert!(rx.try_recv().is_err(), "no bad payload reached the callback");
    // And the link still works.
    publisher.put(&heartbeat(8)).unwrap();
    let next = rx.recv_timeout(Duration::from_secs(10)).unwrap();
    assert_eq!(next, heartbeat(8));
    assert_eq!(leader.malformed(), 0);
}

#[test]
fn keys_of_another_team_or_robot_do_not_cross() {
    let (follower, leader) = pair();
    let (tx, rx) = mpsc::sync_channel(1024);
    let _subscription = follower
        .subscribe::<Heartbeat, _>("f", Topic::Heartbeat, 256, move |message| {
            let _ = tx.try_send(message.sequence);
        })
        .unwrap();
    let mut other_robot = leader.publisher::<Heartbeat>("g", Topic::Heartbeat).unwrap();
    let mut other_topic = leader.publisher::<Heartbeat>("f", Topic::HeartbeatEcho).unwrap();
    let mut right = leader.publisher::<Heartbeat>("f", Topic::Heartbeat).unwrap();
    let sequence = until_received(&rx, || {
        other_robot.put(&heartbeat(1)).unwrap();
        other_topic.put(&heartbeat(2)).unwrap();
        right.put(&heartbeat(3)).unwrap();
    });
    assert_eq!(sequence, 3);
    while let Ok(sequence) = rx.recv_timeout(Duration::from_millis(100)) {
        assert_eq!(sequence, 3);
    }
}
