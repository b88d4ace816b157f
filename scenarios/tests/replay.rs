//! `tandem-scenarios replay` end to end: a run replayed with its own configuration reproduces
//! its commands and estimates bit for bit, another configuration changes them, and bad logs are
//! refused naming what is wrong and where.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use tandem_shared::msg::sensor_msgs::{Imu, JointState};
use tandem_shared::recorder::McapRecorder;

fn cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem-scenarios")).args(args).output().expect("runs")
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-replay-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn text(output: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

/// A short run of the paper's CBF scenario (a follower with a LiDAR walking at a box), once for
/// all the tests: its folder.
fn recorded_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let out = out_dir("recorded");
        let case = concat!(env!("CARGO_MANIFEST_DIR"), "/cases/paper-cbf-box.toml");
        let run = cli(&["run", case, "--set", "duration_s=2.5", "--out", out.to_str().unwrap()]);
        assert!(out.join("run.mcap").exists(), "{}", text(&run));
        out
    })
}

/// The messages of `topic`: (log time, bytes), in file order.
fn messages(log: &Path, topic: &str) -> Vec<(u64, Vec<u8>)> {
    let bytes = std::fs::read(log).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, m.data.to_vec()))
        .collect()
}

fn replay(log: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["replay", log.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    cli(&args)
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_replay_with_the_logs_own_configuration_reproduces_it_bit_for_bit() {
    let log = recorded_run().join("run.mcap");
    let out = out_dir("same");
    let replayed = replay(&log, &out, &[]);
    assert!(replayed.status.success(), "{}", text(&replayed));
    for topic in ["/go2/joint_command", "/go2/estimated_wrench", "/go2/follower_state"] {
        let (logged, again) = (messages(&log, topic), messages(&out.join("run.mcap"), topic));
        assert!(logged.len() > 100, "{topic}: {} messages", logged.len());
        assert!(logged == again, "{topic}: the replay's messages differ from the log's");
    }
    let go2 = &summary(&out)["robots"]["go2"];
    assert_eq!(go2["commands"]["identical"], go2["commands"]["compared"], "{go2}");
    assert_eq!(go2["estimates"]["identical"], go2["estimates"]["compared"], "{go2}");
    assert!(go2["clouds"].as_u64().unwrap() > 10, "the CBF's clouds were replayed: {go2}");
    assert_eq!(go2["config_from"], serde_json::json!(["log"]));
    // Scored against the log's ground truth, the same estimates score the same.
    assert!(go2["logged_force_error_rms_n"].is_number(), "{go2}");
    assert_eq!(go2["logged_force_error_rms_n"], go2["replayed_force_error_rms_n"]);
    assert!(out.join("go2_replay.svg").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_replay_with_other_parameters_runs_another_controller_on_the_same_inputs() {
    let log = recorded_run().join("run.mcap");
    let out = out_dir("other");
    let replayed = replay(&log, &out, &["--set", "gait.period_s=0.4"]);
    assert!(replayed.status.success(), "{}", text(&replayed));
    let go2 = &summary(&out)["robots"]["go2"];
    let compared = go2["commands"]["compared"].as_u64().unwrap();
    assert!(go2["commands"]["identical"].as_u64().unwrap() < compared, "{go2}");
    assert!(go2["commands"]["max_abs_diff"].as_f64().unwrap() > 1e-6, "{go2}");
    assert_eq!(go2["config_from"][1], "--set gait.period_s=0.4");
    // The inputs are the log's, copied as they were.
    let inputs = "/go2/tick_input";
    assert!(messages(&log, inputs) == messages(&out.join("run.mcap"), inputs));
    let _ = std::fs::remove_dir_all(&out);
}

fn refused(log: &Path, extra: &[&str], expected: &[&str]) {
    let out = out_dir(&format!("refused-{}", log.file_name().unwrap().to_string_lossy()));
    let replayed = replay(log, &out, extra);
    let said = text(&replayed);
    assert_eq!(replayed.status.code(), Some(2), "{said}");
    for part in expected {
        assert!(said.contains(part), "{part:?} not in {said}");
    }
    assert!(!out.join("run.mcap").exists() && !out.join("run.mcap.partial").exists(), "{said}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_logs_are_refused_naming_the_topic_and_the_offset() {
    let dir = out_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let log = recorded_run().join("run.mcap");

    // Cut off half way, as a killed recording is.
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    refused(
        &cut,
        &[],
        &["cut.mcap is truncated", "the record at byte", "the last message read: /"],
    );

    // Not an MCAP file at all.
    let text_file = dir.join("notes.mcap");
    std::fs::write(&text_file, "not a log").unwrap();
    refused(&text_file, &[], &["notes.mcap is not an MCAP file"]);

    // A log without ticks, and one whose tick topic holds another type.
    let write = |name: &str, topic: &str| {
        let path = dir.join(name);
        let mut recorder = McapRecorder::create(&path).unwrap();
        let imu = recorder.channel::<Imu>("/go2/imu").unwrap();
        let joints = recorder.channel::<JointState>(topic).unwrap();
        recorder.write(&imu, 1, &Imu::default()).unwrap();
        recorder.write(&joints, 2, &JointState::default()).unwrap();
        recorder.finish().unwrap();
        path
    };
    refused(
        &write("no-ticks.mcap", "/go2/joint_states"),
        &[],
        &["not replayable", "/NAME/tick_input"],
    );
    refused(
        &write("wrong-type.mcap", "/go2/tick_input"),
        &[],
        &["/go2/tick_input holds sensor_msgs/msg/JointState, expected tandem_msgs/msg/TickInput"],
    );

    // A configuration key the follower does not have.
    refused(&log, &["--set", "gait.no_such_key=1"], &["no_such_key"]);
    let _ = std::fs::remove_dir_all(&dir);
}
