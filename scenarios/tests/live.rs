//! The live view end to end: `tandem-scenarios run --live` serves Foxglove's WebSocket protocol,
//! and a client of our own (tungstenite, speaking the protocol from its specification) connects,
//! subscribes to every channel and gets the MCAP log's topics, schemas and bytes, and nothing it
//! sends is taken.

use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-live-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn case(name: &str) -> String {
    format!("{}/cases/{name}.toml", env!("CARGO_MANIFEST_DIR"))
}

/// Starts a run with `--live` on a free loopback port; returns it and the address it prints.
fn start_live(scenario: &str, duration_s: f64, out: &PathBuf) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tandem-scenarios"))
        .args(["run", &case(scenario), "--set", &format!("duration_s={duration_s}")])
        .args(["--set", "metrics.settle_s=0.1", "--set", "metrics.tracking_after_s=0.1"])
        .args(["--live", "127.0.0.1:0", "--out"])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    // The rest is read as it comes, so that the run's last lines find the pipe open.
    std::thread::Builder::new()
        .name("run-stdout".into())
        .spawn(move || std::io::Read::read_to_end(&mut stdout, &mut Vec::new()))
        .unwrap();
    let url = line.trim().strip_prefix("live: ").unwrap_or_else(|| panic!("{line:?}")).to_owned();
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
    (child, url)
}

fn connect(url: &str) -> Socket {
    let mut request = url.into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (socket, response) = tungstenite::connect(request).expect("connects");
    assert_eq!(response.headers()["Sec-WebSocket-Protocol"], "foxglove.sdk.v1");
    socket
}

/// The next text message's JSON, skipping nothing else: the server speaks first, in text.
fn next_json(socket: &mut Socket) -> Value {
    loop {
        match socket.read().expect("reads") {
            Message::Text(text) => return serde_json::from_str(&text).unwrap(),
            Message::Ping(_) | Message::Pong(_) => {}
            other => panic!("expected JSON, got {other:?}"),
        }
    }
}

/// One MCAP channel: its type, schema text and messages by log time.
struct LoggedTopic {
    schema_name: String,
    schema: String,
    encoding: String,
    messages: BTreeMap<u64, Vec<u8>>,
}

fn read_log(path: &PathBuf) -> HashMap<String, LoggedTopic> {
    let bytes = std::fs::read(path).unwrap();
    let mut topics: HashMap<String, LoggedTopic> = HashMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message.channel.schema.as_ref().unwrap();
        let topic = topics.entry(message.channel.topic.clone()).or_insert_with(|| LoggedTopic {
            schema_name: schema.name.clone(),
            schema: String::from_utf8(schema.data.to_vec()).unwrap(),
            encoding: message.channel.message_encoding.clone(),
            messages: BTreeMap::new(),
        });
        topic.messages.insert(message.log_time, message.data.to_vec());
    }
    topics
}

#[test]
fn a_client_watching_a_run_gets_the_logs_topics_schemas_and_bytes_and_cannot_publish() {
    let out = out_dir("carry");
    let (mut child, url) = start_live("human-robot-carry", 1.5, &out);
    let mut socket = connect(&url);

    let info = next_json(&mut socket);
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(info["capabilities"], json!([]), "read-only: no capability at all: {info}");
    // Every channel exists before the run waits for its viewer, and is advertised on connecting
    // (in one message or several): read until the server falls quiet.
    let mut channels: HashMap<u64, Value> = HashMap::new();
    let MaybeTlsStream::Plain(tcp) = socket.get_ref() else { panic!("plain TCP") };
    tcp.set_read_timeout(Some(std::time::Duration::from_millis(500))).unwrap();
    while let Ok(Message::Text(text)) = socket.read() {
        let message: Value = serde_json::from_str(&text).unwrap();
        if message["op"] == "advertise" {
            for channel in message["channels"].as_array().unwrap() {
                channels.insert(channel["id"].as_u64().unwrap(), channel.clone());
            }
        }
    }
    let MaybeTlsStream::Plain(tcp) = socket.get_ref() else { panic!("plain TCP") };
    tcp.set_read_timeout(None).unwrap();

    // What a client may not do: publish, read parameters, call services.
    let refusals = [
        json!({"op": "advertise", "channels": [{"id": 1, "topic": "/go2/cmd_vel",
            "encoding": "cdr", "schemaName": "geometry_msgs/msg/TwistStamped"}]}),
        json!({"op": "getParameters", "parameterNames": [], "id": "p"}),
        json!({"op": "setParameters", "parameters": [{"name": "x", "value": 1}], "id": "p"}),
    ];
    for refusal in &refusals {
        socket.send(Message::text(refusal.to_string())).unwrap();
    }
    let subscriptions: Vec<Value> =
        channels.keys().map(|&id| json!({"id": id, "channelId": id})).collect();
    socket
        .send(Message::text(json!({"op": "subscribe", "subscriptions": subscriptions}).to_string()))
        .unwrap();

    let mut errors = 0;
    let mut received: Vec<(u64, u64, Vec<u8>)> = Vec::new();
    loop {
        match socket.read() {
            Ok(Message::Binary(frame)) => {
                assert_eq!(frame[0], 1, "message data");
                let subscription = u32::from_le_bytes(frame[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(frame[5..13].try_into().unwrap());
                received.push((u64::from(subscription), log_time, frame[13..].to_vec()));
            }
            Ok(Message::Text(text)) => {
                let status: Value = serde_json::from_str(&text).unwrap();
                if status["op"] == "status" && status["level"] == 2 {
                    errors += 1;
                }
            }
            Ok(_) => {}
            Err(_) => break, // The run ended and the server closed the connection.
        }
    }
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(status.code() == Some(0) || status.code() == Some(1), "{status}: {stderr}");
    assert_eq!(errors, refusals.len(), "each request refused with an error status: {stderr}");

    let log = read_log(&out.join("run.mcap"));
    let advertised: BTreeMap<&str, &Value> =
        channels.values().map(|c| (c["topic"].as_str().unwrap(), c)).collect();
    let logged: Vec<&str> = {
        let mut topics: Vec<&str> = log.keys().map(String::as_str).collect();
        topics.sort_unstable();
        topics
    };
    assert_eq!(advertised.keys().copied().collect::<Vec<_>>(), logged, "the log's topics");
    for (topic, channel) in &advertised {
        let logged = &log[*topic];
        assert_eq!(channel["encoding"], logged.encoding, "{topic}");
        assert_eq!(channel["schemaName"], logged.schema_name, "{topic}");
        assert_eq!(channel["schemaEncoding"], "ros2msg", "{topic}");
        assert_eq!(channel["schema"], logged.schema, "{topic}");
    }
    for topic in ["/tf", "/scene", "/go2/joint_states", "/go2/estimated_wrench", "/sim/rod"] {
        assert!(advertised.contains_key(topic), "{topic} is served");
    }

    // Every message received is the log's, byte for byte at its log time, and the live view
    // lost at most the last moment's messages as the server closed.
    let total: usize = log.values().map(|t| t.messages.len()).sum();
    assert!(received.len() * 100 >= total * 95, "{} of {total} messages", received.len());
    let mut per_topic: HashMap<&str, usize> = HashMap::new();
    for (subscription, log_time, bytes) in &received {
        let topic = channels[subscription]["topic"].as_str().unwrap();
        let logged = log[topic].messages.get(log_time);
        assert_eq!(logged, Some(bytes), "{topic} at {log_time} ns");
        *per_topic.entry(topic).or_default() += 1;
    }
    for topic in logged {
        assert!(per_topic.contains_key(topic), "nothing received on {topic}");
    }
    assert!(stderr.contains("0 dropped"), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_live_view_beyond_loopback_needs_tls_and_a_taken_port_is_an_error() {
    let out = out_dir("refused");
    let run = |address: &str| {
        Command::new(env!("CARGO_BIN_EXE_tandem-scenarios"))
            .args(["run", &case("stand"), "--live", address, "--out"])
            .arg(&out)
            .output()
            .unwrap()
    };
    let refused = run("0.0.0.0:0");
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("0.0.0.0:0") && stderr.contains("TLS"), "{stderr}");
    assert!(!out.join("run.mcap").exists() && !out.join("run.mcap.partial").exists());

    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let address = taken.local_addr().unwrap().to_string();
    let refused = run(&address);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&address), "{stderr}");
}

#[test]
fn sigint_while_waiting_for_a_viewer_ends_the_run_with_its_files() {
    let out = out_dir("sigint");
    let (mut child, url) = start_live("stand", 5.0, &out);
    // Connected but subscribed to nothing: the run still waits.
    let _socket = connect(&url);
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(child.try_wait().unwrap().is_none(), "waits for a subscription");
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert!(out.join("run.mcap").exists(), "the log is finished, not left partial");
    assert!(out.join("summary.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}

/// A `ros2msg` schema as MCAP holds it: the top type's fields, then `MSG: pkg/Type` sections.
/// Returns, per type (`""` for the top one), its fields' names and types.
fn parse_schema(text: &str) -> HashMap<String, HashMap<String, String>> {
    let mut types: HashMap<String, HashMap<String, String>> = HashMap::new();
    let mut current = String::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.starts_with("===") || line.is_empty() {
            continue;
        }
        if let Some(name) = line.strip_prefix("MSG: ") {
            current = name.to_owned();
            continue;
        }
        let mut words = line.split_whitespace();
        let (Some(kind), Some(field)) = (words.next(), words.next()) else { continue };
        if field.contains('=') || words.next() == Some("=") {
            continue; // A constant.
        }
        let kind = kind.split('[').next().unwrap();
        types.entry(current.clone()).or_default().insert(field.to_owned(), kind.to_owned());
    }
    types
}

/// Whether message path `fields` (`wrench.force.x`, `value[1]`) names a field chain of the
/// schema's top type.
fn path_exists(schema: &HashMap<String, HashMap<String, String>>, fields: &str) -> bool {
    let mut type_name = String::new();
    for field in fields.split('.') {
        let field = field.split('[').next().unwrap();
        let Some(kind) = schema.get(&type_name).and_then(|fields| fields.get(field)) else {
            return false;
        };
        // A nested type is named `pkg/Type`, or `Type` within its own package.
        type_name = match kind.contains('/') {
            true => kind.clone(),
            false => schema
                .keys()
                .find(|k| k.rsplit('/').next() == Some(kind.as_str()))
                .cloned()
                .unwrap_or_else(|| kind.clone()),
        };
    }
    true
}

/// What is wrong with `layout` for a log with these topics (topic → schema text) and frames:
/// panels the layout tree names but does not configure (or the reverse), topics and message
/// paths the log does not have, a frame it does not publish.
fn layout_problems(
    layout: &Value,
    topics: &HashMap<String, String>,
    frames: &[String],
) -> Vec<String> {
    let mut problems = Vec::new();
    let configs = layout["configById"].as_object().expect("configById");
    let mut placed = Vec::new();
    let mut stack = vec![&layout["layout"]];
    while let Some(node) = stack.pop() {
        match node {
            Value::String(id) => placed.push(id.clone()),
            Value::Object(split) => stack.extend([&split["first"], &split["second"]]),
            other => problems.push(format!("layout node {other}")),
        }
    }
    placed.sort();
    let mut configured: Vec<String> = configs.keys().cloned().collect();
    configured.sort();
    if placed != configured {
        problems.push(format!("panels placed {placed:?}, configured {configured:?}"));
    }
    for (id, config) in configs {
        let paths = config["paths"].as_array().into_iter().flatten();
        for path in paths.filter_map(|p| p["value"].as_str()) {
            let (topic, fields) = path.split_once('.').unwrap_or((path, ""));
            match topics.get(topic) {
                None => problems.push(format!("{id}: {topic} is not published")),
                Some(schema) if !path_exists(&parse_schema(schema), fields) => {
                    problems.push(format!("{id}: {path}: no such field"));
                }
                Some(_) => {}
            }
        }
        for topic in config["topics"].as_object().into_iter().flat_map(|t| t.keys()) {
            if !topics.contains_key(topic) {
                problems.push(format!("{id}: {topic} is not published"));
            }
        }
        if let Some(frame) = config["followTf"].as_str()
            && !frames.iter().any(|f| f == frame)
        {
            problems.push(format!("{id}: frame {frame} is not published"));
        }
    }
    problems
}

#[test]
fn the_shipped_foxglove_layout_names_only_what_a_run_publishes() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove/tandem-layout.json");
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap())
        .unwrap_or_else(|e| panic!("{path} is not JSON: {e}"));
    let out = out_dir("layout");
    let status = Command::new(env!("CARGO_BIN_EXE_tandem-scenarios"))
        .args(["run", &case("paper-cbf-box"), "--set", "duration_s=0.3"])
        .args(["--set", "metrics.settle_s=0.1", "--set", "metrics.tracking_after_s=0.1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(out.join("run.mcap").exists(), "{}", String::from_utf8_lossy(&status.stderr));
    let log = read_log(&out.join("run.mcap"));
    let topics: HashMap<String, String> =
        log.iter().map(|(topic, t)| (topic.clone(), t.schema.clone())).collect();
    // The frames: /tf's child frames, read with the project's own decoder.
    let mut frames = Vec::new();
    for bytes in log["/tf"].messages.values() {
        let tf =
            <tandem_shared::msg::tf2_msgs::TFMessage as tandem_shared::msg::Message>::from_cdr(
                bytes,
            )
            .unwrap();
        frames.extend(tf.transforms.into_iter().map(|t| t.child_frame_id));
    }
    assert_eq!(layout_problems(&layout, &topics, &frames), Vec::<String>::new());

    // The check finds what is wrong: a topic of another robot, a field that does not exist, a
    // frame not published, a panel placed but not configured.
    let mut wrong = layout.clone();
    let plot = wrong["configById"]["Plot!force_x"]["paths"].as_array_mut().unwrap();
    plot[0]["value"] = json!("/lead/estimated_wrench.wrench.force.x");
    plot[1]["value"] = json!("/go2/estimated_wrench.wrench.force.w");
    wrong["configById"]["3D!scene"]["followTf"] = json!("lead/base");
    wrong["layout"]["first"] = json!("3D!elsewhere");
    let problems = layout_problems(&wrong, &topics, &frames);
    assert_eq!(problems.len(), 4, "{problems:#?}");
    let _ = std::fs::remove_dir_all(&out);
}
