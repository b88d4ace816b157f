//! What the live view costs the thread that records: `McapRecorder::write` of the robot port's
//! joint states (12 joints) to a file, without a live view (`plain`), with one no client watches
//! (`unwatched`: a check per message), and with a client subscribed to the channel
//! (`watched`: the copy and the queue to the server's thread), the client a WebSocket reader
//! on loopback that takes everything.
//!
//! `cargo bench -p tandem-shared --features live --bench live`

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use serde_json::{Value, json};
use std::hint::black_box;
use tandem_shared::live::{LiveOptions, LiveServer};
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::sensor_msgs::JointState;
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::recorder::McapRecorder;
use tandem_shared::robot::JOINT_NAMES;
use tungstenite::client::IntoClientRequest;

fn joint_state() -> JointState {
    JointState {
        header: Header::new(Time { sec: 1, nanosec: 2 }, ""),
        name: JOINT_NAMES.iter().map(|n| n.to_string()).collect(),
        position: (0..12).map(|i| 0.1 * i as f64).collect(),
        velocity: (0..12).map(|i| -0.2 * i as f64).collect(),
        effort: (0..12).map(|i| 1.5 - i as f64).collect(),
    }
}

/// A client that subscribes to every channel and reads until the server closes.
fn watch(url: &str) {
    let mut request = url.into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut socket, _) = tungstenite::connect(request).unwrap();
    let mut subscribed = false;
    while let Ok(message) = socket.read() {
        let tungstenite::Message::Text(text) = message else { continue };
        let message: Value = serde_json::from_str(&text).unwrap();
        if message["op"] == "advertise" && !subscribed {
            let subscriptions: Vec<Value> = message["channels"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| json!({"id": c["id"], "channelId": c["id"]}))
                .collect();
            let subscribe = json!({"op": "subscribe", "subscriptions": subscriptions});
            socket.send(tungstenite::Message::text(subscribe.to_string())).unwrap();
            subscribed = true;
        }
    }
}

fn writes(c: &mut Criterion) {
    let dir = std::env::temp_dir();
    let message = joint_state();
    let mut group = c.benchmark_group("recorder_write");
    for case in ["plain", "unwatched", "watched"] {
        let path = dir.join(format!("tandem-bench-live-{case}-{}.mcap", std::process::id()));
        let mut recorder = McapRecorder::create(&path).unwrap();
        let mut server = (case != "plain").then(|| {
            let address = "127.0.0.1:0".parse().unwrap();
            LiveServer::start(&LiveOptions { address, tls: None, name: "bench".into() }).unwrap()
        });
        if let Some(server) = &mut server {
            recorder.live(server.sink().unwrap()).unwrap();
        }
        let channel = recorder.channel::<JointState>("/go2/joint_states").unwrap();
        if case == "watched" {
            let server = server.as_ref().unwrap();
            let url = server.url().to_owned();
            std::thread::Builder::new()
                .name("bench-client".into())
                .spawn(move || watch(&url))
                .unwrap();
            while server.subscriptions() == 0 {
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        }
        let mut t = 0;
        group.bench_function(case, |b| {
            b.iter(|| {
                t += 2_000_000;
                recorder.write(&channel, t, black_box(&message)).unwrap();
            })
        });
        recorder.finish().unwrap();
        if let Some(server) = server {
            eprintln!("{case}: {} published, {} dropped", server.published(), server.dropped());
            server.stop();
        }
        let _ = std::fs::remove_file(&path);
    }
    group.finish();
}

criterion_group!(benches, writes);
criterion_main!(benches);
