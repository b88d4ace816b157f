//! `tandem-follower` end to end: `model` (docs/conventions.md, Interface 1), and how `run` sets
//! up its process (log, Zenoh runtime).

#[allow(dead_code)]
#[path = "../../shared/tests/common/loopback.rs"]
mod loopback;

use serde_json::Value;
use std::process::{Command, Output};
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};
use tandem_shared::robot::JOINT_NAMES;

const STAND: &str = "0,0.9,-1.8,0,0.9,-1.8,0,0.9,-1.8,0,0.9,-1.8";

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem-follower")).args(args).output().expect("runs")
}

fn numbers(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(items) => items.iter().flat_map(numbers).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("not numeric: {other}"),
    }
}

#[test]
fn model_prints_interface_one() {
    let joints = "-0.1,1.0,-1.6,0.1,0.8,-1.9,-0.05,1.1,-1.7,0.2,0.7,-1.4";
    let velocities = "0.3,-0.2,0.1,0.5,-0.4,0.9,1,2,-3,4,-1,0.5,2,-2,1,-0.5,3,-1";
    let out = run(&[
        "model",
        "--joints",
        joints,
        "--base-rpy",
        "0.1,-0.2,0.3",
        "--velocities",
        velocities,
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");

    let quad = Quadruped::go2();
    let q = Vector12::from_iterator(joints.split(',').map(|s| s.parse().unwrap()));
    let nu = Vector18::from_iterator(velocities.split(',').map(|s| s.parse().unwrap()));
    let config = Configuration::from_rpy(nalgebra::Vector3::new(0.1, -0.2, 0.3), q);

    let names: Vec<&str> =
        json["joint_order"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(names, JOINT_NAMES);
    assert_eq!(json["velocity_convention"], "base_local_linear_angular");
    assert!((json["total_mass"].as_f64().unwrap() - quad.total_mass()).abs() < 1e-12);

    let m = numbers(&json["mass_matrix"]);
    assert_eq!(m.len(), 18 * 18);
    let expected_m = quad.mass_matrix(&config);
    for r in 0..18 {
        for c in 0..18 {
            assert!((m[18 * r + c] - expected_m[(r, c)]).abs() < 1e-12);
        }
    }
    // The joint block is the lower-right 12×12 block of the full matrix.
    let joint_block = numbers(&json["joint_mass_matrix"]);
    for r in 0..12 {
        for c in 0..12 {
            assert_eq!(joint_block[12 * r + c], m[18 * (r + 6) + c + 6]);
        }
    }
    let bias = numbers(&json["bias"]);
    let expected_bias = quad.nonlinear_effects(&config, &nu);
    assert!(bias.iter().zip(expected_bias.iter()).all(|(a, b)| (a - b).abs() < 1e-9));
    // Gravity torques: η(q, 0) at the given tilt, joint part.
    let gravity = numbers(&json["joint_gravity_torques"]);
    let expected_gravity = quad.gravity_forces(&config);
    assert!(gravity.iter().enumerate().all(|(i, g)| (g - expected_gravity[6 + i]).abs() < 1e-9));

    let feet = numbers(&json["feet_in_base"]);
    let jacobians = numbers(&json["leg_jacobians_in_base"]);
    let expected = quad.feet(&q);
    for leg in 0..4 {
        for r in 0..3 {
            assert!((feet[3 * leg + r] - expected.positions[leg][r]).abs() < 1e-12);
            for c in 0..3 {
                assert!(
                    (jacobians[9 * leg + 3 * r + c] - expected.jacobians[leg][(r, c)]).abs()
                        < 1e-12
                );
            }
        }
    }
    assert_eq!(numbers(&json["com_in_base"]).len(), 3);
}

#[test]
fn velocities_default_to_zero() {
    let out = run(&["model", "--joints", STAND]);
    assert!(out.status.success());
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    let bias = numbers(&json["bias"]);
    let gravity = numbers(&json["joint_gravity_torques"]);
    assert_eq!(&bias[6..], &gravity[..]);
}

#[test]
fn bad_arguments_exit_2_and_say_which() {
    let cases: &[(&[&str], &str)] = &[
        (&["model", "--joints", "0,0.9,-1.8"], "expected 12 comma-separated numbers, got 3"),
        (
            &["model", "--joints", "0,0.9,-1.8,0,0.9,-1.8,0,0.9,-1.8,0,0.9,abc"],
            "item 12 ('abc') is not a number",
        ),
        (&["model", "--joints", "0,0.9,-1.8,0,NaN,-1.8,0,0.9,-1.8,0,0.9,-1.8"], "item 5 is NaN"),
        (
            &["model", "--joints", "0,0.9,-1.8,0,0.9,-1.8,0,0.9,-0.2,0,0.9,-1.8"],
            "RL_calf_joint = -0.2 rad is outside its range",
        ),
        (&["model", "--joints", STAND, "--base-rpy", "0,1"], "--base-rpy"),
        (&["model", "--joints", STAND, "--velocities", "1,2,3"], "expected 18"),
        (
            &["model", "--joints", STAND, "--model", "/nonexistent/go2.xml"],
            "cannot read model file /nonexistent/go2.xml",
        ),
        (&["model"], "--joints"),
    ];
    for (args, message) in cases {
        let out = run(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(message), "{args:?}: expected '{message}' in: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?} printed to stdout");
    }
}

/// With `RUST_LOG` set, Zenoh's own log goes to standard error and standard output stays empty;
/// a filter that does not parse is named, and the run does not start (exit 2).
#[test]
fn rust_log_shows_zenohs_log_on_stderr_and_a_bad_filter_exits_2() {
    let bin = env!("CARGO_BIN_EXE_tandem-follower");
    let bad = Command::new(bin).arg("run").env("RUST_LOG", "zenoh=loudest").output().unwrap();
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("RUST_LOG 'zenoh=loudest'"), "{stderr}");

    let port = loopback::free_port();
    let child = Command::new(bin)
        .args(["run", "--team", "log-test", "--listen", &format!("tcp/127.0.0.1:{port}")])
        .env("RUST_LOG", "zenoh=info")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // No robot answers; the follower waits for one until SIGINT.
    std::thread::sleep(std::time::Duration::from_secs(2));
    let signalled = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(signalled.success());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains(" INFO ") && stderr.contains("zenoh"), "{stderr}");
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
}

/// The names of the threads of a `tandem-follower run` with `ZENOH_RUNTIME` as `runtime` (unset
/// for `None`), once a peer has connected to it (Zenoh starts its receive tasks then).
#[cfg(target_os = "linux")]
fn follower_threads(runtime: Option<&str>) -> Vec<String> {
    use std::time::{Duration, Instant};
    use tandem_shared::transport::{Node, RUNTIME_ENV, TransportConfig};
    let port = loopback::free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut follower = Command::new(env!("CARGO_BIN_EXE_tandem-follower"));
    match runtime {
        Some(runtime) => follower.env(RUNTIME_ENV, runtime),
        None => follower.env_remove(RUNTIME_ENV),
    };
    let mut child = follower
        .args(["run", "--team", "runtime-test", "--listen", &endpoint])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let peer = |connect: Vec<String>| {
        Node::open(&TransportConfig {
            team: "runtime-test".into(),
            listen: vec![],
            connect,
            tls: None,
            access: None,
        })
    };
    // The follower may not listen yet: dial until it answers.
    let deadline = Instant::now() + Duration::from_secs(10);
    let node = loop {
        let connected = peer(vec![endpoint.clone()]).ok().filter(|node| {
            (0..100).any(|_| {
                std::thread::sleep(Duration::from_millis(10));
                node.peer_count() > 0
            })
        });
        if let Some(node) = connected {
            break node;
        }
        assert!(Instant::now() < deadline, "the follower never answered");
    };
    std::thread::sleep(Duration::from_millis(300));
    let tasks = std::fs::read_dir(format!("/proc/{}/task", child.id())).unwrap();
    let names = tasks
        .map(|task| std::fs::read_to_string(task.unwrap().path().join("comm")).unwrap())
        .map(|name| name.trim().to_owned())
        .collect();
    drop(node);
    let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    let _ = child.wait();
    names
}

/// `run` has Zenoh read its links on the acceptor's runtime, with no receive runtime of its own
/// (`tandem_shared::transport::FOLLOWER_RUNTIME`), unless `ZENOH_RUNTIME` says otherwise. (Thread
/// names tell the runtimes apart, not their worker counts: blocking threads share the names.)
#[cfg(target_os = "linux")]
#[test]
fn run_sets_zenohs_runtime_unless_zenoh_runtime_is_given() {
    let ours = follower_threads(None);
    assert!(ours.iter().any(|n| n == "acc-0"), "{ours:?}");
    assert!(!ours.iter().any(|n| n.starts_with("rx-")), "{ours:?}");
    let users = follower_threads(Some("(tx: (handover: app))"));
    assert!(users.iter().any(|n| n == "rx-0"), "{users:?}");
    assert!(!users.iter().any(|n| n.starts_with("tx-")), "{users:?}");
}

/// `run --live` serves the recording's channels to a Foxglove client, read-only, and refuses to
/// start without `--record` (what it serves is the recording).
#[test]
fn live_serves_the_recordings_channels_and_needs_a_recording() {
    use std::io::{BufRead, BufReader};
    use tungstenite::client::IntoClientRequest;
    let refused = run(&["run", "--live"]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--live") && stderr.contains("--record"), "{stderr}");

    let dir = std::env::temp_dir().join(format!("tandem-follower-live-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let record = dir.join("follower.mcap");
    let endpoint = format!("tcp/127.0.0.1:{}", loopback::free_port());
    let mut child = Command::new(env!("CARGO_BIN_EXE_tandem-follower"))
        .args(["run", "--team", "live-test", "--listen", &endpoint, "--live", "127.0.0.1:0"])
        .arg("--record")
        .arg(&record)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let url = loop {
        let mut line = String::new();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "the follower ended first");
        if let Some(url) = line.trim().strip_prefix("tandem-follower: live view at ") {
            break url.to_owned();
        }
    };
    let mut request = url.as_str().into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut socket, _) = tungstenite::connect(request).expect("connects");
    let tungstenite::stream::MaybeTlsStream::Plain(tcp) = socket.get_ref() else { panic!() };
    tcp.set_read_timeout(Some(std::time::Duration::from_millis(500))).unwrap();
    let mut info = Value::Null;
    let mut topics = Vec::new();
    while let Ok(tungstenite::Message::Text(text)) = socket.read() {
        let message: Value = serde_json::from_str(&text).unwrap();
        match message["op"].as_str() {
            Some("serverInfo") => info = message,
            Some("advertise") => topics.extend(
                message["channels"].as_array().unwrap().iter().map(|c| c["topic"].to_string()),
            ),
            _ => {}
        }
    }
    drop(socket);
    let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    assert!(child.wait().unwrap().success(), "{rest}");
    assert!(rest.contains("live view:") && rest.contains("dropped"), "{rest}");
    assert_eq!(info["capabilities"], serde_json::json!([]), "read-only: {info}");

    // The channels served are the recording's, every one.
    let bytes = std::fs::read(&record).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished recording");
    let mut recorded: Vec<String> =
        summary.channels.values().map(|c| format!("\"{}\"", c.topic)).collect();
    recorded.sort();
    topics.sort();
    assert_eq!(topics, recorded);
    assert!(recorded.iter().any(|t| t.contains("tick_input")), "{recorded:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
