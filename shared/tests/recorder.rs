//! The recorder writes MCAP files that the mcap crate reads back as ROS 2 data: `ros2`
//! profile, one `ros2msg` schema per type, `cdr` channels, zstd chunks, the messages written.

mod common;

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use tandem_shared::msg::Message;
use tandem_shared::msg::sensor_msgs::{Imu, JointState};
use tandem_shared::msg::tandem_msgs::Scalars;
use tandem_shared::recorder::{McapRecorder, RecorderError};

/// A unique path in the temporary directory, removed when dropped.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let unique = COUNTER.fetch_add(1, Ordering::Relaxed);
        Self(
            std::env::temp_dir()
                .join(format!("tandem-shared-{name}-{}-{unique}.mcap", std::process::id())),
        )
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn joint_state(i: u32) -> JointState {
    let mut message = common::sample::<JointState>();
    message.header.stamp.nanosec = i;
    message.position[0] = f64::from(i);
    message
}

#[test]
fn recorded_file_reads_back_as_ros2_data() {
    let file = TempFile::new("round-trip");
    let mut recorder = McapRecorder::create(&file.0).unwrap();
    let states = recorder.channel::<JointState>("/follower/joint_states").unwrap();
    let commanded = recorder.channel::<JointState>("/follower/joint_states_commanded").unwrap();
    let imu = recorder.channel::<Imu>("/follower/imu").unwrap();
    let unused = recorder.channel::<Scalars>("/follower/scalars").unwrap();
    assert_eq!(unused.topic(), "/follower/scalars");

    let imu_sample = common::sample::<Imu>();
    let mut written = Vec::new(); // (topic, log time, bytes)
    for i in 0..3u32 {
        let t = 1_000_000_000 + u64::from(i) * 2_000_000;
        recorder.write(&states, t, &joint_state(i)).unwrap();
        written.push((states.topic().to_owned(), t, joint_state(i).to_cdr()));
        if i < 2 {
            recorder.write(&imu, t + 1, &imu_sample).unwrap();
            written.push((imu.topic().to_owned(), t + 1, imu_sample.to_cdr()));
        }
    }
    recorder.write(&commanded, 2_000_000_000, &joint_state(9)).unwrap();
    written.push((commanded.topic().to_owned(), 2_000_000_000, joint_state(9).to_cdr()));

    let summary = recorder.finish().unwrap();
    assert_eq!(summary.path, file.0);
    assert_eq!(summary.total_messages(), 6);
    let counts: Vec<_> =
        summary.messages_per_topic.iter().map(|(topic, &n)| (topic.as_str(), n)).collect();
    assert_eq!(
        counts,
        [
            ("/follower/imu", 2),
            ("/follower/joint_states", 3),
            ("/follower/joint_states_commanded", 1),
            ("/follower/scalars", 0),
        ]
    );

    let bytes = std::fs::read(&file.0).unwrap();

    let first = mcap::read::LinearReader::new(&bytes).unwrap().next().unwrap().unwrap();
    let mcap::records::Record::Header(header) = first else { panic!("{first:?}") };
    assert_eq!(header.profile, "ros2");

    let index = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let mut schemas: Vec<_> = index
        .schemas
        .values()
        .map(|s| (s.name.clone(), s.encoding.clone(), s.data.to_vec()))
        .collect();
    schemas.sort();
    assert_eq!(
        schemas,
        [
            (Imu::TYPE.to_owned(), "ros2msg".to_owned(), Imu::schema().into_bytes()),
            (JointState::TYPE.to_owned(), "ros2msg".to_owned(), JointState::schema().into_bytes()),
            (Scalars::TYPE.to_owned(), "ros2msg".to_owned(), Scalars::schema().into_bytes()),
        ],
        "one schema per type, shared by both JointState channels"
    );
    let mut channels: Vec<_> = index
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().map(|s| s.name.as_str()).unwrap_or_default();
            (c.topic.as_str(), schema, c.message_encoding.as_str())
        })
        .collect();
    channels.sort();
    assert_eq!(
        channels,
        [
            ("/follower/imu", Imu::TYPE, "cdr"),
            ("/follower/joint_states", JointState::TYPE, "cdr"),
            ("/follower/joint_states_commanded", JointState::TYPE, "cdr"),
            ("/follower/scalars", Scalars::TYPE, "cdr"),
        ]
    );
    assert!(!index.chunk_indexes.is_empty());
    assert!(index.chunk_indexes.iter().all(|chunk| chunk.compression == "zstd"));

    let mut read = Vec::new();
    let mut sequences: Vec<(String, u32)> = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        assert_eq!(message.publish_time, message.log_time);
        let topic = message.channel.topic.clone();
        match message.channel.schema.as_ref().unwrap().name.as_str() {
            JointState::TYPE => {
                let decoded = JointState::from_cdr(&message.data).unwrap();
                assert_eq!(decoded.to_cdr(), message.data.as_ref());
            }
            Imu::TYPE => assert_eq!(Imu::from_cdr(&message.data), Ok(imu_sample.clone())),
            other => panic!("unexpected schema {other}"),
        }
        sequences.push((topic.clone(), message.sequence));
        read.push((topic, message.log_time, message.data.into_owned()));
    }
    assert_eq!(read, written);
    let joint_sequences: Vec<_> =
        sequences.iter().filter(|(t, _)| t == "/follower/joint_states").map(|&(_, s)| s).collect();
    assert_eq!(joint_sequences, [0, 1, 2], "sequence numbers count per channel");
}

#[test]
fn a_topic_registered_twice_is_an_error() {
    let file = TempFile::new("duplicate");
    let mut recorder = McapRecorder::create(&file.0).unwrap();
    recorder.channel::<Imu>("/imu").unwrap();
    let error = recorder.channel::<JointState>("/imu").unwrap_err();
    assert!(matches!(&error, RecorderError::DuplicateTopic { topic, .. } if topic == "/imu"));
    assert!(error.to_string().contains(&*file.0.to_string_lossy()), "{error}");
    recorder.finish().unwrap();
}

#[test]
fn a_channel_from_another_recorder_is_rejected() {
    let (file_a, file_b) = (TempFile::new("foreign-a"), TempFile::new("foreign-b"));
    let mut a = McapRecorder::create(&file_a.0).unwrap();
    let mut b = McapRecorder::create(&file_b.0).unwrap();
    let channel_a = a.channel::<Imu>("/imu").unwrap();
    b.channel::<Imu>("/imu").unwrap();
    let error = b.write(&channel_a, 0, &Imu::default()).unwrap_err();
    assert!(matches!(error, RecorderError::ForeignChannel { .. }), "{error}");
    assert_eq!(b.finish().unwrap().total_messages(), 0);
    a.write(&channel_a, 0, &Imu::default()).unwrap();
    assert_eq!(a.finish().unwrap().total_messages(), 1);
}

#[test]
fn an_uncreatable_file_is_an_error_naming_it() {
    let path = std::env::temp_dir().join("tandem-shared-no-such-dir").join("x.mcap");
    let error = McapRecorder::create(&path).unwrap_err();
    assert!(matches!(error, RecorderError::Create { .. }), "{error}");
    assert!(error.to_string().contains(&*path.to_string_lossy()), "{error}");
}
